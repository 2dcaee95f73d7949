"""`momo view`: the page's data against the files it shows, the side-by-side layout, a transfer output with its
leader and follower, and the page itself in a real headless Chromium: figures drawn where their joints project,
stepping through the controls, no console errors."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.motion.skeleton import humanml3d_skeleton
from momo_tools.pipeline.view import read_figure, side_offsets

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"  # Debian's chromium package (.ci/run installs it)
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


def page_data(html: Path) -> dict:
    match = re.search(r'<script id="momo-data" type="application/json">(.*?)</script>', html.read_text(), re.S)
    return json.loads(match.group(1))


@pytest.fixture()
def clips(tmp_path: Path, humanml3d_ref: Path) -> Path:
    """A walk as features (with its caption), the CMU run as BVH, and joints of another clip."""
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "walk.npy", features[8:48])
    (tmp_path / "walk.txt").write_text("a person walks forward slowly\n")
    shutil.copy(REPO / "examples" / "cmu" / "run.bvh", tmp_path / "run.bvh")
    np.save(tmp_path / "joints.npy", np.load(humanml3d_ref / "new_joints" / "012314.npy")[:30])
    return tmp_path


def test_the_page_holds_the_motions_as_read(clips: Path) -> None:
    out = clips / "view.html"
    result = CliRunner().invoke(
        app, ["view", str(clips / "walk.npy"), str(clips / "run.bvh"), str(clips / "joints.npy"), "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    data = page_data(out)
    assert [f["name"] for f in data["figures"]] == ["walk", "run", "joints"]
    assert data["figures"][0]["caption"] == "a person walks forward slowly"
    for figure, name in zip(data["figures"], ("walk.npy", "run.bvh", "joints.npy")):
        expected = read_figure(clips / name)
        joints = np.array(figure["joints"]).reshape(-1, 22, 3)
        np.testing.assert_allclose(joints, expected.joints, atol=5.1e-4)  # millimetres
        assert np.array_equal(np.array(figure["contacts"]).reshape(-1, 4), expected.contacts)
    walk = np.load(clips / "walk.npy")
    assert np.array_equal(np.array(data["figures"][0]["contacts"]).reshape(-1, 4)[:-1], walk[:, 259:263] > 0.5)
    assert 0 < np.array(data["figures"][2]["contacts"]).sum() < 30 * 4, "a joints file's contacts are measured"
    assert "http" not in re.sub(r'<script id="momo-data".*?</script>', "", out.read_text(), flags=re.S), (
        "nothing is fetched"
    )


def test_side_by_side_paths_keep_apart(clips: Path) -> None:
    figures = [read_figure(clips / name) for name in ("walk.npy", "run.bvh", "joints.npy")]
    offsets = side_offsets(figures)
    paths = [f.joints[:, 0, [0, 2]] + offset for f, offset in zip(figures, offsets)]
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            gap = np.linalg.norm(paths[i][:, None] - paths[j][None], axis=-1).min()
            assert gap > 1.0, f"figures {i} and {j} come within {gap:.2f} m"


def test_bad_input_is_one_line(clips: Path) -> None:
    (clips / "bad.npy").write_bytes(b"not an array")
    for args, words in (([str(clips / "bad.npy")], "bad.npy"), ([str(clips / "missing.bvh")], "no such file")):
        result = CliRunner().invoke(app, ["view", *args, "-o", str(clips / "v.html")])
        assert result.exit_code == 1 and words in result.output, result.output
        assert not (clips / "v.html").exists()
    refused = CliRunner().invoke(app, ["view", str(clips / "walk.npy"), "-o", str(clips / "walk.npy")])
    assert refused.exit_code != 0 and np.load(clips / "walk.npy").shape == (40, 263)


def project(points: np.ndarray, camera: dict) -> np.ndarray:
    """[N, 3] world points -> [N, 2] CSS pixels, by the camera the page reports (look-at, vertical fov)."""
    eye, target = np.array(camera["eye"]), np.array(camera["target"])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    focal = camera["height"] / 2 / np.tan(camera["fov"] / 2)
    d = points - eye
    depth = d @ forward
    return np.stack(
        [camera["width"] / 2 + d @ right / depth * focal, camera["height"] / 2 - d @ up / depth * focal], axis=-1
    )


def colour(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing: .ci/run installs Debian's chromium package")
        pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        yield chromium
        chromium.close()


def test_the_page_draws_each_figure_where_its_joints_project(clips: Path, browser) -> None:
    from PIL import Image

    out = clips / "view.html"
    assert (
        CliRunner().invoke(app, ["view", str(clips / "walk.npy"), str(clips / "run.bvh"), "-o", str(out)]).exit_code
        == 0
    )
    data = page_data(out)
    chains = humanml3d_skeleton().kinematic_chains
    page = browser.new_page(viewport={"width": 1000, "height": 800}, device_scale_factor=1)
    errors: list[str] = []
    page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(out.as_uri())
    page.click("#play")  # pause: the picture then changes only by the controls
    assert not page.evaluate("momoView.playing()")
    page.locator("#scrub").fill("5")
    shots = {}
    for step in range(3):
        frame = page.evaluate("momoView.frame()")
        assert frame == 5 + 6 * step
        frames = max(figure["frames"] for figure in data["figures"])
        assert page.locator("#counter").inner_text().startswith(f"frame {frame + 1} / {frames} ")
        shot = clips / f"frame{frame}.png"
        page.locator("#canvas").screenshot(path=str(shot))
        picture = np.asarray(Image.open(shot).convert("RGB")).astype(int)
        camera = page.evaluate("momoView.camera()")
        assert picture.shape[:2] == (camera["height"], camera["width"])
        for figure, offset in zip(data["figures"], page.evaluate("momoView.offsets()")):
            joints = np.array(figure["joints"]).reshape(-1, 22, 3)[min(frame, figure["frames"] - 1)]
            joints = joints + [offset[0], 0.0, offset[1]]
            shades = (
                [colour(figure["colour"]), colour(figure["light"])] if frame < figure["frames"] else [colour("#b0b0b0")]
            )
            hits = []
            for chain in chains:  # each bone's midpoint, within 2 pixels
                for a, b in zip(chain[:-1], chain[1:]):
                    u, v = np.round(project(((joints[a] + joints[b]) / 2)[None], camera)[0]).astype(int)
                    patch = picture[v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3)
                    hits.append(min(np.abs(patch - shade).max(axis=1).min() for shade in shades) < 40)
            assert np.mean(hits) >= 0.9, f"{figure['name']} at frame {frame}: {np.mean(hits):.2f} of bones drawn"
        shots[frame] = picture
        for _ in range(6):
            page.keyboard.press("ArrowRight")
    first, *others = shots.values()
    assert all(np.abs(first - other).max() > 0 for other in others), "stepping changes the picture"
    page.click("#play")
    page.wait_for_timeout(400)
    assert page.evaluate("momoView.playing()") and page.evaluate("momoView.frame()") != 17, "play runs on"
    assert errors == []
    page.close()
