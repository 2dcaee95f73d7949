"""Speed figures, printed (run with `python -m pytest -m benchmark -s`); never asserted against the clock."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from momo_tools.io.bvh import read_bvh
from momo_tools.io.motion_in import convert_file

pytestmark = pytest.mark.benchmark


def _long_joints(humanml3d_ref, frames: int) -> np.ndarray:
    """About `frames` frames of real motion: the Bandai reference walks, played back and forth, end to end."""
    clips = [np.load(p) for p in sorted((humanml3d_ref / "bandai_cases").glob("*.joints.npy"))]
    pieces, total = [], 0
    while total < frames:
        for clip in clips:
            clip = clip - clip[0, 0] * [1, 0, 1] + (pieces[-1][-1, 0] * [1, 0, 1] if pieces else 0)
            pieces.append(clip)
            total += len(clip)
    return np.concatenate(pieces)[:frames]


def test_joints_to_features_command_throughput(humanml3d_ref, tmp_path):
    frames = 100_000
    source = tmp_path / "long.npy"
    np.save(source, _long_joints(humanml3d_ref, frames))
    timings = []
    for _ in range(3):
        start = time.perf_counter()
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "momo_tools.cli.main",
                "convert",
                str(source),
                "-o",
                str(tmp_path / "out.npy"),
                "--force",
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
        timings.append(time.perf_counter() - start)
        assert run.returncode == 0, run.stderr
    best = min(timings)
    print(
        f"\nmomo convert joints.npy ({frames} frames) -> features: best of 3 {best:.2f} s = "
        f"{frames / best:,.0f} frames/s"
        f" (target > 28,000; published code ~3,700 as a command)"
    )


def test_zoo_conversion_throughput(zoo):
    files = [f for f in sorted(zoo.glob("*.bvh")) if "first6frames" not in f.name]
    frames = sum(read_bvh(f).frame_count for f in files)
    start = time.perf_counter()
    for path in files:
        convert_file(path)
    elapsed = time.perf_counter() - start
    print(
        f"\nzoo BVH -> features in-process: {len(files)} files, {frames} source frames in {elapsed:.2f} s"
        f" = {frames / elapsed:,.0f} source frames/s"
    )


def test_transfer_speed_published_architecture(shared):
    """One transfer at 12 x 512, T = 196: our schedule against the published one, float32 and bf16 (minutes)."""
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "transfer_speed.py"
    subprocess.run([sys.executable, str(script), "--repeats", "3"], check=True)


def test_bf16_figures_beside_float32(bandai1, tmp_path):
    """`momo eval bandai` in bf16 beside float32 on a quick subset (emulated bf16 on CPUs without bf16 units)."""
    import json

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "bf16_figures.py"
    subprocess.run(
        [sys.executable, str(script), "--dataset", str(bandai1), "-o", str(tmp_path), "--limit", "2"],
        check=True,
        timeout=1800,
    )
    figures = json.loads((tmp_path / "bf16_figures.json").read_text())["figures"]
    assert len(figures) == 9 and all(row["bf16"] == row["bf16"] for row in figures)  # no NaN
