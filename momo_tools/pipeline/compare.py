"""Reports of one suite side by side: the headline figures of each `momo eval` report, the best of each row marked,
and how many figures each report wins against the first, so that choosing between two models (or two settings) is
read off one table rather than two JSON files.

A figure is better higher (similarities, pairs that meet a target) or lower (errors, skating, jitter); reports are
compared only on the same data: a suite's data hashes must agree. A figure that is a mean (or count) over transfer
pairs also gets the paired difference from the first report with its 95 % bootstrap interval over the pairs, so a
win within the pairs' own spread reads as one (16 pairs of 0-or-1 similarities move their mean by 0.1 by chance).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError, MomoError
from momo_tools.pipeline.foreign import LONG, is_bandai_pair


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    higher_is_better: bool | None  # None: shown, not ranked (a pair count, a reference)
    pairs: dict[tuple, float] | None = None  # the per-pair values the figure sums up, where the report has them
    count: bool = False  # the figure counts pairs (a sum of 0/1 values) rather than averaging them


def _per_pair(rows: list[dict], name: str) -> dict[tuple, float]:
    """{(leader, follower, occurrence): value}: pairs matched across reports by their clips, in order."""
    seen: dict[tuple, int] = {}
    values = {}
    for row in rows:
        key = (row["leader"], row["follower"])
        seen[key] = seen.get(key, -1) + 1
        values[(*key, seen[key])] = float(row[name])
    return values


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
    rows = [row for row in report.get("transfer_pairs", []) if row["method"] == "momo"]

    def transfer(label: str, name: str, higher: bool) -> Figure:
        return Figure(label, momo[name], higher, _per_pair(rows, name) if rows else None)

    return [
        Figure("inversion, root-relative cm", report["inversion_cm"]["root_relative"], False),
        Figure("inversion, global cm", report["inversion_cm"]["global"], False),
        Figure(f"generation skating (real {real['skating']:.3f})", generated["skating"], False),
        Figure(
            f"generation floor penetration mm (real {1000 * real['penetration_m']:.1f})",
            1000 * generated["penetration_m"],
            False,
        ),
        Figure(f"generation jitter m/s³ (real {real['jitter_m_s3']:.0f})", generated["jitter_m_s3"], False),
        transfer("transfer leader contact", "leader_contact", True),
        transfer("transfer follower rotation NN", "follower_rotation_nn", True),
        transfer("transfer follower location NN", "follower_location_nn", True),
        transfer("transfer skating", "skating", False),
        transfer("transfer jitter m/s³", "jitter_m_s3", False),
    ]


def foreign_figures(report: dict) -> list[Figure]:
    """Per setting: all pairs, the pairs outside Bandai's held-out list (foreign rigs), the long leaders."""
    figures = []
    for setting in report["summary"]:
        rows = [row for row in report["pairs"] if row["setting"] == setting]
        foreign = [row for row in rows if not is_bandai_pair(row)]
        long = [row for row in rows if report["clips"][row["leader"]]["frames"] >= LONG]

        def mean(label: str, subset: list[dict], name: str, higher: bool) -> Figure:
            values = _per_pair(subset, name)
            return Figure(f"{setting}: {label}", float(np.nanmean(list(values.values()))), higher, values)

        def count(label: str, subset: list[dict], name: str) -> Figure:
            values = {key: float(value <= 1) for key, value in _per_pair(subset, name).items()}
            return Figure(f"{setting}: {label}", sum(values.values()), True, values, count=True)

        figures += [
            mean("leader contact, labels", rows, "leader_contact", True),
            mean("leader contact, feet", rows, "leader_contact_motion", True),
            mean("follower rotation NN", rows, "follower_rotation_nn", True),
            count(f"pairs with steps within 1 (feet), of {len(rows)}", rows, "step_difference_motion"),
            mean("skating", rows, "skating", False),
            mean("jitter m/s³, features", rows, "jitter_m_s3", False),
            mean("jitter m/s³, BVH", rows, "jitter_bvh_m_s3", False),
            mean(
                f"the {len(foreign)} pairs of foreign clips: follower rotation NN",
                foreign,
                "follower_rotation_nn",
                True,
            ),
            mean(f"the {len(foreign)} pairs of foreign clips: jitter m/s³, BVH", foreign, "jitter_bvh_m_s3", False),
            mean(f"the {len(long)} leaders of 6 s and more: follower rotation NN", long, "follower_rotation_nn", True),
            count(f"the {len(long)} leaders of 6 s and more: steps within 1 (feet)", long, "step_difference_motion"),
        ]
    return figures


MTB_HIGHER = {
    "leader_contact": True,
    "follower_rotation": True,
    "follower_location": True,
    "leader_trajectory_m": False,
    "fid": False,
    "r_precision_top1": True,
    "r_precision_top2": True,
    "r_precision_top3": True,
    "matching_score": False,
    "diversity": None,
}  # diversity: near real's


