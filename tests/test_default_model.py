"""The bundled default model: the README's main job on the examples, and the direction options on a turning leader."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.eval import metrics, usability
from momo_tools.io.bvh import read_bvh, world_positions
from momo_tools.io.motion_in import convert_file
from momo_tools.motion.features import CONTACTS
from momo_tools.motion.skeleton import SMPL_JOINTS

pytestmark = pytest.mark.slow  # the bundled model end to end

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
LEADER, FOLLOWER = EXAMPLES / "cmu" / "walk.bvh", EXAMPLES / "bandai" / "walk_giant.bvh.gz"


@pytest.fixture()
def cache(tmp_path: Path, monkeypatch) -> Path:
    monkeypatch.setenv("MOMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    return tmp_path / "cache"


def test_the_main_job(tmp_path: Path, cache: Path) -> None:
    """`momo transfer --leader examples/cmu/walk.bvh --follower examples/bandai/walk_giant.bvh.gz -o out.npy --bvh
    --gif`: an output as long as the leader with its steps along its path, a BVH of it whose planted feet stay
    put, the three-panel GIF, the sidecar."""
    result = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            str(LEADER),
            "--follower",
            str(FOLLOWER),
            "-o",
            "out.npy",
            "--bvh",
            "--gif",
            "--device",
            "cpu",
        ],
    )
    assert result.exit_code == 0, result.output
    leader, _ = convert_file(LEADER)
    out = np.load(tmp_path / "out.npy")
    assert out.shape == leader.shape and np.isfinite(out).all()
    assert metrics.leader_contact_similarity(out, leader) > 0.6, "the output keeps the leader's steps"
    bvh = read_bvh(tmp_path / "out.bvh")
    assert len(bvh.values) == len(out) + 1
    assert usability.path_length_ratio(out, leader) == pytest.approx(1.0), "direction path: the leader's trajectory"
    joints = world_positions(bvh)[:, [bvh.names.index(joint) for joint in SMPL_JOINTS]]
    contacts = np.concatenate([leader[:, CONTACTS], leader[-1:, CONTACTS]])
    assert usability.contact_foot_speed(joints, contacts) < 0.1, "the BVH's feet stay where the leader plants them"
    assert (tmp_path / "out.gif").stat().st_size > 10_000
    sidecar = json.loads((tmp_path / "out.json").read_text())
    assert sidecar["model"]["source"].endswith("default_model") and sidecar["follower"]["kind"] == "inverted"


def test_bent_follower_copies_bring_the_path_towards_a_turning_leader(shared: Path) -> None:
    """`benchmarks/direction.py` on its first 4 held-out pairs: leaders bent into walks and runs turning at +-30
    degrees per second, followers straight. With `--rotations` the followers' bent copies let the outputs turn too,
    so their paths come closer to the leaders'; root copy (`--direction copy`) closer still."""
    result = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "direction.py"),
            "--pairs",
            "4",
            "--dataset",
            str(shared / "data" / "bandai-namco" / "dataset-1"),
        ],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)
    distance = {
        name: report[f"augmentation {name}"]["trajectory_distance_m"]
        for name in ("none, direction none", "rotations, direction none", "none, direction copy")
    }
    print(distance)
    assert distance["rotations, direction none"] < 0.85 * distance["none, direction none"], distance
    assert distance["none, direction copy"] < distance["rotations, direction none"], distance


def test_momo_eval_bandai_writes_a_report_and_resumes(shared: Path, tmp_path: Path, cache: Path) -> None:
    """`momo eval bandai --limit 2` with the bundled model: every figure in report.json, finite and in range, the
    tables in report.md; a second run reuses the outputs (no pair transferred again) and gives the same figures."""
    command = [
        "eval",
        "bandai",
        "--dataset",
        str(shared / "data" / "bandai-namco" / "dataset-1"),
        "-o",
        "report",
        "--limit",
        "2",
        "--device",
        "cpu",
    ]
    first = CliRunner().invoke(app, command)
    assert first.exit_code == 0, first.output
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["model"]["source"].endswith("default_model") and report["dataset"]["clips"] == 174
    assert report["inversion_cm"]["clips"] == 2 and 0 < report["inversion_cm"]["root_relative"] < 50
    assert report["generation"]["generated"]["motions"] == 2 and report["generation"]["real held-out"]["motions"] == 174
    for method in ("momo", "nearest neighbour"):
        row = report["transfer"][method]
        assert row["pairs"] == 2 and all(
            0 <= row[name] <= 1
            for name in ("leader_contact", "follower_rotation_nn", "follower_location_nn", "skating")
        )
    assert report["transfer"]["nearest neighbour"]["follower_rotation_nn"] == 1.0, "the baseline is the follower's"
    assert len(report["transfer_pairs"]) == 2 * 4, "two pairs, MoMo and three baselines"
    assert report["transfer"]["latent nearest neighbour"] != report["transfer"]["momo"], "hard attention differs"
    assert report["transfer"]["softmax"]["jitter_m_s3"] < report["transfer"]["nearest neighbour"]["jitter_m_s3"], (
        "a softmax mixture of frames moves more smoothly than frames picked one by one"
    )
    table = (tmp_path / "report" / "report.md").read_text()
    assert "| momo | 2 |" in table and "| nearest neighbour | 2 |" in table
    pictures = report["pictures"]
    assert Image.open(tmp_path / "report" / pictures["plot"]).size[0] >= 800 and "](pairs.png)" in table
    assert len(pictures["best"]) == len(pictures["worst"]) == 1
    assert pictures["best"][0]["score"] >= pictures["worst"][0]["score"]
    momo_rows = [r for r in report["transfer_pairs"] if r["method"] == "momo"]
    assert {pictures["best"][0]["score"], pictures["worst"][0]["score"]} == {
        (r["leader_contact"] + r["follower_rotation_nn"]) / 2 for r in momo_rows
    }
    for entry in pictures["best"] + pictures["worst"]:
        assert Image.open(tmp_path / "report" / entry["gif"]).size == (1200, 400), "leader | follower | output"
    drawn = (tmp_path / "report" / pictures["best"][0]["gif"]).stat().st_mtime_ns
    again = CliRunner().invoke(app, command)
    assert again.exit_code == 0, again.output
    assert "transfer: 2 pairs, each by MoMo and the latent baseline (4 of 4 outputs done before)" in again.stderr
    assert json.loads((tmp_path / "report" / "report.json").read_text())["transfer"] == report["transfer"]
    assert (tmp_path / "report" / pictures["best"][0]["gif"]).stat().st_mtime_ns == drawn, "not redrawn"


