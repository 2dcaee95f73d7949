"""Reports of one suite side by side: the headline figures of each `momo eval` report, the best of each row marked,
and how many figures each report wins against the first, so that choosing between two models (or two settings) is
read off one table rather than two JSON files.

A figure is better higher (similarities, pairs that meet a target) or lower (errors, skating, jitter); reports are
compared only on the same data: a suite's data hashes must agree.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.pipeline.foreign import summary_of


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    higher_is_better: bool | None  # None: shown, not ranked (a pair count, a reference)


def read_report(path: str | Path) -> dict:
    """A `momo eval` report.json (the folder that holds one will do)."""
    path = Path(path)
    if path.is_dir():
        path = path / "report.json"
    try:
        report = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None
    if not isinstance(report, dict) or report.get("suite") not in FIGURES_OF:
        raise InputError(path, f"not a momo eval report (its suite is none of {', '.join(FIGURES_OF)})")
    return report


def bandai_figures(report: dict) -> list[Figure]:
    generated, real = report["generation"]["generated"], report["generation"]["real held-out"]
    momo = report["transfer"]["momo"]
    return [
        Figure("inversion, root-relative cm", report["inversion_cm"]["root_relative"], False),
        Figure("inversion, global cm", report["inversion_cm"]["global"], False),
        Figure(f"generation skating (real {real['skating']:.3f})", generated["skating"], False),
        Figure(f"generation floor penetration mm (real {1000 * real['penetration_m']:.1f})",
               1000 * generated["penetration_m"], False),
        Figure(f"generation jitter m/s³ (real {real['jitter_m_s3']:.0f})", generated["jitter_m_s3"], False),
        Figure("transfer leader contact", momo["leader_contact"], True),
        Figure("transfer follower rotation NN", momo["follower_rotation_nn"], True),
        Figure("transfer follower location NN", momo["follower_location_nn"], True),
        Figure("transfer skating", momo["skating"], False),
        Figure("transfer jitter m/s³", momo["jitter_m_s3"], False),
    ]


def foreign_figures(report: dict) -> list[Figure]:
    """Per setting: all pairs, the pairs outside Bandai's held-out list (foreign rigs), the long leaders."""
    figures = []
    for setting, summary in report["summary"].items():
        rows = [row for row in report["pairs"] if row["setting"] == setting]
        foreign = summary_of([row for row in rows if not row["leader"].startswith("bandai/")])  # as older reports lack
        long = report["summary_long_leaders"][setting]
        figures += [
            Figure(f"{setting}: leader contact, labels", summary["leader_contact"], True),
            Figure(f"{setting}: leader contact, feet", summary["leader_contact_motion"], True),
            Figure(f"{setting}: follower rotation NN", summary["follower_rotation_nn"], True),
            Figure(f"{setting}: pairs with steps within 1 (feet), of {summary['pairs']}",
                   summary["pairs_steps_within_1_motion"], True),
            Figure(f"{setting}: skating", summary["skating"], False),
            Figure(f"{setting}: jitter m/s³, features", summary["jitter_m_s3"], False),
            Figure(f"{setting}: jitter m/s³, BVH", summary["jitter_bvh_m_s3"], False),
            Figure(f"{setting}: the {foreign['pairs']} pairs of foreign clips: follower rotation NN",
                   foreign["follower_rotation_nn"], True),
            Figure(f"{setting}: the {foreign['pairs']} pairs of foreign clips: jitter m/s³, BVH",
                   foreign["jitter_bvh_m_s3"], False),
            Figure(f"{setting}: the {long['pairs']} leaders of 6 s and more: follower rotation NN",
                   long["follower_rotation_nn"], True),
            Figure(f"{setting}: the {long['pairs']} leaders of 6 s and more: steps within 1 (feet)",
                   long["pairs_steps_within_1_motion"], True),
        ]
    return figures


