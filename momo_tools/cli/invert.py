"""`momo invert MOTION... -o OUT`: motions -> HDF5 noise caches with provenance."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    DEFAULT_RATES_TEXT,
    BodyModelsOption,
    CacheOption,
    ClipOption,
    DeviceOption,
    DistilbertOption,
    DtypeOption,
    JointMapOption,
    ModelOption,
    NoCacheOption,
    QuietOption,
    SamplingStepsOption,
    ScaleOption,
    SourceFpsOption,
    TextFeaturesOption,
    TrimOption,
    TrustPickleOption,
    UpOption,
    cache_folder,
    open_runtime_from,
    reading_options,
    reported,
)


def parse_rates(text: str) -> tuple[float, ...]:
    try:
        rates = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        rates = (math.nan,)
    if not all(math.isfinite(rate) and abs(rate) <= 720 for rate in rates):
        raise typer.BadParameter(f"comma-separated degrees per second (at most 720), got {text!r}",
                                 param_hint="--rates")
    return rates


def invert(
    motions: Annotated[list[Path], typer.Argument(metavar="MOTION", help="Features .npy from momo convert, or BVH / AMASS / joints files.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="PATH", help="A .h5 file (one motion) or a folder.")],
    prompt: Annotated[Optional[str], typer.Option(metavar="TEXT", help="The motions' prompt (default: each one's caption sidecar).")] = None,
    keep_trajectory: Annotated[bool, typer.Option("--keep-trajectory", help="Also store x_t after every inversion step.")] = False,
    rotations: Annotated[bool, typer.Option("--rotations", help="Also invert copies whose path bends at the --rates turning rates.")] = False,
    rates: Annotated[str, typer.Option(metavar="DEG/S,...", help="Turning rates of --rotations copies, degrees per second.")] = DEFAULT_RATES_TEXT,
    check: Annotated[bool, typer.Option("--check/--no-check", help="Re-denoise the noise and report how far it lands from the input.")] = True,
    joint_map: JointMapOption = None, scale: ScaleOption = None, up: UpOption = None, fps: SourceFpsOption = None,
    trim: TrimOption = None, body_models: BodyModelsOption = None, trust_pickle: TrustPickleOption = False,
    model: ModelOption = None, text_features: TextFeaturesOption = None, distilbert: DistilbertOption = None,
    clip: ClipOption = None, device: DeviceOption = "auto", dtype: DtypeOption = "float32",
    cache: CacheOption = None, no_cache: NoCacheOption = False,
    sampling_steps: SamplingStepsOption = None, quiet: QuietOption = False,
) -> None:
    """DDIM-invert motions (guidance 1, each with its prompt) into noise caches that `momo transfer` takes."""
    options = reading_options(joint_map, up, fps, scale, trim, body_models, trust_pickle)
    bent = (0.0,) + parse_rates(rates) if rotations else ()
    from momo_tools.io.motion_in import require_file

    with reported("invert", quiet):  # before the heavy imports: a missing file is named at once
        for motion in motions:
            require_file(motion)
    from momo_tools.pipeline.inversion import invert_files

    with reported("invert", quiet):
        def open_model():
            return open_runtime_from(model, text_features, distilbert, clip, device, dtype, sampling_steps)

        inverted = invert_files(open_model, motions, out, options, prompt, bent, cache_folder(cache, no_cache),
                                keep_trajectory, check)
        for one in inverted:
            print(one.noise)
        for one in inverted:
            if one.error_cm is not None:
                relative, global_ = one.error_cm
                print(f"momo invert: {one.source}: re-denoised noise lands {relative:.2f} cm from the input "
                      f"(mean joint error, root-relative; {global_:.2f} cm global)", file=sys.stderr)
