"""Quality of a model on the held-out Bandai-Namco dataset-1 (never used for training or tuning).

- Inversion: 30 held-out clips inverted and re-denoised (guidance 1): mean joint-position error, root-relative and
  global, in cm.
- Generation: 20 prompts of contents seen in training, 4 s each: foot skating ratio, floor penetration and jitter,
  next to the same figures on every real held-out clip.
- Transfer: the 60 pairs of `benchmarks/heldout_pairs.json` (inverted leader and follower, direction copy): leader
  foot-contact similarity, follower rotation nearest-neighbour similarity, skating and jitter, next to the naive
  nearest-neighbour baseline.

    python benchmarks/evaluate_model.py [--model DIR] [--dataset ../shared/data/bandai-namco/dataset-1]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import torch

from momo_tools.diffusion.motions import generate
from momo_tools.eval import metrics
from momo_tools.io.motion_files import MotionFile
from momo_tools.io.motion_in import convert_file
from momo_tools.io.noise_cache import content_hash
from momo_tools.pipeline.inversion import (
    InversionRequest,
    cached_inversions,
    redenoising_errors_cm,
)
from momo_tools.pipeline.runtime import open_runtime
from momo_tools.pipeline.transfer import (
    MemberSpec,
    TransferJob,
    TransferSettings,
    run_transfer_jobs,
)
from momo_tools.train.bandai_captions import captions_for

HERE = Path(__file__).resolve().parent
PROMPTS = ["a person walks forward", "an elderly person walks forward", "an energetic person runs forward",
           "an exhausted person walks forward", "a person walks while turning left", "a youthful person walks forward",
           "a woman walks forward in a feminine way", "a man walks forward in a masculine way",
           "a person walks while turning right", "a person runs forward", "a tired person runs forward",
           "a person waves both hands", "an old person waves the right hand", "a person raises both hands up",
           "an energetic person waves the left hand", "a person raises the left hand up",
           "a young person raises the right hand up", "an elderly person walks while turning left",
           "a person waves the right hand", "an exhausted person raises both hands up"]


def motion(path: Path) -> MotionFile:
    features, _ = convert_file(path)
    return MotionFile(path, features, captions_for(path.stem)[0], content_hash(features.tobytes()))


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
    parser.add_argument("--dataset", type=Path, default=HERE.parents[1] / "shared" / "data" / "bandai-namco" / "dataset-1")
    parser.add_argument("--cache", type=Path, default=None)
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    clips = sorted(args.dataset.glob("*.bvh"))
    motions = {p.name: motion(p) for p in clips}
    real = list(motions.values())
    report = {}

    chosen = [real[i] for i in np.random.default_rng(0).choice(len(real), 30, replace=False)]
    cache = args.cache or Path(tempfile.mkdtemp())
    records = cached_inversions(runtime, [InversionRequest(m, m.caption) for m in chosen], cache)
    errors = np.array(redenoising_errors_cm(runtime, records, [m.features for m in chosen]))
    report["inversion_cm"] = {"root_relative": float(errors[:, 0].mean()), "global": float(errors[:, 1].mean())}

    frames = 80
    noise = torch.randn(len(PROMPTS), frames, 263, generator=torch.Generator().manual_seed(0))
    samples = runtime.model.normaliser.denormalise(generate(runtime.model, runtime.encoder, PROMPTS, noise,
                                                             [frames] * len(PROMPTS), guidance=2.5)).numpy()
    figures = {"generated": samples, "real held-out": [m.features for m in real]}
    report["generation"] = {name: {"skating": float(np.mean([metrics.foot_skating_ratio(f) for f in group])),
                                   "penetration_m": float(np.mean([metrics.floor_penetration(f) for f in group])),
                                   "jitter_m_s3": float(np.mean([metrics.jitter(f) for f in group]))}
                            for name, group in figures.items()}

    pairs = json.loads((HERE / "heldout_pairs.json").read_text())["pairs"]
    out_dir = Path(tempfile.mkdtemp())
    clip_files = {name: write_clip(out_dir / "clips", Path(name).stem, motions[name].features, motions[name].caption)
                  for name in sorted({name for pair in pairs for name in pair})}
    jobs = [TransferJob(MemberSpec(str(clip_files[leader])), (MemberSpec(str(clip_files[follower])),),
                        (out_dir / f"out{index:02d}.npy",))
            for index, (leader, follower) in enumerate(pairs)]
    run_transfer_jobs(runtime, jobs, TransferSettings(cache_dir=cache, batch_rows=48))
    rows = {"momo": [], "nearest neighbour": []}
    for index, (leader, follower) in enumerate(pairs):
        lead, follow = motions[leader].features, motions[follower].features
        for name, out in (("momo", np.load(out_dir / f"out{index:02d}.npy")),
                          ("nearest neighbour", metrics.nearest_neighbour_baseline(lead, follow))):
            rows[name].append([metrics.leader_contact_similarity(out, lead),
                               metrics.follower_similarity(out, lead, follow, metrics.ROTATIONS),
                               metrics.foot_skating_ratio(out), metrics.jitter(out)])
    report["transfer"] = {name: dict(zip(["leader_contact", "follower_rotation_nn", "skating", "jitter_m_s3"],
                                         np.mean(values, axis=0).round(4).tolist())) for name, values in rows.items()}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