MTB_HIGHER = {"leader_contact": True, "follower_rotation": True, "follower_location": True,
              "leader_trajectory_m": False, "fid": False, "r_precision_top1": True, "r_precision_top2": True,
              "r_precision_top3": True, "matching_score": False, "diversity": None}  # diversity: near real's


def mtb_figures(report: dict) -> list[Figure]:
    momo = report["methods"]["momo"]
    return [Figure(name.replace("_", " "), value, MTB_HIGHER.get(name))
            for name, value in momo.items() if name != "pairs" and isinstance(value, (int, float))]


FIGURES_OF = {"bandai": bandai_figures, "foreign": foreign_figures, "mtb": mtb_figures}
DATA_OF = {"bandai": lambda r: r["dataset"]["hash"],
           "foreign": lambda r: sorted((name, clip["hash"]) for name, clip in r["clips"].items()),
           "mtb": lambda r: (r["data"]["pairs"], r["data"]["scored"], r["settings"].get("mode"))}


def compare_reports(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> str:
    """A markdown table of the reports' figures (columns in the order given, the best value of a row in bold) and,
    for each report after the first, how many ranked figures it wins, loses and ties against the first."""
    if len(paths) < 2:
        raise ValueError("compare needs at least two reports")
    if labels and len(labels) != len(paths):
        raise ValueError(f"{len(labels)} labels for {len(paths)} reports")
    reports = [read_report(path) for path in paths]
    suite = reports[0]["suite"]
    for path, report in zip(paths[1:], reports[1:]):
        if report["suite"] != suite:
            raise InputError(path, f"is a {report['suite']} report; {paths[0]} is a {suite} report")
        if DATA_OF[suite](report) != DATA_OF[suite](reports[0]):
            raise InputError(path, f"was measured on other data than {paths[0]}: its figures are not comparable")
    labels = list(labels) if labels else [_label(path, report) for path, report in zip(paths, reports)]
    tables = [{figure.name: figure for figure in FIGURES_OF[suite](report)} for report in reports]
    names = [name for name in tables[0] if all(name in table for table in tables[1:])]
    lines = [f"| {suite} figure | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    for name in names:
        values = [table[name].value for table in tables]
        best = _best(values, tables[0][name].higher_is_better)
        cells = [(f"**{_format(v)}**" if i in best else _format(v)) for i, v in enumerate(values)]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    ranked = [name for name in names if tables[0][name].higher_is_better is not None]
    for label, table in zip(labels[1:], tables[1:]):
        wins = losses = 0
        for name in ranked:
            sign = _sign(table[name].value, tables[0][name].value, tables[0][name].higher_is_better)
            wins, losses = wins + (sign > 0), losses + (sign < 0)
        lines.append(f"{label} against {labels[0]}: better on {wins}, worse on {losses}, equal on "
                     f"{len(ranked) - wins - losses} of {len(ranked)} ranked figures.")
    return "\n".join(lines) + "\n"


def _label(path: str | Path, report: dict) -> str:
    folder = Path(path) if Path(path).is_dir() else Path(path).parent
    return f"{folder.name} ({report['model']['hash'][:8]})"


def _best(values: Sequence[float], higher_is_better: bool | None) -> set[int]:
    finite = [v for v in values if np.isfinite(v)]
    if higher_is_better is None or not finite:
        return set()
    target = _format(max(finite) if higher_is_better else min(finite))
    return {i for i, v in enumerate(values) if _format(v) == target}  # ties as printed


def _sign(value: float, first: float, higher_is_better: bool) -> int:
    """+1 where `value` beats `first`, -1 where it loses, 0 where they print the same (or one is not a number)."""
    if not (np.isfinite(value) and np.isfinite(first)) or _format(value) == _format(first):
        return 0
    return 1 if (value > first) == higher_is_better else -1


def _format(value: float) -> str:
    if float(value).is_integer() and abs(value) >= 1:
        return f"{value:.0f}"
    return f"{value:.3f}" if abs(value) < 10 else f"{value:.1f}"
