"""How well a model recovers clean motions from each noise level, on held-out clips and (optionally) training clips.

For each level t: x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) eps (seeded), and the mean squared error of
the model's x0 estimate in normalised feature units, next to that of the plain linear guess sqrt(alpha_bar_t) x_t
(what a model that removes no noise returns). A model that does well on its training clips but not on held-out ones
at the lowest levels rewrites unseen motions instead of denoising them, which bounds how well DDIM inversion can
retrace them.

    python benchmarks/denoising_by_level.py [--model DIR] [--train-features WORK/features]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from momo_tools.diffusion.ddim import move_to_level
from momo_tools.diffusion.motions import frame_mask, padded_batch
from momo_tools.io.captions import read_captions
from momo_tools.pipeline.bandai import bandai_motion
from momo_tools.pipeline.runtime import Runtime, open_runtime

HERE = Path(__file__).resolve().parent
LEVELS = (0, 2, 5, 10, 20, 50, 90, 99)


def errors_by_level(runtime: Runtime, features: list[np.ndarray], captions: list[str]) -> dict[int, dict[str, float]]:
    """{t: {"model": mse, "linear guess": mse}} over the first 120 frames of each clip."""
    model = runtime.model
    rows = [f[:120] for f in features]
    lengths = [len(r) for r in rows]
    mask = frame_mask(lengths)
    x0 = model.normaliser.normalise(padded_batch(rows)) * mask[..., None]
    text = runtime.encoder.encode(captions)
    generator = torch.Generator().manual_seed(0)
    result = {}
    for t in LEVELS:
        x_t = move_to_level(model.schedule, x0, torch.randn(x0.shape, generator=generator), t)
        with torch.no_grad():
            estimate = model.denoiser(x_t, torch.full((len(rows),), t), text, mask)
        guess = float(np.sqrt(model.schedule.alpha_bar(t))) * x_t
        result[t] = {
            name: float((((e - x0) ** 2) * mask[..., None]).sum() / (mask.sum() * x0.shape[2]))
            for name, e in (("model", estimate), ("linear guess", guess))
        }
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument(
        "--dataset", type=Path, default=HERE.parents[1] / "shared" / "data" / "bandai-namco" / "dataset-1"
    )
    parser.add_argument(
        "--train-features",
        type=Path,
        default=None,
        help="the features folder the model was trained on (every 100th clip is used)",
    )
    args = parser.parse_args(argv)
    runtime = open_runtime(args.model, device="cpu")
    clips = sorted(args.dataset.glob("*.bvh"))
    held_out = [bandai_motion(clips[i]) for i in np.random.default_rng(0).choice(len(clips), 30, replace=False)]
    report = {"held-out": errors_by_level(runtime, [m.features for m in held_out], [m.caption for m in held_out])}
    if args.train_features:
        files = sorted((args.train_features / "new_joint_vecs").glob("*.npy"))[::100]
        captions = [read_captions(args.train_features / "texts" / f"{f.stem}.txt")[0] for f in files]
        report["training"] = errors_by_level(runtime, [np.load(f) for f in files], captions)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
