"""`momo view MOTION... -o view.html`: the motions in 3-D in one page that works offline."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    reported,
)
from momo_tools.cli.options import Reading, with_groups


@with_groups(reading=Reading)
def view(
    motions: Annotated[
        list[Path],
        typer.Argument(
            metavar="MOTION",
            help="Features or joints .npy, BVH or AMASS files; a transfer output brings its leader and follower.",
        ),
    ],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="FILE", help="The .html page to write.")],
    caption: Annotated[
        Optional[list[str]],
        typer.Option(metavar="TEXT", help="Captions in order (default: caption sidecars or file names)."),
    ] = None,
    title: Annotated[
        Optional[str], typer.Option(metavar="TEXT", help="The page's title (default: the file names).")
    ] = None,
    *,
    reading: Reading,
) -> None:
    """Write one self-contained HTML page that shows the motions in 3-D, side by side or overlaid: orbit and zoom,
    play, scrub, speed, foot contacts, captions and the leader's path on the floor."""
    from momo_tools.io.outputs import check_writable, refuse_inputs_as_outputs
    from momo_tools.pipeline.view import figures_of, write_view

    if out.suffix.lower() not in (".html", ".htm"):
        raise typer.BadParameter(f"{out}: the page is a .html file", param_hint="--out")
    options = reading.load_options()
    with reported("view"):
        refuse_inputs_as_outputs([out], motions)
        check_writable(out)
        figures, settings = figures_of(motions, caption, options)
        write_view(figures, out, title or " | ".join(p.name for p in motions), settings)
    print(out)