def mtb_figures(report: dict) -> list[Figure]:
    momo = report["methods"]["momo"]
    rows = [row for row in report.get("pairs_figures", []) if row["method"] == "momo"]
    return [
        Figure(
            name.replace("_", " "),
            value,
            MTB_HIGHER.get(name),
            _per_pair(rows, name) if rows and name in rows[0] else None,
        )
        for name, value in momo.items()
        if name != "pairs" and isinstance(value, (int, float))
    ]


FIGURES_OF = {"bandai": bandai_figures, "foreign": foreign_figures, "mtb": mtb_figures}
DATA_OF = {
    "bandai": lambda r: r["dataset"]["hash"],
    "foreign": lambda r: sorted((name, clip["hash"]) for name, clip in r["clips"].items()),
    "mtb": lambda r: (r["data"]["pairs"], r["data"]["scored"], r["settings"].get("mode")),
}


def compare_reports(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> str:
    """A markdown table of the reports' figures (columns in the order given, the best value of a row in bold) and,
    for each report after the first, how many ranked figures it wins, loses and ties against the first."""
    if len(paths) < 2:
        raise MomoError("compare needs at least two reports")
    if labels and len(labels) != len(paths):
        raise MomoError(f"{len(labels)} labels for {len(paths)} reports")
    reports = [read_report(path) for path in paths]
    suite = reports[0]["suite"]
    for path, report in zip(paths[1:], reports[1:]):
        if report["suite"] != suite:
            raise InputError(path, f"is a {report['suite']} report; {paths[0]} is a {suite} report")
        if DATA_OF[suite](report) != DATA_OF[suite](reports[0]):
            raise InputError(path, f"was measured on other data than {paths[0]}: its figures are not comparable")
    labels = list(labels) if labels else [_label(path, report) for path, report in zip(paths, reports)]
    tables = [{figure.name: figure for figure in _figures(path, report)} for path, report in zip(paths, reports)]
    names = [name for name in tables[0] if all(name in table for table in tables[1:])]
    later = labels[1:]
    lines = [
        f"| {suite} figure | "
        + " | ".join(labels)
        + " | "
        + " | ".join(f"{label} - {labels[0]} (95 % interval over the pairs)" for label in later)
        + " |",
        "|---|" + "---:|" * (len(labels) + len(later)),
    ]
    tally = {label: {"better": 0, "worse": 0, "clear better": 0, "clear worse": 0} for label in later}
    ranked = [name for name in names if tables[0][name].higher_is_better is not None]
    for name in names:
        first = tables[0][name]
        values = [table[name].value for table in tables]
        best = _best(values, first.higher_is_better)
        cells = [(f"**{_format(v)}**" if i in best else _format(v)) for i, v in enumerate(values)]
        differences = []
        for label, table in zip(later, tables[1:]):
            interval = paired_interval(first, table[name])
            differences.append(
                "" if interval is None else f"{interval[0]:+.3g} ({interval[1]:+.3g}, {interval[2]:+.3g})"
            )
            if first.higher_is_better is None:
                continue
            sign = _sign(table[name].value, first.value, first.higher_is_better)
            clear = interval is not None and (interval[1] > 0 or interval[2] < 0)
            if sign:
                kind = "better" if sign > 0 else "worse"
                tally[label][kind] += 1
                tally[label][f"clear {kind}"] += clear
        lines.append(f"| {name} | " + " | ".join(cells + differences) + " |")
    lines.append("")
    for label in later:
        counts = tally[label]
        lines.append(
            f"{label} against {labels[0]}: better on {counts['better']} ({counts['clear better']} beyond "
            f"the pairs' 95 % interval), worse on {counts['worse']} ({counts['clear worse']} beyond it), "
            f"equal on {len(ranked) - counts['better'] - counts['worse']} of {len(ranked)} ranked figures."
        )
    return "\n".join(lines) + "\n"


def _figures(path: str | Path, report: dict) -> list[Figure]:
    try:
        return FIGURES_OF[report["suite"]](report)
    except (KeyError, TypeError, IndexError) as error:
        raise InputError(path, f"an incomplete {report['suite']} report (no {error})") from None


def paired_interval(first: Figure, other: Figure, resamples: int = 2000) -> tuple[float, float, float] | None:
    """`other` - `first` over the pairs both hold, with its 95 % bootstrap interval (pairs resampled, seeded):
    the difference of means, or of counts for a count; None where the reports hold no per-pair values."""
    if first.pairs is None or other.pairs is None:
        return None
    keys = [
        key
        for key in first.pairs
        if key in other.pairs and np.isfinite(first.pairs[key]) and np.isfinite(other.pairs[key])
    ]
    if not keys:
        return None
    differences = np.array([other.pairs[key] - first.pairs[key] for key in keys])
    scale = len(keys) if first.count else 1
    draws = np.random.default_rng(0).integers(len(keys), size=(resamples, len(keys)))
    means = differences[draws].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(differences.mean() * scale), float(low * scale), float(high * scale)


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
