"""`momo export MOTION -o out.bvh`: features or joints -> BVH (SMPL-22 skeleton, or the user's own)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer


def export(
    motion: Annotated[Path, typer.Argument(metavar="MOTION", help="Features .npy (T, 263) from convert/generate/transfer, or joints "
                                                "(T, 22, 3).")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="FILE", help="The BVH file to write.")],
    fps: Annotated[float, typer.Option(metavar="FPS", help="Frame rate of the BVH (the motion is resampled from 20 fps).")] = 20.0,
    rotation_order: Annotated[str, typer.Option(metavar="ORDER", help="Euler channel order of every joint, e.g. ZYX or XYZ.")] = "ZYX",
    foot_lock: Annotated[bool, typer.Option("--foot-lock", help="Hold each foot still where the features mark it in contact.")] = False,
    skeleton: Annotated[Optional[Path], typer.Option(metavar="FILE", help="Write onto this BVH's skeleton (its joints, channels and "
                                                         "rotation orders; unmapped joints keep their rest pose).")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(metavar="FILE", help="JSON map from SMPL joints to --skeleton's joints "
                                                           "(default: a preset detected from its names).")] = None,
) -> None:
    """Write a motion as BVH, rotations solved from the joint positions with twists that follow the body."""
    from momo_tools.errors import InputError

    if out.suffix.lower() != ".bvh":
        raise typer.BadParameter("the output is a .bvh file", param_hint="--out")
    if fps <= 0:
        raise typer.BadParameter("must be positive", param_hint="--fps")
    try:
        if skeleton is not None:
            from momo_tools.retarget import export_onto_skeleton

            export_onto_skeleton(motion, out, skeleton, joint_map=joint_map, fps=fps, foot_lock=foot_lock)
        else:
            from momo_tools.export import export_bvh

            export_bvh(motion, out, fps=fps, order=rotation_order, foot_lock=foot_lock)
    except (InputError, ValueError) as error:
        print(f"momo export: error: {error}", file=sys.stderr)
        raise typer.Exit(1) from None
    print(out)
