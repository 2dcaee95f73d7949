"""`momo export` of one motion or many: where each BVH goes, every output checked before the first is written."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from momo_tools.errors import InputError
from momo_tools.io.motion_in import LoadOptions, motion_name
from momo_tools.io.outputs import check_writable, refuse_duplicates, refuse_inputs_as_outputs
from momo_tools.motion.features import FPS
from momo_tools.pipeline.export import export_bvh, transfer_foot_lock
from momo_tools.pipeline.retarget import export_onto_skeleton
from momo_tools.progress import progress


@dataclass(frozen=True)
class ExportSettings:
    fps: float | None = None  # None: the --skeleton file's rate, else the features' 20 fps
    order: str = "ZYX"
    foot_lock: bool | None = None  # None: as a transfer output's sidecar says, else off
    skeleton: Path | None = None  # write onto this BVH's skeleton (pipeline/retarget.py)
    skeleton_map: Path | None = None
    reading: LoadOptions | None = None


def export_targets(motions: Sequence[Path], out: Path) -> list[Path]:
    """Where each motion goes: `out` itself (a .bvh) for one motion, else `out/<name>.bvh` (a folder)."""
    if out.suffix.lower() == ".bvh":
        if len(motions) != 1:
            raise InputError(out, f"is one .bvh file for {len(motions)} motions: give a folder")
        return [out]
    return [out / f"{motion_name(motion)}.bvh" for motion in motions]


def export_files(motions: Sequence[Path], out: Path, settings: ExportSettings) -> list[Path]:
    """`momo export`: each motion as BVH; every output is checked before the first is written."""
    targets = export_targets(motions, out)
    refuse_inputs_as_outputs(targets, list(motions) + ([settings.skeleton] if settings.skeleton else []))
    refuse_duplicates(targets, "export output")
    for target in targets:
        check_writable(target)
    with progress(f"exporting {len(motions)} motion(s)", len(motions), "file") as advance:
        for motion, target in zip(motions, targets):
            transfer_lock, guide = transfer_foot_lock(motion)
            foot_lock = transfer_lock if settings.foot_lock is None else settings.foot_lock
            if settings.skeleton is not None:
                export_onto_skeleton(
                    motion,
                    target,
                    settings.skeleton,
                    joint_map=settings.skeleton_map,
                    fps=settings.fps,
                    foot_lock=foot_lock,
                    options=settings.reading,
                    guide=guide,
                )
            else:
                export_bvh(
                    motion,
                    target,
                    fps=settings.fps or FPS,
                    order=settings.order,
                    foot_lock=foot_lock,
                    options=settings.reading,
                    guide=guide,
                )
            advance()
    return targets
