"""Direction handling for real motions: follower augmentation (`--rotations`) against root copy (`--direction copy`).

Held-out leaders from the pairs of `momo eval bandai` (`momo_tools/assets/eval/bandai_heldout_pairs.json`) are bent into
turning walks and runs (alternately +RATE and -RATE degrees per second, the same re-encoding `--rotations` uses), so
their paths leave the straight line the followers keep. Each pair is transferred twice with the model (inverted leader
and follower): without augmentation, and with the follower's bent copies at the default turning rates; each output is
scored as sampled (`--direction none`) and with the leader's root yaw velocity copied on (`--direction copy`, from the
leader's source features). Figures: leader-trajectory distance (mean distance between the output's and the leader's root
paths, m), heading error (mean difference of facing direction, degrees; 0 under root copy by construction), leader
foot-contact similarity and follower rotation nearest-neighbour similarity. The rotation figure is low for every turning
output: HumanML3D's joint rotations depend on how far a frame has turned (see `momo_tools/motion/bend.py`), and the
followers go straight.

    python benchmarks/direction.py [--model DIR] [--pairs 12] [--rate 30]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from momo_tools.eval import metrics
from momo_tools.motion.bend import DEFAULT_RATES, bend_path
from momo_tools.motion.features import ROTATIONS
from momo_tools.pipeline.bandai import PAIRS, bandai_motion
from momo_tools.pipeline.runtime import open_runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_transfer_jobs
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

HERE = Path(__file__).resolve().parent
FORWARD = ("_walk_", "_run_", "_dash_")  # leaders that go forward, so bending them makes a turn


def write_clip(folder: Path, name: str, features: np.ndarray, caption: str) -> Path:
    """`folder/name.npy` with its caption sidecar, as the model commands read motions."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.npy"
    np.save(path, features)
    path.with_suffix(".txt").write_text(caption + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument(
        "--dataset", type=Path, default=HERE.parents[1] / "shared" / "data" / "bandai-namco" / "dataset-1"
    )
    parser.add_argument("--pairs", type=int, default=12)
    parser.add_argument("--rate", type=float, default=30.0, help="the leaders' turning rate, degrees per second")
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    pairs = [p for p in json.loads(PAIRS.read_text())["pairs"] if any(kind in p[0] for kind in FORWARD)][: args.pairs]
    work = Path(tempfile.mkdtemp())
    leaders, followers, jobs = [], [], {"none": [], "rotations": []}
    for index, (leader_name, follower_name) in enumerate(pairs):
        lead, follow = bandai_motion(args.dataset / leader_name), bandai_motion(args.dataset / follower_name)
        rate = args.rate if index % 2 == 0 else -args.rate
        turning = bend_path(lead.features, rate)
        leaders.append(turning)
        followers.append(follow.features)
        leader_path = write_clip(work, f"leader{index:02d}", turning, lead.caption.replace("walks", "walks turning"))
        follower_path = write_clip(work, f"follower{index:02d}", follow.features, follow.caption)
        for condition in jobs:
            jobs[condition].append(
                TransferJob(
                    MemberSpec(str(leader_path)),
                    (MemberSpec(str(follower_path)),),
                    (work / f"{condition}{index:02d}.npy",),
                )
            )
    cache = work / "cache"
    for condition, rates in (("none", ()), ("rotations", (0.0,) + DEFAULT_RATES)):
        run_transfer_jobs(
            runtime,
            jobs[condition],
            TransferSettings(
                TransferMethod(direction="none", plant=False, smooth=0.0, bend_rates=rates),
                cache_dir=cache,
                batch_rows=48,
            ),
        )
    report = {}
    for condition in jobs:
        for direction in ("none", "copy"):
            rows = []
            for index, (lead, follow) in enumerate(zip(leaders, followers)):
                out = np.load(work / f"{condition}{index:02d}.npy")
                if direction == "copy":
                    out[:, 0] = lead[: len(out), 0]
                rows.append(
                    [
                        metrics.leader_trajectory_distance(out, lead),
                        metrics.leader_heading_error_deg(out, lead),
                        metrics.leader_contact_similarity(out, lead),
                        metrics.follower_similarity(out, lead, follow, ROTATIONS),
                    ]
                )
            report[f"augmentation {condition}, direction {direction}"] = dict(
                zip(
                    ["trajectory_distance_m", "heading_error_deg", "leader_contact", "follower_rotation_nn"],
                    np.mean(rows, axis=0).round(4).tolist(),
                )
            )
    report["pairs"], report["leader_turning_deg_per_s"] = len(pairs), args.rate
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
