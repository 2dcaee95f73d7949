"""`momo render MOTION... -o out.gif`: stick figures side by side."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer


def render(
    motions: Annotated[list[Path], typer.Argument(metavar="MOTION", help="Features or joints .npy, BVH or AMASS files, one panel each.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="FILE", help="A .gif, or .mp4 with an ffmpeg (the video extra).")],
    caption: Annotated[Optional[list[str]], typer.Option(metavar="TEXT", help="Panel captions in order (default: caption sidecars "
                                                              "or file names).")] = None,
    fps: Annotated[float, typer.Option(metavar="FPS", help="Frame rate of the motions (features and joints are 20 fps).")] = 20.0,
) -> None:
    """Render motions as stick-figure animations, side by side, with a ground grid and their captions."""
    from momo_tools.errors import InputError
    from momo_tools.render import read_clip, render as draw

    captions = list(caption or [])
    if len(captions) > len(motions):
        raise typer.BadParameter(f"{len(captions)} captions for {len(motions)} motions", param_hint="--caption")
    try:
        clips = [read_clip(path, captions[i] if i < len(captions) else None) for i, path in enumerate(motions)]
        draw(clips, out, fps=fps)
    except (InputError, ValueError, RuntimeError) as error:
        print(f"momo render: error: {error}", file=sys.stderr)
        raise typer.Exit(1) from None
    print(out)
