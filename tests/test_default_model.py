"""The bundled default model: the README's main job on the examples, and the direction options on a turning leader."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.eval import metrics
from momo_tools.io.bvh import read_bvh
from momo_tools.io.motion_in import convert_file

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
    --gif`: an output as long as the leader with its steps, a BVH of it, the three-panel GIF, the sidecar."""
    result = CliRunner().invoke(app, ["transfer", "--leader", str(LEADER), "--follower", str(FOLLOWER), "-o", "out.npy",
                                      "--bvh", "--gif", "--device", "cpu"])
    assert result.exit_code == 0, result.output
    leader, _ = convert_file(LEADER)
    out = np.load(tmp_path / "out.npy")
    assert out.shape == leader.shape and np.isfinite(out).all()
    assert metrics.leader_contact_similarity(out, leader) > 0.6, "the output keeps the leader's steps"
    assert len(read_bvh(tmp_path / "out.bvh").values) == len(out) + 1
    assert (tmp_path / "out.gif").stat().st_size > 10_000
    sidecar = json.loads((tmp_path / "out.json").read_text())
    assert sidecar["model"]["source"].endswith("default_model") and sidecar["follower"]["kind"] == "inverted"


def test_bent_follower_copies_bring_the_path_towards_a_turning_leader(shared: Path) -> None:
    """`benchmarks/direction.py` on its first 4 held-out pairs: leaders bent into walks and runs turning at +-30
    degrees per second, followers straight. With `--rotations` the followers' bent copies let the outputs turn too,
    so their paths come closer to the leaders'; root copy (`--direction copy`) closer still."""
    result = subprocess.run([sys.executable, str(BENCHMARKS / "direction.py"), "--pairs", "4",
                             "--dataset", str(shared / "data" / "bandai-namco" / "dataset-1")],
                            capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)
    distance = {name: report[f"augmentation {name}"]["trajectory_distance_m"]
                for name in ("none, direction none", "rotations, direction none", "none, direction copy")}
    print(distance)
    assert distance["rotations, direction none"] < 0.85 * distance["none, direction none"], distance
    assert distance["none, direction copy"] < distance["rotations, direction none"], distance
