"""`momo export MOTION... -o out.bvh|DIR`: any motion -> BVH (SMPL-22 skeleton, or the user's own)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import QuietOption, reported
from momo_tools.cli.options import ExportReading, with_groups


@with_groups(reading=ExportReading)
def export(
    motions: Annotated[
        list[Path],
        typer.Argument(
            metavar="MOTION",
            help="Features .npy (T, 263) from convert/"
            "generate/transfer, joints (T, 22, 3), or any file momo convert "
            "reads.",
        ),
    ],
    out: Annotated[
        Path,
        typer.Option("-o", "--out", metavar="FILE|DIR", help="The BVH file to write, or for several motions a folder."),
    ],
    fps: Annotated[
        Optional[float],
        typer.Option(
            metavar="FPS",
            help="Frame rate of the BVH, resampled from 20 fps (default: --skeleton's rate, else 20).",
            show_default=False,
        ),
    ] = None,
    rotation_order: Annotated[
        str, typer.Option(metavar="ORDER", help="Euler channel order of every joint, e.g. ZYX or XYZ.")
    ] = "ZYX",
    foot_lock: Annotated[
        Optional[bool],
        typer.Option(
            "--foot-lock/--no-foot-lock",
            help="Hold each foot still "
            "where it is planted (default: on for a transfer output, by "
            "the contacts its transfer chose; off otherwise).",
            show_default=False,
        ),
    ] = None,
    skeleton: Annotated[
        Optional[Path],
        typer.Option(
            metavar="FILE",
            help="Write onto this BVH's skeleton (its "
            "joints, channels and rotation orders; unmapped joints keep "
            "their rest pose).",
        ),
    ] = None,
    skeleton_map: Annotated[
        Optional[Path],
        typer.Option(
            metavar="FILE",
            help="JSON map from SMPL joints to --skeleton's joints (default: found from its hierarchy and names).",
        ),
    ] = None,
    quiet: QuietOption = False,
    *,
    reading: ExportReading,
) -> None:
    """Write motions as BVH, rotations solved from the joint positions with twists that follow the body."""
    from momo_tools.pipeline.export_files import ExportSettings, export_files

    if len(motions) == 1 and out.suffix.lower() != ".bvh":
        raise typer.BadParameter("one motion is written to a .bvh file", param_hint="--out")
    if fps is not None and not (math.isfinite(fps) and 0 < fps <= 1000):
        raise typer.BadParameter("must be a frame rate from 0 to 1000", param_hint="--fps")
    options = reading.load_options()
    settings = ExportSettings(fps, rotation_order, foot_lock, skeleton, skeleton_map, options)
    with reported("export", quiet):
        written = export_files(motions, out, settings)
    for path in written:
        print(path)
