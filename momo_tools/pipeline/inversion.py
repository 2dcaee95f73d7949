"""Inverting motions into DDIM noise, through a content-keyed cache, and checking how well the noise retraces them."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from momo_tools import __version__
from momo_tools.diffusion.motions import frame_mask, generate, invert, padded_batch
from momo_tools.errors import InputError, SettingError
from momo_tools.eval import metrics
from momo_tools.io.atomic import remove_stale_parts
from momo_tools.io.captions import sidecar_path
from momo_tools.io.motion_files import MotionFile, read_motion
from momo_tools.io.motion_in import LoadOptions, motion_name
from momo_tools.io.noise_cache import (
    BentCopy,
    NoiseRecord,
    cache_key,
    write_noise_cache,
)
from momo_tools.io.outputs import (
    check_writable,
    refuse_duplicates,
    refuse_inputs_as_outputs,
)
from momo_tools.model.text_encoders import NO_PROMPT
from momo_tools.motion.bend import bend_path
from momo_tools.pipeline.runtime import Runtime
from momo_tools.progress import progress

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InversionRequest:
    motion: MotionFile
    prompt: str
    bend_rates: tuple[float, ...] = ()  # turning rates of bent copies, degrees per second (0 = the motion itself)


def _normalised_batch(runtime: Runtime, motions: Sequence[np.ndarray]) -> tuple[torch.Tensor, list[int]]:
    lengths = [len(m) for m in motions]
    batch = padded_batch(motions)
    normalised = runtime.model.normaliser.normalise(batch)
    mask = frame_mask(lengths, batch.shape[1])[..., None]
    return (normalised * mask).to(runtime.device), lengths


def invert_request(
    runtime: Runtime,
    request: InversionRequest,
    keep_trajectory: bool = False,
    on_step: Callable[[], None] | None = None,
) -> NoiseRecord:
    """Invert one motion (with its bent copies, in one batch), guidance 1.

    A motion is inverted alone, never beside other motions: the float rounding of a batched pass depends on what else
    is in the batch, so alone its noise is a function of the motion, its prompt and the model only, the same whichever
    run, process or rank computes it (a cache entry is then the same bytes whoever wrote it)."""
    rows, rates = [request.motion.features], [None]
    for rate in request.bend_rates:
        if rate != 0:
            rows.append(bend_path(request.motion.features, rate))
            rates.append(rate)
    x0, lengths = _normalised_batch(runtime, rows)
    trajectory: list[torch.Tensor] = []

    def step(t: int, x: torch.Tensor, prediction: torch.Tensor) -> None:
        if on_step is not None:
            on_step()
        if keep_trajectory:
            trajectory.append(x.detach().cpu())

    prompts = [request.prompt] * len(rows)
    noise = invert(runtime.model, runtime.encoder, prompts, x0, lengths, on_step=step, dtype=runtime.dtype).cpu()
    if keep_trajectory:
        trajectory = trajectory[1:] + [noise]  # x_t after each step t = 0 .. S-1
    length = lengths[0]
    return NoiseRecord(
        noise=noise[0, :length].numpy(),
        length=length,
        prompt=request.prompt,
        provenance=runtime.provenance,
        source_hash=request.motion.content_hash,
        trajectory=torch.stack([step[0, :length] for step in trajectory]).numpy() if keep_trajectory else None,
        bent_copies=tuple(
            BentCopy(rate, noise[row, : lengths[row]].numpy(), lengths[row])
            for row, rate in enumerate(rates)
            if rate is not None
        ),
    )


def cached_inversions(
    runtime: Runtime, requests: Sequence[InversionRequest], cache_dir: Path | None, keep_trajectory: bool = False
) -> list[NoiseRecord]:
    """Inversions read from `cache_dir` when present (keyed by model, prompt, source and rotations), else computed,
    one motion at a time, each stored there as soon as it is done (a killed run loses one inversion at most)."""
    results: list[NoiseRecord | None] = [None] * len(requests)
    paths = [_cache_path(runtime, request, cache_dir) for request in requests]
    missing = []
    for index, (request, path) in enumerate(zip(requests, paths)):
        if path is not None and path.is_file():
            try:
                record = runtime.read_cache(path)
            except InputError as error:  # damaged or foreign: never used, computed again
                log.warning("ignoring the cache entry (%s); inverting again", error)
                record = None
            if (
                record is not None
                and record.source_hash == request.motion.content_hash
                and (not keep_trajectory or record.trajectory is not None)
            ):
                results[index] = record
                log.info("%s: inversion from cache %s", request.motion.path, path)
                continue
        missing.append(index)
    if cache_dir is not None:
        remove_stale_parts(cache_dir)
    if not missing:
        return results  # type: ignore[return-value]
    steps = runtime.model.schedule.step_count
    log.info("inverting %d motion(s), %d steps", len(missing), steps)
    with progress(f"inverting {len(missing)} motion(s)", len(missing) * steps) as advance:
        for index in missing:
            record = invert_request(runtime, requests[index], keep_trajectory, advance)
            results[index] = record
            if paths[index] is not None:
                write_noise_cache(paths[index], record, __version__)
    return results  # type: ignore[return-value]


def _cache_path(runtime: Runtime, request: InversionRequest, cache_dir: Path | None) -> Path | None:
    if cache_dir is None:
        return None
    frames = runtime.model.training_frames
    window = frames if len(request.motion.features) > frames else None
    key = cache_key(runtime.provenance, request.prompt, request.motion.content_hash, tuple(request.bend_rates), window)
    return cache_dir / f"{key}.h5"


def redenoising_errors_cm(
    runtime: Runtime,
    records: Sequence[NoiseRecord],
    motions: Sequence[np.ndarray],
) -> list[tuple[float, float]]:
    """Re-denoise each noise (guidance 1) and compare joints with the source: (root-relative, global) mean error, cm."""
    lengths = [r.length for r in records]
    noise = padded_batch([r.noise[: r.length] for r in records])
    with progress(f"re-denoising {len(records)} noise(s) as a check", runtime.model.schedule.step_count) as advance:
        again = generate(
            runtime.model,
            runtime.encoder,
            [r.prompt for r in records],
            noise.to(runtime.device),
            lengths,
            guidance=1.0,
            dtype=runtime.dtype,
            on_step=lambda t, x, x0: advance(),
        )
    features = runtime.model.normaliser.denormalise(again).cpu().numpy()
    return [
        metrics.reconstruction_error_cm(
            features[row, : record.length].astype(np.float64), source[: record.length].astype(np.float64)
        )
        for row, (record, source) in enumerate(zip(records, motions))
    ]


def invert_files(
    open_runtime: Callable[[], Runtime],
    motions: Sequence[Path],
    out: Path,
    options: LoadOptions,
    prompt: str | None = None,
    bend_rates: tuple[float, ...] = (),
    cache_dir: Path | None = None,
    keep_trajectory: bool = False,
    check: bool = True,
) -> list[InvertedFile]:
    """`momo invert`: each motion's noise into `out` (a .h5 for one motion, else a folder of `<name>.h5`).

    Every input is read and every output checked before the model is opened (`open_runtime`); `check` re-denoises
    each noise and measures how far it lands from its motion.
    """
    single = len(motions) == 1 and out.suffix == ".h5"
    if not single and out.suffix == ".h5":
        raise SettingError("out", str(out), "several motions need a folder, not a .h5 file")
    targets = [out] if single else [out / f"{motion_name(p)}.h5" for p in motions]
    refuse_inputs_as_outputs(targets, motions)
    refuse_duplicates(targets, "inverted motion")
    for target in targets:
        check_writable(target)
    requests = []
    for path in motions:
        motion = read_motion(path, options)
        requests.append(InversionRequest(motion, prompt_of(path, prompt or motion.caption), bend_rates))
    runtime = open_runtime()
    records = cached_inversions(runtime, requests, cache_dir, keep_trajectory)
    for target, record in zip(targets, records):
        write_noise_cache(target, record, __version__)
    errors = (
        redenoising_errors_cm(runtime, records, [r.motion.features for r in requests])
        if check
        else [None] * len(records)
    )
    return [
        InvertedFile(request.motion.path, target, error) for request, target, error in zip(requests, targets, errors)
    ]


def prompt_of(path: str | Path, prompt: str | None) -> str:
    """A motion file's prompt: the one given or its caption, else none (the unconditional text), said in one line."""
    if prompt is not None:
        return prompt
    log.info(
        "%s: no prompt (no caption sidecar %s beside it): inverted without text, as the model's unconditional pass",
        path,
        sidecar_path(Path(path)).name,
    )
    return NO_PROMPT


@dataclass(frozen=True)
class InvertedFile:
    source: Path
    noise: Path
    error_cm: tuple[float, float] | None  # (root-relative, global) mean joint error of the re-denoised noise
