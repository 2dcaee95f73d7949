"""`momo render`: frames, panels, figures inside the picture, captions; bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageSequence
from typer.testing import CliRunner

from momo_tools.cli.main import app


def test_three_panels_at_twenty_fps(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "leader.npy", features[:60])
    np.save(tmp_path / "follower.npy", features[60:100])
    np.save(tmp_path / "joints.npy", np.load(humanml3d_ref / "new_joints" / "012314.npy")[:50])
    result = CliRunner().invoke(app, ["render", str(tmp_path / "leader.npy"), str(tmp_path / "follower.npy"),
                                      str(tmp_path / "joints.npy"), "-o", str(tmp_path / "out.gif"),
                                      "--caption", "leader", "--caption", "follower"])
    assert result.exit_code == 0, result.output
    gif = Image.open(tmp_path / "out.gif")
    durations = [frame.info["duration"] for frame in ImageSequence.Iterator(gif)]
    assert abs(sum(durations) - 61 * 50) <= 61, "the longest clip (60 rows + 1 frame) at 20 fps"
    width, height = gif.size
    assert width == 3 * height, "three square panels side by side"
    for index in (0, gif.n_frames - 1):
        gif.seek(index)
        picture = np.asarray(gif.convert("RGB")).astype(int)
        coloured = (np.abs(picture - picture.mean(axis=2, keepdims=True)).max(axis=2) > 60)  # bones, not grey grid
        for panel in range(3):
            part = coloured[:, panel * height : (panel + 1) * height]
            rows, cols = np.nonzero(part)
            assert len(rows) > 50, f"panel {panel} shows a figure"
            assert rows.min() > 0 and rows.max() < height - 1 and cols.min() > 0 and cols.max() < height - 1


def test_bvh_input_and_bad_input(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[1]
    ok = CliRunner().invoke(app, ["render", str(repo / "examples" / "cmu" / "walk.bvh"), "-o", str(tmp_path / "w.gif")])
    assert ok.exit_code == 0, ok.output
    gif = Image.open(tmp_path / "w.gif")
    for index in (0, gif.n_frames - 1):
        gif.seek(index)
        picture = np.asarray(gif.convert("RGB")).astype(int)
        rows, _ = np.nonzero(np.abs(picture - picture.mean(axis=2, keepdims=True)).max(axis=2) > 60)
        assert rows.max() - rows.min() > 0.55 * gif.size[1], "the camera follows the walker: the figure stays large"
    np.save(tmp_path / "bad.npy", np.zeros((10, 21, 3)))
    bad = CliRunner().invoke(app, ["render", str(tmp_path / "bad.npy"), "-o", str(tmp_path / "bad.gif")])
    assert bad.exit_code == 1 and "bad.npy: shape (10, 21, 3)" in bad.stderr
    assert not (tmp_path / "bad.gif").exists() and not list(tmp_path.glob(".*part*"))
