"""--parts: the follower's style on some body parts, the leader's motion elsewhere. The channel masks held against
the feature layout, and `momo transfer --parts` (option, manifest line, sidecar) on the small checkpoint: the joints
outside the parts stay the leader's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from momo_tools.errors import SettingError
from momo_tools.motion.body_parts import (
    PARTS,
    boundary_joints,
    leader_channels,
    outside_joints,
    part_channels,
    part_joints,
    seam_bones,
)
from momo_tools.motion.features import CONTACTS, POSITIONS, ROTATIONS, VELOCITIES, Joint
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.pipeline.transfer.steering import PARTS_HELD_SHARE, Steering
from tests.test_model_commands import momo
from tests.test_steering import _led_by_walk, _transfer


def test_the_leaders_channels_are_everything_outside_the_parts() -> None:
    arms = leader_channels(("arms",))
    assert arms[:4].all() and arms[VELOCITIES][:3].all(), "the root is always the leader's"
    assert arms[CONTACTS].all(), "the legs are outside the arms: their contacts are the leader's"
    for joint in range(1, 22):
        position = slice(POSITIONS.start + 3 * (joint - 1), POSITIONS.start + 3 * joint)
        rotation = slice(ROTATIONS.start + 6 * (joint - 1), ROTATIONS.start + 6 * joint)
        velocity = slice(VELOCITIES.start + 3 * joint, VELOCITIES.start + 3 * (joint + 1))
        leaders = joint not in PARTS["arms"]
        for channels in (position, rotation, velocity):
            assert (arms[channels] == leaders).all(), f"joint {Joint(joint).name}"
    left_leg = leader_channels(("left_leg",))
    assert list(left_leg[CONTACTS]) == [False, False, True, True], "a foot's contacts go with its leg"
    assert leader_channels(("upper", "legs")).sum() == 4 + 3  # the root's channels alone stay the leader's
    assert len(part_channels(("left_arm",), ROTATIONS)) == 4 * 6
    assert part_joints(("arms", "left_arm")) == tuple(sorted(int(j) for j in PARTS["arms"]))
    assert boundary_joints(("arms",)) == (Joint.SPINE3, Joint.LEFT_COLLAR, Joint.RIGHT_COLLAR)
    assert seam_bones(("arms",)) == (Joint.LEFT_COLLAR, Joint.RIGHT_COLLAR)
    assert part_joints(("lower",)) == part_joints(("legs",))
    with pytest.raises(SettingError, match="tail"):
        Steering(parts=("arms", "tail"))


def _outside(path: str, leader: np.ndarray, parts: tuple[str, ...]) -> float:
    """Mean distance (cm) of the root-relative joints outside `parts` from the leader's."""
    out = recover_from_ric(np.load(path).astype(np.float64))
    ref = recover_from_ric(leader[: len(out)].astype(np.float64))
    outside = list(outside_joints(parts))
    return float(np.linalg.norm((out - out[:, :1])[:, outside] - (ref - ref[:, :1])[:, outside], axis=-1).mean() * 100)


def test_parts_keep_the_leader_outside_them_by_option_and_manifest(small_published: Path, steering_clips: Path) -> None:
    tiny = small_published
    _transfer(tiny, "--follower", "chicken.npy", "-o", "whole.npy")
    _transfer(tiny, "--follower", "chicken.npy", "-o", "arms.npy", "--parts", "arms")
    _transfer(tiny, "--follower", "chicken.npy", "-o", "upper.npy", "--parts", "spine,head", "--parts", "arms")
    leader = np.load("walk.npy")
    whole, arms = _outside("whole.npy", leader, ("arms",)), _outside("arms.npy", leader, ("arms",))
    assert arms < 0.5 * whole, f"outside the arms: {arms:.2f} cm from the leader, the whole-body output {whole:.2f}"
    assert _outside("upper.npy", leader, ("upper",)) < 0.5 * _outside("whole.npy", leader, ("upper",))
    assert not np.array_equal(np.load("arms.npy"), np.load("whole.npy"))
    record, whole_record = (json.loads(Path(name).read_text()) for name in ("arms.json", "whole.json"))
    assert record["steering"]["parts"] == ["arms"] and record["steering"]["parts_held_share"] == PARTS_HELD_SHARE
    steps = record["window"]["steps"]
    assert steps == list(range(len(steps))) and len(steps) > len(whole_record["window"]["steps"]), "strength 1"
    assert "parts" not in json.loads(Path("whole.json").read_text())["steering"], "a whole-body record as before"
    Path("jobs.jsonl").write_text(
        json.dumps({"leader": "walk.npy", "follower": "chicken.npy", "out": "m.npy", "parts": ["arms"]}) + "\n"
    )
    result = momo(tiny, "transfer", "--manifest", "jobs.jsonl")
    assert result.exit_code == 0, result.output
    assert np.array_equal(np.load("m.npy"), np.load("arms.npy"))
    refused = _led_by_walk(tiny, "--follower", "chicken.npy", "-o", "x.npy", "--parts", "tail")
    assert refused.exit_code != 0 and "tail" in refused.output and not Path("x.npy").exists()
