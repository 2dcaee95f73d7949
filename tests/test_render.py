"""`momo render`: frames, panels, figures inside the picture, captions; bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence
from typer.testing import CliRunner

from momo_tools.cli.main import app


def test_three_panels_at_twenty_fps(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "leader.npy", features[:60])
    np.save(tmp_path / "follower.npy", features[60:100])
    np.save(tmp_path / "joints.npy", np.load(humanml3d_ref / "new_joints" / "012314.npy")[:50])
    result = CliRunner().invoke(
        app,
        [
            "render",
            str(tmp_path / "leader.npy"),
            str(tmp_path / "follower.npy"),
            str(tmp_path / "joints.npy"),
            "-o",
            str(tmp_path / "out.gif"),
            "--caption",
            "leader",
            "--caption",
            "follower",
        ],
    )
    assert result.exit_code == 0, result.output
    gif = Image.open(tmp_path / "out.gif")
    durations = [frame.info["duration"] for frame in ImageSequence.Iterator(gif)]
    assert abs(sum(durations) - 61 * 50) <= 61, "the longest clip (60 rows + 1 frame) at 20 fps"
    width, height = gif.size
    assert width == 3 * height and height >= 400, "three square panels of at least 400 pixels side by side"

    def picture(index: int) -> np.ndarray:
        gif.seek(index)
        return np.asarray(gif.convert("RGB")).astype(int)

    def coloured(image: np.ndarray) -> np.ndarray:  # bones and contact marks, not the grey grid or an ended figure
        return np.abs(image - image.mean(axis=2, keepdims=True)).max(axis=2) > 60

    for index in (0, gif.n_frames - 1):
        image = picture(index)
        for panel in range(3):
            part = coloured(image)[:, panel * height : (panel + 1) * height]
            rows, cols = np.nonzero(part)
            if index == gif.n_frames - 1 and panel > 0:  # the follower (41 frames) and joints (50) have ended
                grey = (np.abs(image[:, panel * height : (panel + 1) * height] - 0xB5) < 12).all(axis=2)
                assert len(rows) < 20 and grey.sum() > 100, "an ended clip is shown greyed at its last frame"
                continue
            assert len(rows) > 50, f"panel {panel} shows a figure"
            assert rows.min() > 0 and rows.max() < height - 1 and cols.min() > 0 and cols.max() < height - 1
    amber = [((np.abs(picture(i) - [0xF2, 0xB7, 0x05]) < 30).all(axis=2)).sum() for i in range(0, gif.n_frames, 5)]
    assert sum(a > 5 for a in amber) >= len(amber) // 2, "planted feet are marked"


def test_bvh_input_and_bad_input(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[1]
    ok = CliRunner().invoke(app, ["render", str(repo / "examples" / "cmu" / "walk.bvh"), "-o", str(tmp_path / "w.gif")])
    assert ok.exit_code == 0, ok.output
    gif = Image.open(tmp_path / "w.gif")
    places = []
    for index in (0, gif.n_frames - 1):
        gif.seek(index)
        picture = np.asarray(gif.convert("RGB")).astype(int)
        rows, cols = np.nonzero(np.abs(picture - picture.mean(axis=2, keepdims=True)).max(axis=2) > 60)
        assert rows.max() - rows.min() > 0.25 * gif.size[1], "the figure stays readable"
        assert rows.min() > 0 and rows.max() < gif.size[1] - 1 and cols.min() > 0 and cols.max() < gif.size[0] - 1
        places.append(cols.mean())
    assert abs(places[1] - places[0]) > 0.3 * gif.size[0], "the camera frames the whole path: the walker crosses it"
    np.save(tmp_path / "bad.npy", np.zeros((10, 21, 3)))
    bad = CliRunner().invoke(app, ["render", str(tmp_path / "bad.npy"), "-o", str(tmp_path / "bad.gif")])
    assert bad.exit_code == 1 and "bad.npy: shape (10, 21, 3)" in bad.stderr
    assert not (tmp_path / "bad.gif").exists() and not list(tmp_path.glob(".*part*"))


def test_mp4_holds_every_frame_at_twenty_fps(humanml3d_ref: Path, tmp_path: Path) -> None:
    """MP4 through the ffmpeg that imageio-ffmpeg ships (the `video` extra): the same frames as the GIF."""
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    np.save(tmp_path / "clip.npy", np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")[:40])
    result = CliRunner().invoke(app, ["render", str(tmp_path / "clip.npy"), "-o", str(tmp_path / "clip.mp4")])
    assert result.exit_code == 0, result.output
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "clip.mp4"))
    meta = next(reader)
    frames = [np.frombuffer(frame, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for frame in reader]
    assert meta["fps"] == 20 and meta["size"] == (400, 400) and len(frames) == 41
    coloured = np.abs(frames[0].astype(int) - frames[0].mean(axis=2, keepdims=True)).max(axis=2) > 60
    assert coloured.sum() > 50, "the figure is drawn"
    assert not list(tmp_path.glob(".*part*"))
