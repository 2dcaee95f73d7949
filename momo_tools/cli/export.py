"""`momo export MOTION -o out.bvh`: any motion -> BVH (SMPL-22 skeleton, or the user's own)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    BodyModelsOption,
    JointMapOption,
    QuietOption,
    ScaleOption,
    TrimOption,
    TrustPickleOption,
    UpOption,
    reading_options,
    reported,
)


def export(
    motion: Annotated[Path, typer.Argument(metavar="MOTION", help="Features .npy (T, 263) from convert/generate/"
                                           "transfer, joints (T, 22, 3), or any file momo convert reads.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="FILE", help="The BVH file to write.")],
    fps: Annotated[float, typer.Option(metavar="FPS", help="Frame rate of the BVH (the motion is resampled from "
                                                           "20 fps).")] = 20.0,
    rotation_order: Annotated[str, typer.Option(metavar="ORDER", help="Euler channel order of every joint, e.g. ZYX "
                                                                      "or XYZ.")] = "ZYX",
    foot_lock: Annotated[Optional[bool], typer.Option("--foot-lock/--no-foot-lock", help="Hold each foot still "
                                                      "where it is planted (default: on for a transfer output, by "
                                                      "the contacts its transfer chose; off otherwise).",
                                                      show_default=False)] = None,
    skeleton: Annotated[Optional[Path], typer.Option(metavar="FILE", help="Write onto this BVH's skeleton (its "
                                                     "joints, channels and rotation orders; unmapped joints keep "
                                                     "their rest pose).")] = None,
    skeleton_map: Annotated[Optional[Path], typer.Option(metavar="FILE", help="JSON map from SMPL joints to "
                                                         "--skeleton's joints (default: a preset detected from its "
                                                         "names).")] = None,
    joint_map: JointMapOption = None, scale: ScaleOption = None, up: UpOption = None,
    source_fps: Annotated[Optional[float], typer.Option(metavar="FPS", help="Source frame rate of MOTION when it is "
                                                        "not features (momo convert's --fps).")] = None,
    trim: TrimOption = None, body_models: BodyModelsOption = None, trust_pickle: TrustPickleOption = False,
    quiet: QuietOption = False,
) -> None:
    """Write a motion as BVH, rotations solved from the joint positions with twists that follow the body."""
    from momo_tools.io.outputs import check_writable, refuse_inputs_as_outputs

    if out.suffix.lower() != ".bvh":
        raise typer.BadParameter("the output is a .bvh file", param_hint="--out")
    if not (math.isfinite(fps) and 0 < fps <= 1000):
        raise typer.BadParameter("must be a frame rate from 0 to 1000", param_hint="--fps")
    options = reading_options(joint_map, up, source_fps, scale, trim, body_models, trust_pickle, "--source-fps")
    with reported("export", quiet):
        from momo_tools.pipeline.export import transfer_foot_lock

        refuse_inputs_as_outputs([out], [motion] + ([skeleton] if skeleton else []))
        check_writable(out)
        transfer_lock, lock_contacts = transfer_foot_lock(motion)
        foot_lock = transfer_lock if foot_lock is None else foot_lock
        if skeleton is not None:
            from momo_tools.pipeline.retarget import export_onto_skeleton

            export_onto_skeleton(motion, out, skeleton, joint_map=skeleton_map, fps=fps, foot_lock=foot_lock,
                                 options=options, lock_contacts=lock_contacts)
        else:
            from momo_tools.pipeline.export import export_bvh

            export_bvh(motion, out, fps=fps, order=rotation_order, foot_lock=foot_lock, options=options,
                       lock_contacts=lock_contacts)
    print(out)
