"""The HumanML3D codec against the published processing's own numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from momo_tools.motion.humanml3d import (
    CodecError,
    joints_to_features,
    recover_from_ric,
    recover_from_rot,
    recover_root,
)
from momo_tools.motion.rotations import qinv, qrot, yaw_quat


def bandai_cases(ref):
    return list(json.loads((ref / "bandai_cases" / "cases.json").read_text()))


def test_recover_from_ric_reproduces_the_official_sample(humanml3d_ref):
    vecs = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    joints = np.load(humanml3d_ref / "new_joints" / "012314.npy")
    assert np.abs(recover_from_ric(vecs) - joints).max() < 1e-5


def test_recover_from_rot_agrees_with_positions(humanml3d_ref):
    vecs = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    joints = np.load(humanml3d_ref / "new_joints" / "012314.npy")
    assert np.abs(recover_from_rot(vecs) - joints).max() < 1e-5


def test_features_of_the_official_sample(humanml3d_ref):
    """The sample's 170 rows come from 171 joint frames; the last is implied by the last row's velocities."""
    vecs = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    joints = np.load(humanml3d_ref / "new_joints" / "012314.npy").astype(np.float64)
    heading, _ = recover_root(vecs)
    last = joints[-1] + qrot(qinv(heading[-1]), vecs[-1, 193:259].reshape(22, 3))
    features = joints_to_features(np.concatenate([joints, last[None]]))
    assert features.shape == vecs.shape and features.dtype == np.float32
    assert np.abs(features - vecs).max() < 1e-4
    assert np.array_equal(features[:, 259:], vecs[:, 259:])


@pytest.mark.parametrize("index", range(3))
def test_bandai_cases_match_the_published_processing(humanml3d_ref, index):
    name = bandai_cases(humanml3d_ref)[index]
    joints = np.load(humanml3d_ref / "bandai_cases" / f"{name}.joints.npy")
    vecs = np.load(humanml3d_ref / "bandai_cases" / f"{name}.vecs.npy")
    features = joints_to_features(joints)
    assert features.shape == (len(joints) - 1, 263)
    assert np.abs(features - vecs).max() < 1e-4
    assert np.array_equal(features[:, 259:] > 0.5, vecs[:, 259:] > 0.5)
    recovered = np.load(humanml3d_ref / "bandai_cases" / f"{name}.recovered.npy")
    assert np.abs(recover_from_ric(features) - recovered).max() < 1e-4


@pytest.fixture(scope="module")
def walk(humanml3d_ref):
    name = bandai_cases(humanml3d_ref)[0]
    return np.load(humanml3d_ref / "bandai_cases" / f"{name}.joints.npy").astype(np.float64)


def test_invariant_to_rotation_about_vertical_translation_and_units(walk):
    reference = joints_to_features(walk)
    for angle in (0.7, -2.0, np.pi):
        turned = qrot(yaw_quat(np.array(angle)), walk)
        assert np.abs(joints_to_features(turned) - reference).max() < 1e-3
    assert np.abs(joints_to_features(walk + [3.0, 0.4, -7.0]) - reference).max() < 1e-3
    for scale in (100.0, 1 / 0.0564444, 1000.0):
        assert np.abs(joints_to_features(walk * scale) - reference).max() < 1e-3


def test_rows_are_one_fewer_than_frames(walk):
    assert joints_to_features(walk[:2]).shape == (1, 263)
    assert joints_to_features(walk[:50]).shape == (49, 263)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((10, 21, 3)), "(T, 22, 3)"),
        (np.zeros((1, 22, 3)), "at least 2 frames"),
        (np.full((5, 22, 3), np.nan), "NaN"),
    ],
)
def test_bad_joints_are_refused(bad, message):
    with pytest.raises(CodecError, match=message.replace("(", r"\(").replace(")", r"\)")):
        joints_to_features(bad)


def test_coinciding_joints_are_refused(walk):
    broken = walk.copy()
    broken[:, 13] = broken[:, 9]  # a collar on top of spine3: a zero-length bone
    with pytest.raises(CodecError, match="coincide"):
        joints_to_features(broken)


def test_bad_features_are_refused():
    with pytest.raises(CodecError, match="263"):
        recover_from_ric(np.zeros((10, 251)))
    with pytest.raises(CodecError, match="empty"):
        recover_from_ric(np.zeros((0, 263)))
