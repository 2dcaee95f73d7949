"""`momo eval SUITE`: a model's figures on a benchmark, as report.json and report.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    QuietOption,
    parse_range,
    positive_count,
    reported,
)
from momo_tools.cli.help import PlainHelpCommand
from momo_tools.cli.options import Caching, RuntimeChoice, with_groups

eval_app = typer.Typer(
    help="Evaluate a model on a benchmark suite: report.json (every figure and setting, with "
    "hashes) and report.md (the tables).",
    no_args_is_help=True,
    add_completion=False,
)


@eval_app.command("bandai", cls=PlainHelpCommand)
@with_groups(runtime=RuntimeChoice, caching=Caching)
def bandai(
    dataset: Annotated[
        Path, typer.Option(metavar="DIR", help="Bandai-Namco's dataset-1 folder (held out: never train or tune on it).")
    ],
    out: Annotated[
        Path, typer.Option("-o", "--out", metavar="DIR", help="Report folder (report.json, report.md, outputs/).")
    ],
    limit: Annotated[
        Optional[int], typer.Option(metavar="N", help="At most N clips, prompts and pairs (a quick look).")
    ] = None,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of the clips drawn and the generation noise.")] = 0,
    quiet: QuietOption = False,
    *,
    runtime: RuntimeChoice,
    caching: Caching,
) -> None:
    """Held-out Bandai-Namco clips: inversion error, generation quality beside real clips, transfer on the
    held-out pairs beside the nearest-neighbour baseline."""
    from momo_tools.pipeline.bandai import BandaiSettings, evaluate_bandai

    if limit is not None:
        positive_count(limit, "--limit")
    with reported("eval", quiet):
        evaluate_bandai(runtime.open(), dataset, out, caching.folder(), BandaiSettings(seed=seed, limit=limit))
    print(out / "report.md")


@eval_app.command("mtb", cls=PlainHelpCommand)
@with_groups(runtime=RuntimeChoice, caching=Caching)
def mtb(
    humanml3d: Annotated[Path, typer.Option(metavar="DIR", help="HumanML3D: new_joint_vecs/, texts/, test.txt.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="DIR", help="Report folder (report.json, report.md).")],
    evaluator: Annotated[
        Optional[Path],
        typer.Option(
            metavar="DIR",
            help="The T2M evaluator: finest.tar and its mean/std (for FID, R-precision, matching, diversity).",
        ),
    ] = None,
    glove: Annotated[
        Optional[Path], typer.Option(metavar="DIR", help="The evaluator's word vectors (our_vab_data.npy, words, idx).")
    ] = None,
    pairs: Annotated[
        Optional[Path], typer.Option(metavar="FILE", help="[leader_id, follower_id] pairs (default: the 842 of MTB).")
    ] = None,
    mode: Annotated[
        str,
        typer.Option(
            metavar="MODE",
            help="inversion (dataset motions inverted, guidance 1) or gen (members generated from their captions).",
        ),
    ] = "inversion",
    layers: Annotated[str, typer.Option(metavar="START:END", help="Mixing layers (published 1:-1).")] = "1:-1",
    steps: Annotated[str, typer.Option(metavar="START:END", help="Mixing timesteps (published 10:-10).")] = "10:-10",
    guidance: Annotated[float, typer.Option(metavar="SCALE", help="Guidance of generated members.")] = 2.5,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of the crops (published 10).")] = 10,
    limit: Annotated[Optional[int], typer.Option(metavar="N", help="At most N pairs (a quick look).")] = None,
    batch: Annotated[int, typer.Option(metavar="N", help="R-precision batch (published 32).")] = 32,
    published_quirks: Annotated[
        bool,
        typer.Option(
            "--published-quirks",
            help="Score as the published code does: 512 pairs, caption length 22, padding in the similarities.",
        ),
    ] = False,
    quiet: QuietOption = False,
    *,
    runtime: RuntimeChoice,
    caching: Caching,
) -> None:
    """The MoMo Transfer Benchmark: leader -> follower pairs of HumanML3D's test set, MoMo beside the
    nearest-neighbour baseline (the data and the evaluator are the user's; nothing is downloaded)."""
    from momo_tools.pipeline.mtb import MTB_PAIRS, MtbSettings, evaluate_mtb
    from momo_tools.transfer.mixing_window import MixingWindow

    if limit is not None:
        positive_count(limit, "--limit")
    positive_count(batch, "--batch")
    with reported("eval", quiet):
        settings = MtbSettings(
            mode=mode, guidance=guidance, seed=seed, limit=limit, batch=batch, published_quirks=published_quirks
        )
        opened = runtime.open()
        window = MixingWindow.from_ranges(
            len(opened.model.denoiser.layers),
            opened.model.schedule.trained_step_count,
            *parse_range(layers, "--layers"),
            *parse_range(steps, "--steps"),
        )
        evaluate_mtb(opened, humanml3d, out, caching.folder(), settings, window, evaluator, glove, pairs or MTB_PAIRS)
    print(out / "report.md")


@eval_app.command("foreign", cls=PlainHelpCommand)
@with_groups(runtime=RuntimeChoice, caching=Caching)
def foreign(
    foreign: Annotated[
        Path,
        typer.Option(
            metavar="DIR", help="The foreign clips (../shared/data/foreign; held out: never train or tune on them)."
        ),
    ],
    out: Annotated[
        Path,
        typer.Option("-o", "--out", metavar="DIR", help="Report folder (report.json, report.md, clips/, outputs/)."),
    ],
    examples: Annotated[
        Optional[Path],
        typer.Option(metavar="DIR", help="The repository's examples/ folder (its pairs are left out without it)."),
    ] = None,
    bandai: Annotated[
        Optional[Path], typer.Option(metavar="DIR", help="Bandai-Namco's dataset-1 folder: adds its 60 held-out pairs.")
    ] = None,
    limit: Annotated[Optional[int], typer.Option(metavar="N", help="At most N pairs (a quick look).")] = None,
    rotations: Annotated[
        bool,
        typer.Option("--rotations/--no-rotations", help="Also run every direction with the followers' bent copies."),
    ] = True,
    setting: Annotated[
        Optional[list[str]],
        typer.Option(
            metavar="NAME",
            help="Only this setting: none, copy, path, "
            "path+plant or path+plant+smooth (repeat for several; "
            "default: all).",
        ),
    ] = None,
    quiet: QuietOption = False,
    *,
    runtime: RuntimeChoice,
    caching: Caching,
) -> None:
    """Transfers between clips of rigs nobody tuned on: for each --direction (and path with the feet planted while
    denoising, the default), with and without --rotations, path and pace against the leader, steps, planted-foot
    speed with and without the foot lock, jitter, seams."""
    from momo_tools.pipeline.foreign import SETTINGS, ForeignSettings, evaluate_foreign

    if limit is not None:
        positive_count(limit, "--limit")
    with reported("eval", quiet):
        evaluate_foreign(
            runtime.open(),
            foreign,
            examples,
            out,
            caching.folder(),
            ForeignSettings(limit=limit, rotations=rotations, setting=tuple(setting or SETTINGS)),
            bandai,
        )
    print(out / "report.md")


def _values(text: str, option: str) -> tuple[float, ...]:
    """A comma-separated list of numbers ("" for none)."""
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise typer.BadParameter(f"comma-separated numbers, got {text!r}", param_hint=option) from None


def _settings_list(text: str) -> tuple[str, ...]:
    """A ';'-separated list of option values, each maybe comma-separated itself ("" for none)."""
    return tuple(value.strip() for value in text.split(";") if value.strip())


@eval_app.command("steering", cls=PlainHelpCommand)
@with_groups(runtime=RuntimeChoice, caching=Caching)
def steering(
    out: Annotated[
        Path, typer.Option("-o", "--out", metavar="DIR", help="Report folder (report.json, report.md, PNGs, outputs/).")
    ],
    dataset_2: Annotated[
        Optional[Path],
        typer.Option("--dataset-2", metavar="DIR", help="Bandai-Namco's dataset-2 clips: the tuning pairs."),
    ] = None,
    cmu_extra: Annotated[
        Optional[Path], typer.Option(metavar="DIR", help="The cmu-extra clips: more tuning pairs (with --dataset-2).")
    ] = None,
    foreign: Annotated[
        Optional[Path],
        typer.Option(metavar="DIR", help="The foreign clips: the held-out pairs of momo eval foreign instead."),
    ] = None,
    examples: Annotated[
        Optional[Path], typer.Option(metavar="DIR", help="The repository's examples/ (their held-out pairs too).")
    ] = None,
    strength: Annotated[
        str, typer.Option(metavar="S,...", help="--strength values swept (empty: none).")
    ] = "0,0.25,0.5,0.75,1",
    variation: Annotated[str, typer.Option(metavar="V,...", help="--variation values swept (empty: none).")] = (
        "0.25,0.5,0.9"
    ),
    takes: Annotated[int, typer.Option(metavar="K", help="Takes per pair and variation.")] = 3,
    weight: Annotated[
        str, typer.Option(metavar="W,...", help="The first follower's --follower-weight swept (empty: none).")
    ] = "0,0.25,0.5,0.75,1",
    parts: Annotated[
        str, typer.Option(metavar="P;...", help="--parts values swept, ';' between them (e.g. 'arms;left_arm,head').")
    ] = "arms;legs;upper;left_arm",
    mix: Annotated[
        str,
        typer.Option(
            metavar="B;...", help="--mix values swept, ';' between them (empty: none), beside self-attention."
        ),
    ] = "cross-attention;feed-forward;cross-attention,feed-forward",
    transfer_steps: Annotated[
        str,
        typer.Option(metavar="N,...", help="--transfer-steps values swept beside every step (empty: none)."),
    ] = "",
    attention: Annotated[
        bool,
        typer.Option(
            "--attention/--no-attention", help="Also the default transfers with --attention, and what they explain."
        ),
    ] = True,
    limit: Annotated[Optional[int], typer.Option(metavar="N", help="At most N pairs (a quick look).")] = None,
    quiet: QuietOption = False,
    *,
    runtime: RuntimeChoice,
    caching: Caching,
) -> None:
    """What each of momo transfer's dials does: --strength, --takes/--variation, --follower-weight, --parts and --mix
    swept over tuning pairs (dataset-2, cmu-extra) or the held-out pairs (foreign), and what --attention records
    explain; figures and one PNG of curves per dial."""
    from momo_tools.pipeline.steering_eval import SteeringSweep, evaluate_steering, heldout_trios, tuning_trios

    if (dataset_2 is None) == (foreign is None):
        raise typer.BadParameter("give --dataset-2 (tuning pairs) or --foreign (held-out pairs)")
    if limit is not None:
        positive_count(limit, "--limit")
    sweep_values = (_values(strength, "--strength"), _values(variation, "--variation"), _values(weight, "--weight"))
    with reported("eval", quiet):
        part_sets, mixes = _settings_list(parts), _settings_list(mix)
        fewer_steps = tuple(int(v) if v.is_integer() else v for v in _values(transfer_steps, "--transfer-steps"))
        sweep = SteeringSweep(
            *sweep_values[:2],
            takes,
            sweep_values[2],
            part_sets,
            mixes,
            fewer_steps,
            attention,
            limit,  # type: ignore[arg-type]
        )
        if dataset_2 is not None:
            trios, motions = tuning_trios(dataset_2, cmu_extra)
        else:
            assert foreign is not None
            trios, motions = heldout_trios(foreign, examples)
        which = "tuning" if dataset_2 is not None else "held-out"
        evaluate_steering(runtime.open(), trios, motions, which, out, caching.folder(), sweep)
    print(out / "report.md")


@eval_app.command("compare", cls=PlainHelpCommand)
def compare(
    reports: Annotated[
        list[Path],
        typer.Argument(
            metavar="REPORT...",
            help="Two or more report.json files (or their folders) of one suite, the reference first.",
        ),
    ],
    label: Annotated[
        Optional[list[str]],
        typer.Option(metavar="NAME", help="A column's name, once per report (default: folder and model hash)."),
    ] = None,
) -> None:
    """Reports side by side: a markdown table of their headline figures (the best of each row in bold) and how many
    figures each wins against the first."""
    from momo_tools.pipeline.compare import compare_reports

    if len(reports) < 2:
        raise typer.BadParameter("compare needs at least two reports", param_hint="REPORT...")
    if label and len(label) != len(reports):
        raise typer.BadParameter(f"{len(label)} names for {len(reports)} reports", param_hint="--label")
    with reported("eval", quiet=True):
        print(compare_reports(reports, label), end="")
