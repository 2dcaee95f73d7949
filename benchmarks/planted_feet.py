"""Feet planted while denoising (`momo transfer --plant`) against a foot lock afterwards, on clips one may tune on.

Bandai dataset-2 walks (`../shared/data/bandai-namco/dataset-2.tar.xz`, unpacked; never dataset-1 or the foreign
set, which judge the choice afterwards) are paired: long leaders (6 s and more, so windows are in play) and short
ones, each onto followers of another style; with `--cmu` (cmu-extra unpacked), two takes of over 20 s as leaders
as well. Every pair is transferred with `--direction path`, without and with
`--plant`; the figures are `momo eval foreign`'s (`pipeline/foreign.py:pair_figures`), among them the step count and
leader contact similarity of the feet's motion (`eval/usability.py:motion_contacts`), and how steady the leg bones
are (a foot moved without its leg would stretch the shin). `locked after` is the `--no-plant` output with its feet
locked afterwards, as `momo export` locks a BVH, for comparison.

Measured (default model, 2 cores, 2026-12-17; 6 dataset-2 pairs and the two cmu-extra takes of 22.9 and 27.1 s),
with each swing retimed to the leader's pace (`foot_lock.lock_feet(pace=...)`, in both the plant and the lock
afterwards):

    setting      | leader contact (feet) | step diff (feet) | foot speed free / locked | knee cm | skating | jitter
    no plant     | 0.913 | 2.75 (6/8 within 1)  | 0.437 / 0.034 | 3.16 | 0.532 | 130.9
    locked after | 0.957 | 0.125 (8/8)          | 0.140 / 0.022 | 0.68 | 0.281 | 140.1
    plant        | 0.965 | 0.125 (8/8)          | 0.123 / 0.019 | 0.67 | 0.271 | 131.5

Before the swings were retimed (feet held at their stances only), plant gave 0.918 / 0.62 (7/8) / 0.118 / 0.46 /
0.305 / 177.4 and the lock afterwards 0.929 / 0.38 / 0.130 / 0.53 / 0.319 / 173.4: a foot the network stopped
halfway through the leader's swing (a step of its own, the follower's cadence) stayed stopped, and the lock's jump
from the stop to the next planted place raised the jitter. Planting at every step but the last 3 (or 10) timesteps
left the feet at 0.40 m/s, as without planting: the network's last steps slide the feet again, so the last step is
planted too. On the held-out pairs of `momo eval foreign` planting while denoising beats the lock afterwards
(README, "Evaluation").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from momo_tools.io.motion_files import MotionFile, read_motion
from momo_tools.io.motion_in import LoadOptions
from momo_tools.motion.features import CONTACTS, Joint
from momo_tools.motion.foot_lock import ankle_strides
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.planting import plant_feet
from momo_tools.pipeline.bandai import clip_file
from momo_tools.pipeline.foreign import pair_figures
from momo_tools.pipeline.runtime import open_runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_transfer_jobs
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

PAIRS = (  # (leader, follower, follower's caption), dataset-2 file stems
    ("walk_elderly_004", "walk_feminine_003", "a person walks forward in a feminine way"),
    ("walk_exhausted_003", "walk_masculine_002", "a person walks forward in a masculine way"),
    ("walk_normal_022", "walk_elderly_009", "an elderly person walks forward"),
    ("walk_normal_020", "walk_youthful_004", "a person walks forward in a youthful way"),
    ("walk_active_005", "walk_exhausted_006", "an exhausted person walks forward"),
    ("walk_feminine_010", "walk_active_011", "a person walks forward actively"),
)
LONG_PAIRS = (  # (cmu-extra leader, its caption, dataset-2 follower): takes of over 20 s
    ("cmu_iclone_01_01", "a person jumps forward and turns around on a playground", "walk_elderly_009"),
    ("acrnn_martial_06", "a person does martial arts", "walk_feminine_003"),
)
SETTINGS = {"no plant": False, "plant": True}
SHOWN = (
    "leader_contact_motion",
    "step_difference_motion",
    "path_ratio",
    "foot_speed",
    "foot_speed_lock_leader",
    "knee_moved_cm_lock_leader",
    "skating",
    "jitter_m_s3",
    "follower_rotation_nn",
    "shin_variation",
)


def _clip(path: Path, caption: str, folder: Path) -> Path:
    motion = read_motion(str(path), LoadOptions())
    return clip_file(folder, MotionFile(motion.path, motion.features, caption, motion.content_hash))


def shin_variation(features: np.ndarray) -> float:
    """Coefficient of variation of the shins' lengths (knee to ankle) over the clip: about 0.01 for the network's own
    legs; a foot moved without its leg stretches the shin."""
    joints = recover_from_ric(features.astype(np.float64))
    lengths = [
        np.linalg.norm(joints[:, knee] - joints[:, ankle], axis=-1)
        for knee, ankle in ((Joint.LEFT_KNEE, Joint.LEFT_ANKLE), (Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE))
    ]
    return float(np.mean([length.std() / length.mean() for length in lengths]))


def _table_row(name: str, rows: list[dict]) -> str:
    return (
        f"{name} | "
        + " | ".join(f"{np.nanmean([row[k] for row in rows]):.3f}" for k in SHOWN)
        + f" | steps within 1: {sum(row['step_difference_motion'] <= 1 for row in rows)}/{len(rows)}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="the unpacked dataset-2 BVH folder")
    parser.add_argument("-o", "--out", type=Path, required=True)
    parser.add_argument("--cmu", type=Path, default=None, help="the unpacked cmu-extra BVH folder")
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    clips, captions = {}, {follower: caption for _, follower, caption in PAIRS}
    for leader, follower, caption in PAIRS:
        clips[leader] = _clip(args.dataset / f"dataset-2_{leader}.bvh", "a person walks forward", args.out / "clips")
        clips[follower] = _clip(args.dataset / f"dataset-2_{follower}.bvh", caption, args.out / "clips")
    pairs = [(leader, follower) for leader, follower, _ in PAIRS]
    for leader, caption, follower in LONG_PAIRS if args.cmu else ():
        clips[leader] = _clip(args.cmu / f"{leader}.bvh", caption, args.out / "clips")
        clips[follower] = _clip(args.dataset / f"dataset-2_{follower}.bvh", captions[follower], args.out / "clips")
        pairs.append((leader, follower))
    features = {name: np.load(path) for name, path in clips.items()}
    tables = {}
    for name, plant in SETTINGS.items():
        settings = TransferSettings(
            TransferMethod(direction="path", plant=plant, smooth=0.0), cache_dir=args.out / "cache"
        )
        paths = [args.out / name.replace(" ", "-") / f"{leader}__{follower}.npy" for leader, follower in pairs]
        jobs = [
            TransferJob(MemberSpec(str(clips[leader])), (MemberSpec(str(clips[follower])),), (path,))
            for (leader, follower), path in zip(pairs, paths)
        ]
        run_transfer_jobs(runtime, [job for job in jobs if not job.outputs[0].is_file()], settings)
        if not plant:  # the same outputs with their feet locked afterwards
            locked = [args.out / "locked-after" / path.name for path in paths]
            for path, target, (leader, _) in zip(paths, locked, pairs):
                target.parent.mkdir(parents=True, exist_ok=True)
                np.save(
                    target,
                    plant_feet(
                        np.load(path),
                        features[leader][:, CONTACTS],
                        ankle_strides(recover_from_ric(features[leader].astype(np.float64))),
                    ),
                )
            runs = [(name, paths), ("locked after", locked)]
        else:
            runs = [(name, paths)]
        for label, outputs in runs:
            rows = []
            for (leader, follower), path in zip(pairs, outputs):
                leading = features[leader]
                figures = pair_figures(path, leading, features[follower], runtime.model.training_frames)
                rows.append(figures | {"shin_variation": shin_variation(np.load(path))})
                print(
                    f"  {label}: {leader} <- {follower} ({len(leading)} frames): "
                    + " ".join(f"{rows[-1][k]:.3g}" for k in SHOWN),
                    flush=True,
                )
            tables[label] = _table_row(label, rows)
    print("setting | " + " | ".join(SHOWN))
    print("\n".join(tables.values()))


if __name__ == "__main__":
    main()
