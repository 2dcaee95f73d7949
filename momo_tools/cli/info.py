"""`momo info FILE...`: what each file is (motion, features, noise cache, model, sidecar), for people or --json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    reported,
)
from momo_tools.cli.options import Reading, with_groups


@with_groups(reading=Reading)
def info(
    files: Annotated[
        list[Path],
        typer.Argument(
            metavar="FILE",
            help="Motion files, features, noise caches (.h5), "
            "model folders or checkpoints, transfer or convert sidecars (.json).",
        ),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON list of descriptions on stdout.")] = False,
    model: Annotated[
        Optional[Path],
        typer.Option(metavar="PATH", help="The model noise caches are checked against (default: the bundled model)."),
    ] = None,
    *,
    reading: Reading,
) -> None:
    """Describe files: what momo convert would make of a motion, a cache's provenance and whether it fits the
    model in use, a model's architecture and hash."""
    from momo_tools.pipeline.info import as_lines, describe

    options = reading.load_options()
    with reported("info"):
        checked_against = None
        if any(path.name.endswith(".h5") for path in files):
            from momo_tools.model.checkpoint import load_model
            from momo_tools.pipeline.runtime import DEFAULT_MODEL

            checked_against = load_model(model or DEFAULT_MODEL)
        descriptions = [describe(path, options, checked_against) for path in files]
    if as_json:
        print(json.dumps(descriptions, indent=2))
    else:
        print("\n".join(line for description in descriptions for line in as_lines(description)))
