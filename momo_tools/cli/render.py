"""`momo render MOTION... -o out.gif`: stick figures side by side."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    reported,
)
from momo_tools.cli.options import Reading, with_groups


@with_groups(reading=Reading)
def render(
    motions: Annotated[
        list[Path],
        typer.Argument(metavar="MOTION", help="Features or joints .npy, BVH or AMASS files, one panel each."),
    ],
    out: Annotated[
        Path, typer.Option("-o", "--out", metavar="FILE", help="A .gif, or .mp4 with an ffmpeg (the video extra).")
    ],
    caption: Annotated[
        Optional[list[str]],
        typer.Option(metavar="TEXT", help="Panel captions in order (default: caption sidecars or file names)."),
    ] = None,
    *,
    reading: Reading,
) -> None:
    """Render motions as stick-figure animations at 20 fps, side by side, with a ground grid and their captions."""
    from momo_tools.io.outputs import check_writable, refuse_inputs_as_outputs
    from momo_tools.pipeline.render import read_clip
    from momo_tools.pipeline.render import render as draw

    captions = list(caption or [])
    if len(captions) > len(motions):
        raise typer.BadParameter(f"{len(captions)} captions for {len(motions)} motions", param_hint="--caption")
    options = reading.load_options()
    with reported("render"):
        refuse_inputs_as_outputs([out], motions)
        check_writable(out)
        clips = [read_clip(path, captions[i] if i < len(captions) else None, options) for i, path in enumerate(motions)]
        draw(clips, out)
    print(out)
