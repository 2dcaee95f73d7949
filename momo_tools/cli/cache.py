"""`momo cache list|clean`: the noise cache folder."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import CacheOption, cache_folder, reported
from momo_tools.cli.help import PlainHelpCommand

cache_app = typer.Typer(
    help="List or clean the noise cache (default $MOMO_CACHE or ~/.cache/momo/noise).",
    no_args_is_help=True,
    add_completion=False,
)


@cache_app.command("list", cls=PlainHelpCommand)
def list_entries(cache: CacheOption = None) -> None:
    """One line per entry: path, size, age, prompt (damaged entries say so)."""
    from momo_tools.pipeline.cache import cache_entries

    folder = cache_folder(cache, False)
    with reported("cache"):
        entries = cache_entries(folder)
    for entry in entries:
        what = entry.prompt if entry.prompt is not None else "(damaged: would be recomputed)"
        print(f"{entry.path}\t{entry.bytes / 1024:.0f} KiB\t{entry.age_days:.1f} days\t{what}")
    total = sum(e.bytes for e in entries)
    print(f"{len(entries)} entries, {total / 2**20:.1f} MiB in {folder}", file=sys.stderr)


@cache_app.command("clean", cls=PlainHelpCommand)
def clean(
    older_than: Annotated[
        Optional[float],
        typer.Option(metavar="DAYS", help="Remove only entries older than this (default: every entry)."),
    ] = None,
    damaged: Annotated[bool, typer.Option("--damaged", help="Remove only damaged entries.")] = False,
    cache: CacheOption = None,
) -> None:
    """Remove cache entries (and parts left by killed runs); inversions are recomputed when next needed."""
    from momo_tools.pipeline.cache import clean_cache

    folder = cache_folder(cache, False)
    with reported("cache"):
        removed = clean_cache(Path(folder), older_than, damaged)
    for entry in removed:
        print(entry.path)
    print(f"removed {len(removed)} entries, {sum(e.bytes for e in removed) / 2**20:.1f} MiB", file=sys.stderr)
