"""The pictures of an evaluation report: the per-pair plot, the best/worst ranking, GIFs redrawn only when stale."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PIL import Image

from momo_tools.pipeline.report_figures import best_and_worst, distribution_plot, pair_gif


def rows_of(humanml3d_ref: Path) -> list[dict]:
    """Figures of real clips: three crops of HumanML3D 012314 scored by simple measures of the crops themselves."""
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    rows = []
    for method, shift in (("momo", 0), ("nearest neighbour", 20)):
        for start in (0, 40, 80):
            crop = features[start + shift : start + shift + 40]
            rows.append(
                {
                    "method": method,
                    "leader": f"crop{start}",
                    "follower": "x",
                    "contact": float(crop[:, 259:263].mean()),
                    "speed": float(np.abs(crop[:, 1:3]).mean()),
                }
            )
    return rows


def test_the_plot_has_a_panel_per_figure(humanml3d_ref: Path, tmp_path: Path) -> None:
    rows = rows_of(humanml3d_ref)
    out = distribution_plot(
        rows, "method", [("contact", "contact share"), ("speed", "root speed")], tmp_path / "pairs.png", "test"
    )
    picture = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert picture.shape[1] == 2 * 420 and picture.shape[0] == 320, "two panels side by side"
    green = ((np.abs(picture - [0x2C, 0xA0, 0x2C]) < 30).all(axis=2)).sum()  # the first group's points and mean
    assert green > 30


def test_best_and_worst_are_the_ends_of_the_ranking(humanml3d_ref: Path) -> None:
    rows = [r for r in rows_of(humanml3d_ref) if r["method"] == "momo"]
    best, worst = best_and_worst(rows, lambda r: r["contact"], count=3)
    ranked = sorted(rows, key=lambda r: r["contact"])
    assert best == [ranked[-1]] and worst == [ranked[0]], "three rows: one at each end, none in both"
    assert best_and_worst(rows[:1], lambda r: r["contact"]) == (rows[:1], [])


def test_a_gif_is_redrawn_only_when_its_output_is_newer(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "out.npy", features[20:50])
    gif = pair_gif(features[:30], features[60:100], tmp_path / "out.npy", ["l", "f", "o"], tmp_path / "g.gif")
    assert Image.open(gif).size == (1200, 400) and Image.open(gif).n_frames == 41, "the longest clip, 40 rows + 1"
    stamp = gif.stat().st_mtime_ns
    pair_gif(features[:30], features[60:100], tmp_path / "out.npy", ["l", "f", "o"], gif)
    assert gif.stat().st_mtime_ns == stamp
    later = stamp / 1e9 + 5
    os.utime(tmp_path / "out.npy", (later, later))
    pair_gif(features[:30], features[60:100], tmp_path / "out.npy", ["l", "f", "o"], gif)
    assert gif.stat().st_mtime_ns != stamp
