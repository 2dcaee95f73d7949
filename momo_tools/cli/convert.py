"""`momo convert INPUT... -o OUT`: BVH / AMASS npz / joints -> HumanML3D 263-d features."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    QuietOption,
    positive_count,
    reported,
)
from momo_tools.cli.options import Reading, with_groups


@with_groups(reading=Reading)
def convert(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            metavar="INPUT", help="BVH (.bvh, .bvh.gz), AMASS .npz, joints .npy (T, 22, 3), or folders of them."
        ),
    ],
    out: Annotated[
        Path,
        typer.Option("-o", "--out", metavar="PATH", help="A .npy file (one input) or a folder (HumanML3D layout)."),
    ],
    text: Annotated[
        Optional[str],
        typer.Option(metavar="CAPTION", help="Caption for every input (default: a .txt sidecar beside each)."),
    ] = None,
    mirror: Annotated[
        bool, typer.Option("--mirror", help="Also write the left/right mirrored copy M<name>, as HumanML3D does.")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", metavar="N", help="Parallel processes.")] = 1,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Convert again even where the outputs are current (same input content, options and toolkit version).",
        ),
    ] = False,
    shard: Annotated[
        Optional[str],
        typer.Option(
            metavar="I/N",
            help="Convert only every N-th input from the I-th (0-based), to split a corpus over machines.",
        ),
    ] = None,
    quiet: QuietOption = False,
    *,
    reading: Reading,
) -> None:
    """Convert motion files to HumanML3D 263-d features (20 fps), exactly as the published processing does.

    An output is skipped only when its provenance (a .json sidecar, or momo-convert.json in a folder) shows it was
    made from the same input content with the same options by this toolkit version."""
    from momo_tools.errors import InputError, SettingError
    from momo_tools.pipeline.convert import (
        check_input_kind,
        collect_jobs,
        convert_single,
        convert_to_folder,
        parse_shard,
        select_shard,
    )

    options = reading.load_options()
    positive_count(jobs, "--jobs")
    try:
        shard_range = parse_shard(shard) if shard else None
    except SettingError as error:
        raise typer.BadParameter(error.problem, param_hint="--shard") from None
    with reported("convert", quiet):
        for item in inputs:
            check_input_kind(item)
        if out.suffix.lower() == ".npy":
            if len(inputs) != 1 or inputs[0].is_dir() or mirror:
                raise typer.BadParameter(
                    "a .npy output takes exactly one input file (and no --mirror); give a folder", param_hint="-o"
                )
            source = inputs[0]
            written, notes, rows = convert_single(source, out, options, force, text)
            if not quiet:
                print(f"{source}: {'; '.join(notes)}" + (f"; {rows} rows" if written else f" ({out})"), file=sys.stderr)
            print(out)
            return
        job_list = select_shard(collect_jobs(inputs, text), shard_range)
        if not job_list:
            raise InputError(inputs[0], f"no motion files found in {', '.join(map(str, inputs))}")
        results = convert_to_folder(job_list, out, options, mirror=mirror, force=force, workers=jobs)
    counts = {status: sum(r.status == status for r in results) for status in ("written", "skipped", "failed")}
    print(
        f"converted {counts['written']}, up to date {counts['skipped']}, failed {counts['failed']} -> {out}",
        file=sys.stderr,
    )
    print(out)
    if counts["failed"]:
        raise typer.Exit(1)
