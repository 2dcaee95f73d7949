"""`momo invert MOTION... -o OUT`: motions -> HDF5 noise caches with provenance."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import QuietOption, reported
from momo_tools.cli.options import Bending, Caching, Reading, RuntimeChoice, with_groups


@with_groups(reading=Reading, bending=Bending, runtime=RuntimeChoice, caching=Caching)
def invert(
    motions: Annotated[
        list[Path],
        typer.Argument(metavar="MOTION", help="Features .npy from momo convert, or BVH / AMASS / joints files."),
    ],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="PATH", help="A .h5 file (one motion) or a folder.")],
    prompt: Annotated[
        Optional[str], typer.Option(metavar="TEXT", help="The motions' prompt (default: each one's caption sidecar).")
    ] = None,
    keep_trajectory: Annotated[
        bool, typer.Option("--keep-trajectory", help="Also store x_t after every inversion step.")
    ] = False,
    check: Annotated[
        bool,
        typer.Option("--check/--no-check", help="Re-denoise the noise and report how far it lands from the input."),
    ] = True,
    quiet: QuietOption = False,
    *,
    reading: Reading,
    bending: Bending,
    runtime: RuntimeChoice,
    caching: Caching,
) -> None:
    """DDIM-invert motions (guidance 1, each with its prompt) into noise caches that `momo transfer` takes."""
    options = reading.load_options()
    bent = bending.bend_rates()
    from momo_tools.io.motion_in import require_file

    with reported("invert", quiet):  # before the heavy imports: a missing file is named at once
        for motion in motions:
            require_file(motion)
    from momo_tools.pipeline.inversion import invert_files

    with reported("invert", quiet):
        inverted = invert_files(
            runtime.open, motions, out, options, prompt, bent, caching.folder(), keep_trajectory, check
        )
        for one in inverted:
            print(one.noise)
        for one in inverted:
            if one.error_cm is not None:
                relative, global_ = one.error_cm
                print(
                    f"momo invert: {one.source}: re-denoised noise lands {relative:.2f} cm from the input "
                    f"(mean joint error, root-relative; {global_:.2f} cm global)",
                    file=sys.stderr,
                )
