"""AMASS / SMPL input on a synthetic body model the test builds (real ones cannot be shipped)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from momo_tools.errors import InputError
from momo_tools.io.amass import AMASS_TO_Y_UP
from momo_tools.io.motion_in import LoadOptions, load_motion
from momo_tools.motion.resample import resample_linear
from momo_tools.motion.skeleton import humanml3d_skeleton

pytest.importorskip("smplx")

BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
HAND_PARENTS = [p for wrist, first in ((20, 22), (21, 37)) for f in range(5)
                for p in (wrist, first + 3 * f, first + 3 * f + 1)]
PARENTS = BODY_PARENTS + HAND_PARENTS
VERTICES = 6890  # smplx picks extra joints by SMPL vertex index


def _rest_joints(seed: int) -> np.ndarray:
    """52 rest joints in AMASS axes (Z up): HumanML3D's skeleton turned Z up, fingers near the wrists."""
    rng = np.random.default_rng(seed)
    skeleton = humanml3d_skeleton()
    joints = np.zeros((52, 3))
    for j in range(1, 22):
        joints[j] = joints[PARENTS[j]] + skeleton.offsets[j] * rng.uniform(0.9, 1.1)
    for j in range(22, 52):
        joints[j] = joints[PARENTS[j]] + rng.normal(0, 0.02, 3)
    joints[:, 1] += 0.9
    return joints @ AMASS_TO_Y_UP  # rows: y_up = M @ amass, so amass = y_up @ M


def write_body_model(path, seed=0):
    rng = np.random.default_rng(seed)
    rest = _rest_joints(seed)
    owner = np.concatenate([np.arange(52), rng.integers(0, 52, VERTICES - 52)])
    v_template = rest[owner] + np.concatenate([np.zeros((52, 3)), rng.normal(0, 0.03, (VERTICES - 52, 3))])
    shapedirs = rng.normal(0, 0.01, (VERTICES, 3, 10))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, v_template=v_template, shapedirs=shapedirs, posedirs=np.zeros((VERTICES, 3, 51 * 9)),
             J_regressor=np.eye(52, VERTICES), weights=np.eye(52)[owner],
             kintree_table=np.array([[2**32 - 1 if p < 0 else p for p in PARENTS], list(range(52))]),
             f=rng.integers(0, VERTICES, (100, 3)))
    return v_template, shapedirs


def write_motion(path, frames=90, fps=59.94, rate_key="mocap_framerate", gender=b"female", seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / fps
    poses = 0.3 * np.sin(2 * np.pi * (0.5 + rng.uniform(0, 1, 156)) * t + rng.uniform(0, 6, 156))
    trans = np.concatenate([0.8 * t, 0.1 * np.sin(3 * t), 0.05 * np.cos(2 * t)], axis=1)
    betas = rng.normal(0, 1, 16)
    np.savez(path, poses=poses, trans=trans, betas=betas, gender=np.array(gender), **{rate_key: np.array(fps)})
    return poses, trans, betas


def reference_joints(v_template, shapedirs, poses, trans, betas):
    """Forward kinematics by hand: rest joints from the shape, axis-angle rotations down the tree."""
    rest = v_template[:52] + shapedirs[:52] @ betas[:10]
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(len(poses), 52, 3, 3)
    world = np.empty_like(local)
    joints = np.empty((len(poses), 22, 3))
    for j in range(22):
        parent = PARENTS[j]
        if parent < 0:
            world[:, j], joints[:, j] = local[:, j], rest[j]
        else:
            world[:, j] = world[:, parent] @ local[:, j]
            joints[:, j] = joints[:, parent] + world[:, parent] @ (rest[j] - rest[parent])
    return (joints + trans[:, None]) @ AMASS_TO_Y_UP.T


@pytest.mark.parametrize("layout", ["smplh/female/model.npz", "female/model.npz", "smplh/SMPLH_FEMALE.npz"])
def test_amass_joints_match_hand_written_kinematics(tmp_path, layout):
    v_template, shapedirs = write_body_model(tmp_path / "models" / layout)
    poses, trans, betas = write_motion(tmp_path / "clip.npz")
    motion = load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models"))
    expected = resample_linear(reference_joints(v_template, shapedirs, poses, trans, betas), 59.94, 20.0)
    assert motion.joints.shape == expected.shape == (int(89 / 59.94 * 20) + 1, 22, 3)  # by rate, not stride 2
    assert np.abs(motion.joints - expected).max() < 1e-6


def test_axis_change_is_a_rotation_not_a_mirror():
    assert np.isclose(np.linalg.det(AMASS_TO_Y_UP), 1.0)
    assert np.allclose(AMASS_TO_Y_UP @ [0, 0, 1], [0, 1, 0])  # AMASS up is Z


def test_either_frame_rate_key_and_the_male_model(tmp_path):
    write_body_model(tmp_path / "models" / "male" / "model.npz")
    write_motion(tmp_path / "clip.npz", fps=120.0, rate_key="mocap_frame_rate", gender="male")
    motion = load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models"))
    assert len(motion.joints) == int(89 / 120 * 20) + 1 and "male" in motion.notes[0]


def test_missing_body_model_says_which_file_and_where(tmp_path):
    write_motion(tmp_path / "clip.npz")
    with pytest.raises(InputError, match="SMPLH female body model.*--body-models"):
        load_motion(tmp_path / "clip.npz")
    (tmp_path / "models").mkdir()
    with pytest.raises(InputError, match=r"not found in .*smplh/female/model.npz.*mano"):
        load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models"))


def test_not_an_amass_file(tmp_path):
    np.savez(tmp_path / "other.npz", data=np.zeros(3))
    with pytest.raises(InputError, match="no poses"):
        load_motion(tmp_path / "other.npz")
