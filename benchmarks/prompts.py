"""A motion file without a prompt: what inverting it without text (the unconditional text) costs, on tuning clips.

The six dataset-2 pairs of `benchmarks/planted_feet.py` (never dataset-1 or the foreign set) are inverted and
transferred twice with momo transfer's defaults: once with captions (the leader "a person walks forward", the
follower its style's caption), once with none, as `momo transfer` does a file without a caption sidecar, and once
with the followers' captions alone. Figures:
each clip's re-denoising error (mean joint error of the inverted noise denoised again, cm, root-relative and
global) and each transfer's leader contact similarity, follower rotation similarity and the follower closeness of
`benchmarks/smoothing.py` (lower: closer to the follower), with jitter and skating.

Measured (the bundled v1 model, 2 cores, 2026-12-19): README, "Your own files":

    prompts  | inversion cm | leader contact | follower rotation | jitter | skating | to follower / to leader
    captions | 1.95 / 39.39 | 0.959 | 1.000 | 109.2 | 0.182 | 0.277
    none     | 2.02 / 41.22 | 0.963 | 1.000 | 109.5 | 0.132 | 0.350
    leaders' none | 1.96 / 39.23 | 0.958 | 1.000 | 108.4 | 0.180 | 0.270
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
from planted_feet import PAIRS, _clip
from smoothing import follower_closeness

from momo_tools.io.motion_files import read_motion
from momo_tools.model.text_encoders import NO_PROMPT
from momo_tools.pipeline.foreign import pair_figures
from momo_tools.pipeline.inversion import InversionRequest, cached_inversions, redenoising_errors_cm
from momo_tools.pipeline.runtime import open_runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_transfer_jobs
from momo_tools.pipeline.transfer.settings import TransferSettings

SHOWN = ("leader_contact", "follower_rotation_nn", "jitter_m_s3", "skating")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="the unpacked dataset-2 BVH folder")
    parser.add_argument("-o", "--out", type=Path, required=True)
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    captioned, bare = {}, {}
    for leader, follower, caption in PAIRS:
        for name, text in ((leader, "a person walks forward"), (follower, caption)):
            captioned[name] = _clip(args.dataset / f"dataset-2_{name}.bvh", text, args.out / "captioned")
            bare[name] = args.out / "bare" / captioned[name].name
            bare[name].parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(captioned[name], bare[name])  # the features without their caption sidecar
    features = {name: np.load(path) for name, path in captioned.items()}
    print("prompts | inversion cm root-rel. / global | " + " | ".join(SHOWN) + " | to follower / to leader")
    leaders = {leader for leader, _, _ in PAIRS}
    mixed = {name: bare[name] if name in leaders else captioned[name] for name in captioned}
    for label, clips in (("captions", captioned), ("none", bare), ("leaders' none", mixed)):
        motions = [read_motion(clips[name]) for name in clips]
        requests = [InversionRequest(m, m.caption or NO_PROMPT, ()) for m in motions]
        records = cached_inversions(runtime, requests, args.out / "cache")
        errors = np.array(redenoising_errors_cm(runtime, records, [m.features for m in motions]))
        settings = TransferSettings(cache_dir=args.out / "cache")
        paths = [args.out / label / "out" / f"{leader}__{follower}.npy" for leader, follower, _ in PAIRS]
        jobs = [
            TransferJob(MemberSpec(str(clips[leader])), (MemberSpec(str(clips[follower])),), (path,))
            for (leader, follower, _), path in zip(PAIRS, paths)
        ]
        run_transfer_jobs(runtime, [job for job in jobs if not job.outputs[0].is_file()], settings)
        rows = [
            pair_figures(path, features[leader], features[follower], runtime.model.training_frames)
            for (leader, follower, _), path in zip(PAIRS, paths)
        ]
        closeness = [
            follower_closeness(np.load(path), features[leader], features[follower])
            for (leader, follower, _), path in zip(PAIRS, paths)
        ]
        print(
            f"{label} | {errors[:, 0].mean():.2f} / {errors[:, 1].mean():.2f} | "
            + " | ".join(f"{np.mean([row[k] for row in rows]):.3f}" for k in SHOWN)
            + f" | {np.mean(closeness):.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
