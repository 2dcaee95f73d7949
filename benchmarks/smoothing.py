"""`momo transfer --smooth`: how much smoothing, chosen on clips one may tune on.

The six dataset-2 pairs of `benchmarks/planted_feet.py` (never dataset-1 or the foreign set, which judge the choice
afterwards) are transferred once with `--direction path --plant --smooth 0`; each output is then smoothed by every
SIGMAS value and its feet planted again, as `momo transfer --smooth` does (`pipeline/transfer/write.py:smooth_output`),
and scored by `momo eval foreign`'s figures. The follower figure is the mean distance of the output's rotation channels
to their nearest follower frame over that to their nearest leader frame (lower: closer to the follower), since the
rank-based follower similarity is 1.0 on every pair of so small a set.

Measured (the bundled v1 model, 2 cores, 2026-12-18): README, "`--smooth`".
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from planted_feet import PAIRS, _clip
from scipy.spatial import cKDTree

from momo_tools.motion.features import ROTATIONS
from momo_tools.pipeline.foreign import pair_figures
from momo_tools.pipeline.runtime import open_runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_transfer_jobs
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings
from momo_tools.pipeline.transfer.write import smooth_output

SIGMAS = (0.0, 0.5, 0.75, 1.0, 1.5)
SHOWN = ("jitter_m_s3", "jitter_bvh_m_s3", "leader_contact_motion", "skating", "foot_speed_lock_leader")


def follower_closeness(output: np.ndarray, leader: np.ndarray, follower: np.ndarray) -> float:
    """Mean nearest-frame distance of the output's rotations to the follower's over that to the leader's."""

    def nearest(frames: np.ndarray) -> float:
        return float(cKDTree(frames[:, ROTATIONS]).query(output[:, ROTATIONS])[0].mean())

    return nearest(follower) / nearest(leader)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="the unpacked dataset-2 BVH folder")
    parser.add_argument("-o", "--out", type=Path, required=True)
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    clips = {}
    for leader, follower, caption in PAIRS:
        clips[leader] = _clip(args.dataset / f"dataset-2_{leader}.bvh", "a person walks forward", args.out / "clips")
        clips[follower] = _clip(args.dataset / f"dataset-2_{follower}.bvh", caption, args.out / "clips")
    features = {name: np.load(path) for name, path in clips.items()}
    settings = TransferSettings(TransferMethod(direction="path", plant=True, smooth=0.0), cache_dir=args.out / "cache")
    paths = [args.out / "smooth0" / f"{leader}__{follower}.npy" for leader, follower, _ in PAIRS]
    jobs = [
        TransferJob(MemberSpec(str(clips[leader])), (MemberSpec(str(clips[follower])),), (path,))
        for (leader, follower, _), path in zip(PAIRS, paths)
    ]
    run_transfer_jobs(runtime, [job for job in jobs if not job.outputs[0].is_file()], settings)
    print("smooth | " + " | ".join(SHOWN) + " | to follower / to leader")
    for sigma in SIGMAS:
        rows, closeness = [], []
        for (leader, follower, _), path in zip(PAIRS, paths):
            raw = np.load(path)
            output = smooth_output(raw, features[leader][: len(raw)], replace(settings.method, smooth=sigma))
            smoothed = args.out / f"smooth{sigma:g}" / path.name
            smoothed.parent.mkdir(parents=True, exist_ok=True)
            np.save(smoothed, output)
            sidecar = json.loads(path.with_suffix(".json").read_text()) | {"smooth": sigma}
            smoothed.with_suffix(".json").write_text(json.dumps(sidecar, indent=2) + "\n")  # the BVH lock's record
            rows.append(pair_figures(smoothed, features[leader], features[follower], runtime.model.training_frames))
            closeness.append(follower_closeness(output, features[leader], features[follower]))
        print(
            f"{sigma:g} | "
            + " | ".join(f"{np.mean([row[k] for row in rows]):.3f}" for k in SHOWN)
            + f" | {np.mean(closeness):.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
