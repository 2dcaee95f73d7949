"""`momo generate`: a prompt -> features, and optionally the starting noise as a cache a transfer can use."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from momo_tools import __version__
from momo_tools.diffusion.motions import generate
from momo_tools.io.atomic import save_npy
from momo_tools.io.noise_cache import NoiseRecord, content_hash, write_noise_cache
from momo_tools.io.outputs import (
    check_writable,
    refuse_duplicates,
    refuse_inputs_as_outputs,
)
from momo_tools.pipeline.runtime import Runtime
from momo_tools.progress import progress


def generate_file(
    open_runtime: Callable[[], Runtime],
    prompt: str,
    out: Path,
    frames: int,
    seed: int = 0,
    noise: Path | None = None,
    guidance: float = 2.5,
    noise_out: Path | None = None,
) -> np.ndarray:
    """Generate `frames` rows (or as many as the noise cache `noise` holds) into `out`; the model is only opened
    (`open_runtime`) once the outputs are known to be writable. Returns the features."""
    outputs = [out] + ([noise_out] if noise_out else [])
    refuse_inputs_as_outputs(outputs, [noise] if noise else [])
    refuse_duplicates(outputs)
    for path in outputs:
        check_writable(path)
    runtime = open_runtime()
    if noise is not None:
        start = torch.from_numpy(runtime.read_cache(noise).noise)
    else:
        start = torch.randn(
            frames, runtime.model.denoiser.config.n_features, generator=torch.Generator().manual_seed(seed)
        )
    with progress("generating", runtime.model.schedule.step_count) as advance:
        sample = generate(
            runtime.model,
            runtime.encoder,
            [prompt],
            start[None].to(runtime.device),
            [len(start)],
            guidance=guidance,
            dtype=runtime.dtype,
            on_step=lambda t, x, x0: advance(),
        )
    features = runtime.model.normaliser.denormalise(sample.float())[0].cpu().numpy()
    save_npy(out, features)
    if noise_out is not None:
        record = NoiseRecord(
            start.numpy(),
            len(start),
            prompt,
            runtime.provenance,
            guidance=guidance,
            kind="generated",
            source_hash=content_hash(features.tobytes()),
        )
        write_noise_cache(noise_out, record, __version__)
    return features
