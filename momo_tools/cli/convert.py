"""`momo convert INPUT... -o OUT`: BVH / AMASS npz / joints -> HumanML3D 263-d features."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.errors import InputError


def _fail(message: str) -> typer.Exit:
    print(f"momo convert: error: {message}", file=sys.stderr)
    return typer.Exit(1)


def convert(
    inputs: Annotated[list[Path], typer.Argument(help="BVH (.bvh, .bvh.gz), AMASS .npz, joints .npy (T, 22, 3), or folders of them.")],
    out: Annotated[Path, typer.Option("-o", "--out", help="A .npy file (one input) or a folder (HumanML3D layout).")],
    text: Annotated[Optional[str], typer.Option(help="Caption for every input (default: a .txt sidecar beside each).")] = None,
    joint_map: Annotated[Optional[Path], typer.Option(help="JSON map from SMPL joint names to source joint names.")] = None,
    scale: Annotated[Optional[float], typer.Option(help="Metres per file unit (default: detected from the leg length).")] = None,
    up: Annotated[Optional[str], typer.Option(help="The file's up axis: y, z, or auto (where the head is above the "
                                                   "pelvis). Default: auto for BVH, y for joints.")] = None,
    fps: Annotated[Optional[float], typer.Option(help="Source frame rate (default: the BVH header's; 20 for joints).")] = None,
    trim: Annotated[Optional[str], typer.Option(help="START:END source frames to keep (disables leading-frame detection).")] = None,
    body_models: Annotated[Optional[Path], typer.Option(help="Folder of SMPL/SMPL-H/SMPL-X body models (AMASS input).")] = None,
    mirror: Annotated[bool, typer.Option(help="Also write the left/right mirrored copy M<name>, as HumanML3D does.")] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="Parallel processes.")] = 1,
    force: Annotated[bool, typer.Option(help="Rewrite outputs that are newer than their inputs.")] = False,
    shard: Annotated[Optional[str], typer.Option(help="i/n: convert only every n-th input from the i-th (0-based), "
                                                      "to split a corpus over machines.")] = None,
) -> None:
    """Convert motion files to HumanML3D 263-d features (20 fps), exactly as the published processing does."""
    from momo_tools.convert import (
        check_input_kind,
        collect_jobs,
        convert_file,
        convert_to_folder,
        parse_shard,
        select_shard,
    )
    from momo_tools.io.atomic import save_npy
    from momo_tools.io.motion_in import LoadOptions, parse_trim

    if up not in (None, "y", "z", "auto"):
        raise typer.BadParameter("must be y, z or auto", param_hint="--up")
    try:
        trim_range = parse_trim(trim) if trim else None
    except ValueError as error:
        raise typer.BadParameter(str(error), param_hint="--trim") from None
    try:
        shard_range = parse_shard(shard) if shard else None
    except ValueError as error:
        raise typer.BadParameter(str(error), param_hint="--shard") from None
    options = LoadOptions(joint_map=joint_map, scale=scale, up=up, fps=fps, trim=trim_range, body_models=body_models)
    try:
        for item in inputs:
            check_input_kind(item)
        if out.suffix.lower() == ".npy":
            if len(inputs) != 1 or inputs[0].is_dir() or mirror:
                raise typer.BadParameter("a .npy output takes exactly one input file (and no --mirror); give a folder",
                                         param_hint="-o")
            source = inputs[0]
            if not force and out.is_file() and out.stat().st_mtime >= source.stat().st_mtime:
                print(f"{source}: up to date ({out})", file=sys.stderr)
            else:
                features, notes = convert_file(source, options)
                save_npy(out, features)
                print(f"{source}: {'; '.join(notes)}; {len(features)} rows", file=sys.stderr)
            print(out)
            return
        job_list = select_shard(collect_jobs(inputs, text), shard_range)
    except InputError as error:
        raise _fail(str(error)) from None
    if not job_list:
        raise _fail(f"no motion files found in {', '.join(map(str, inputs))}")
    results = convert_to_folder(job_list, out, options, mirror=mirror, force=force, workers=jobs)
    counts = {status: sum(r.status == status for r in results) for status in ("written", "skipped", "failed")}
    print(f"converted {counts['written']}, up to date {counts['skipped']}, failed {counts['failed']} -> {out}",
          file=sys.stderr)
    print(out)
    if counts["failed"]:
        raise typer.Exit(1)
