"""`momo eval SUITE`: a model's figures on a benchmark, as report.json and report.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    CacheOption,
    ClipOption,
    DeviceOption,
    DistilbertOption,
    DtypeOption,
    ModelOption,
    NoCacheOption,
    TextFeaturesOption,
    cache_folder,
    open_runtime_from,
    positive_count,
    reported,
)
from momo_tools.cli.help import PlainHelpCommand

eval_app = typer.Typer(help="Evaluate a model on a benchmark suite: report.json (every figure and setting, with "
                            "hashes) and report.md (the tables).", no_args_is_help=True, add_completion=False)


@eval_app.command("bandai", cls=PlainHelpCommand)
def bandai(
    dataset: Annotated[Path, typer.Option(metavar="DIR", help="Bandai-Namco's dataset-1 folder (held out: never "
                                                              "train or tune on it).")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Report folder (report.json, report.md, "
                                                                         "outputs/).")],
    limit: Annotated[Optional[int], typer.Option(metavar="N", help="At most N clips, prompts and pairs (a quick "
                                                                   "look).")] = None,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of the clips drawn and the generation noise.")] = 0,
    model: ModelOption = None, text_features: TextFeaturesOption = None, distilbert: DistilbertOption = None,
    clip: ClipOption = None, device: DeviceOption = "auto", dtype: DtypeOption = "float32",
    cache: CacheOption = None, no_cache: NoCacheOption = False,
) -> None:
    """Held-out Bandai-Namco clips: inversion error, generation quality beside real clips, transfer on the
    held-out pairs beside the nearest-neighbour baseline."""
    from momo_tools.pipeline.evaluation import BandaiSettings, evaluate_bandai

    if limit is not None:
        positive_count(limit, "--limit")
    with reported("eval"):
        runtime = open_runtime_from(model, text_features, distilbert, clip, device, dtype)
        evaluate_bandai(runtime, dataset, out, cache_folder(cache, no_cache),
                        BandaiSettings(seed=seed, limit=limit))
    print(out / "report.md")
