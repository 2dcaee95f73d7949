"""`momo generate --prompt TEXT -o OUT.npy`: text -> HumanML3D features with the diffusion model."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    MAX_SECONDS,
    QuietOption,
    reported,
)
from momo_tools.cli.options import RuntimeChoice, with_groups
from momo_tools.motion.features import frames_of


@with_groups(runtime=RuntimeChoice)
def generate(
    prompt: Annotated[str, typer.Option(metavar="TEXT", help="What the motion shows.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="FILE", help="Features .npy (T, 263), 20 fps.")],
    length: Annotated[float, typer.Option(metavar="SECONDS", help="Seconds (20 frames each).")] = 6.0,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of the starting noise.")] = 0,
    noise: Annotated[
        Optional[Path], typer.Option(metavar="FILE", help="Start from this noise cache (.h5) instead of a seed.")
    ] = None,
    guidance: Annotated[float, typer.Option(metavar="SCALE", help="Classifier-free guidance scale.")] = 2.5,
    noise_out: Annotated[
        Optional[Path],
        typer.Option(
            metavar="FILE",
            help="Also write the starting noise as a cache (.h5), so the motion can lead or follow a transfer.",
        ),
    ] = None,
    quiet: QuietOption = False,
    *,
    runtime: RuntimeChoice,
) -> None:
    """Generate a motion from a prompt (DDIM, eta 0)."""
    from momo_tools.pipeline.generate import generate_file

    if out.suffix != ".npy":
        raise typer.BadParameter("the output is a features .npy", param_hint="--out")
    if not (math.isfinite(length) and 0 < length <= MAX_SECONDS):
        raise typer.BadParameter(f"must be between 0 and {MAX_SECONDS:g} seconds", param_hint="--length")
    if not math.isfinite(guidance):
        raise typer.BadParameter("must be a number", param_hint="--guidance")
    with reported("generate", quiet):
        generate_file(lambda: runtime.open(), prompt, out, frames_of(length), seed, noise, guidance, noise_out)
        print(out)
