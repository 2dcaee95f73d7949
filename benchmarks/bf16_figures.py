"""`momo eval bandai` in bf16 beside float32: may `--dtype auto` pick bf16 by default?

Issue 18 makes bf16 the default only if every figure of the Bandai suite stays within 2 % of float32's. On a CPU
with bf16 units (AMX, AVX-512 BF16) or a CUDA GPU the bf16 run is real bf16 autocast; elsewhere bf16 kernels are
emulated in software and run a whole suite for hours, so there the network's products run under
`momo_tools.model.emulated_bf16.EmulatedBf16` (the same bf16 operands and rounding, float32 speed; it errs from
float32 as this CPU's real bf16 kernels do, tests/test_emulated_bf16.py). The figures, not the speed, are what this
measures. Both runs share the noise cache (one entry per precision), so a second run is quick.

    python benchmarks/bf16_figures.py --dataset ../shared/data/bandai-namco/dataset-1 -o DIR [--limit N]

Prints each figure in float32 and bf16, the change in per cent and the verdict; writes DIR/bf16_figures.json.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from momo_tools.cli.common import reported
from momo_tools.model.emulated_bf16 import EmulatedBf16
from momo_tools.pipeline.bandai import BandaiSettings, evaluate_bandai
from momo_tools.pipeline.runtime import auto_dtype, open_runtime, pick_device

TOLERANCE = 0.02
FIGURES = {  # name -> path into report.json
    "inversion cm (root-relative)": ("inversion_cm", "root_relative"),
    "generation skating": ("generation", "generated", "skating"),
    "generation penetration m": ("generation", "generated", "penetration_m"),
    "generation jitter m/s^3": ("generation", "generated", "jitter_m_s3"),
    "transfer leader contact": ("transfer", "momo", "leader_contact"),
    "transfer follower rotation NN": ("transfer", "momo", "follower_rotation_nn"),
    "transfer follower location NN": ("transfer", "momo", "follower_location_nn"),
    "transfer skating": ("transfer", "momo", "skating"),
    "transfer jitter m/s^3": ("transfer", "momo", "jitter_m_s3"),
}


def figure(report: dict, path: tuple[str, ...]) -> float:
    for key in path:
        report = report[key]
    return float(report)


def compare(exact: dict, bf16: dict) -> list[dict]:
    """Each figure in both precisions and bf16's relative change (None where float32's is 0)."""
    rows = []
    for name, path in FIGURES.items():
        a, b = figure(exact, path), figure(bf16, path)
        rows.append({"figure": name, "float32": a, "bf16": b, "change": (b - a) / abs(a) if a else None})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", type=Path, required=True, help="Bandai-Namco dataset-1 (held out)")
    parser.add_argument("-o", "--out", type=Path, required=True, help="folder for both reports and the comparison")
    parser.add_argument("--model", type=Path, default=None, help="model folder (default: the bundled one)")
    parser.add_argument("--cache", type=Path, default=None, help="noise cache folder (default: DIR/cache)")
    parser.add_argument("--limit", type=int, default=None, help="at most N clips, prompts and pairs (a quick look)")
    args = parser.parse_args()
    cache = args.cache or args.out / "cache"
    settings = BandaiSettings(limit=args.limit)
    emulated = auto_dtype(pick_device("auto")) != "bf16"  # no bf16 units where the runs go
    reports = {}
    for precision in ("float32", "bf16"):
        emulating = emulated and precision == "bf16"
        print(
            f"{precision}{' (emulated)' if emulating else ''}: momo eval bandai -> {args.out / precision}",
            file=sys.stderr,
        )
        with reported("bf16_figures"), EmulatedBf16() if emulating else contextlib.nullcontext():
            runtime = open_runtime(args.model, dtype=precision)
            reports[precision] = evaluate_bandai(runtime, args.dataset, args.out / precision, cache, settings)
    rows = compare(reports["float32"], reports["bf16"])
    within = all(row["change"] is None or abs(row["change"]) <= TOLERANCE for row in rows)
    print(f"{'figure':32} {'float32':>10} {'bf16':>10} {'change':>8}")
    for row in rows:
        change = "-" if row["change"] is None else f"{100 * row['change']:+.1f} %"
        print(f"{row['figure']:32} {row['float32']:10.4f} {row['bf16']:10.4f} {change:>8}")
    print(
        f"every figure within {100 * TOLERANCE:g} % of float32: {'yes' if within else 'no'}"
        f"{' (bf16 emulated in float32)' if emulated else ''}"
    )
    (args.out / "bf16_figures.json").write_text(
        json.dumps({"emulated": emulated, "tolerance": TOLERANCE, "within": within, "figures": rows}, indent=1) + "\n"
    )


if __name__ == "__main__":
    main()