def test_momo_eval_foreign_on_a_long_leader_and_resumes(shared: Path, tmp_path: Path, cache: Path) -> None:
    """The suite's first pair (an 8.9 s figure-eight walk, past the model's 6 s crops, onto an old man's walk), each
    direction: path follows the leader's trajectory exactly, none does not; with the feet planted while denoising the
    feet step as the leader's do (2 steps apart without, 0 with); a second run makes nothing again, nor one of a single
    --setting. Smoothed (the default transfer), the planted output jerks less and its feet still step as the
    leader's."""
    args = [
        "eval",
        "foreign",
        "--foreign",
        str(shared / "data" / "foreign"),
        "--examples",
        str(EXAMPLES),
        "-o",
        "foreign",
        "--limit",
        "1",
        "--no-rotations",
        "--device",
        "cpu",
    ]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    report = json.loads((tmp_path / "foreign" / "report.json").read_text())
    summary = report["summary"]
    assert list(summary) == ["none", "copy", "path", "path+plant", "path+plant+smooth"]
    assert report["summary_long_leaders"]["path"]["pairs"] == 1
    assert report["summary_foreign"] == summary, "the one pair is of foreign clips"
    assert summary["path"]["path_ratio"] == pytest.approx(1.0) and summary["path"]["trajectory_m"] < 1e-3
    assert summary["none"]["trajectory_m"] > 0.3
    assert 0 < summary["path"]["seam_jitter"] < 10 and summary["path"]["foot_speed_lock_leader"] < 0.1
    planted, path = summary["path+plant"], summary["path"]  # feet planted while denoising (the default) ...
    assert planted["step_difference_motion"] < 0.5 * path["step_difference_motion"]  # ... step as the leader steps
    assert planted["leader_contact"] > path["leader_contact"] and planted["knee_moved_cm_lock_leader"] < 2.0
    smoothed = summary["path+plant+smooth"]
    assert smoothed["jitter_m_s3"] < 0.9 * planted["jitter_m_s3"] and smoothed["trajectory_m"] < 1e-3
    assert smoothed["step_difference_motion"] <= planted["step_difference_motion"] + 1
    assert "| path | 1 |" in (tmp_path / "foreign" / "report.md").read_text()
    pictures = report["pictures"]
    assert (tmp_path / "foreign" / "pairs.png").is_file() and len(pictures["best"]) == 1 and not pictures["worst"]
    leader_rows = report["clips"][report["pairs"][0]["leader"]]["frames"]
    assert Image.open(tmp_path / "foreign" / pictures["best"][0]["gif"]).n_frames == leader_rows + 1, (
        "the 8.9 s leader, whole"
    )
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0 and again.stderr.count("(1 of 1 outputs done before)") == 5, again.output
    default = CliRunner().invoke(app, args + ["--setting", "path+plant"])  # one setting: the outputs kept
    assert default.exit_code == 0 and default.stderr.count("(1 of 1 outputs done before)") == 1, default.output
    assert list(json.loads((tmp_path / "foreign" / "report.json").read_text())["summary"]) == ["path+plant"]


def test_an_unknown_foreign_setting_is_one_line_before_any_work(tmp_path: Path) -> None:
    (tmp_path / "foreign").mkdir()
    result = CliRunner().invoke(
        app,
        [
            "eval",
            "foreign",
            "--foreign",
            str(tmp_path / "foreign"),
            "-o",
            str(tmp_path / "r"),
            "--setting",
            "path+plant",
            "--setting",
            "walk",
            "--device",
            "cpu",
        ],
    )
    assert result.exit_code == 1 and "--setting walk: takes none, copy, path, path+plant" in result.stderr
    assert result.stderr.count("\n") == 1 and not (tmp_path / "r").exists()
