"""AMASS / SMPL input on a synthetic body model the test builds (real ones cannot be shipped)."""

from __future__ import annotations

import pickle
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from momo_tools.cli.common import describe
from momo_tools.errors import InputError
from momo_tools.io.amass import AMASS_TO_Y_UP
from momo_tools.io.motion_in import LoadOptions, load_motion
from momo_tools.motion.resample import resample_linear
from momo_tools.motion.skeleton import humanml3d_skeleton

pytest.importorskip("smplx")

BODY_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]
HAND_PARENTS = [
    p for wrist, first in ((20, 22), (21, 37)) for f in range(5) for p in (wrist, first + 3 * f, first + 3 * f + 1)
]
PARENTS = BODY_PARENTS + HAND_PARENTS  # SMPL-H: 52 joints
SMPL_PARENTS = BODY_PARENTS + [20, 21]  # SMPL: 24 joints, a hand joint below each wrist
VERTICES = 6890  # smplx picks extra joints by SMPL vertex index


def _rest_joints(seed: int, parents=PARENTS) -> np.ndarray:
    """Rest joints (52 for SMPL-H, 24 for SMPL) in AMASS axes (Z up): HumanML3D's skeleton turned Z up, fingers
    near the wrists."""
    rng = np.random.default_rng(seed)
    skeleton = humanml3d_skeleton()
    joints = np.zeros((len(parents), 3))
    for j in range(1, 22):
        joints[j] = joints[parents[j]] + skeleton.offsets[j] * rng.uniform(0.9, 1.1)
    for j in range(22, len(parents)):
        joints[j] = joints[parents[j]] + rng.normal(0, 0.02, 3)
    joints[:, 1] += 0.9
    return joints @ AMASS_TO_Y_UP  # rows: y_up = M @ amass, so amass = y_up @ M


def write_body_model(path, seed=0, parents=PARENTS):
    rng = np.random.default_rng(seed)
    count = len(parents)
    rest = _rest_joints(seed, parents)
    owner = np.concatenate([np.arange(count), rng.integers(0, count, VERTICES - count)])
    v_template = rest[owner] + np.concatenate([np.zeros((count, 3)), rng.normal(0, 0.03, (VERTICES - count, 3))])
    shapedirs = rng.normal(0, 0.01, (VERTICES, 3, 10))
    model = dict(
        v_template=v_template,
        shapedirs=shapedirs,
        posedirs=np.zeros((VERTICES, 3, (count - 1) * 9)),
        J_regressor=np.eye(count, VERTICES),
        weights=np.eye(count)[owner],
        kintree_table=np.array([[2**32 - 1 if p < 0 else p for p in parents], list(range(count))]),
        f=rng.integers(0, VERTICES, (100, 3)),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".pkl":
        path.write_bytes(pickle.dumps(model))
    else:
        np.savez(path, **model)
    return v_template, shapedirs


def write_motion(path, frames=90, fps=59.94, rate_key="mocap_framerate", gender=b"female", seed=1, width=156):
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / fps
    poses = 0.3 * np.sin(2 * np.pi * (0.5 + rng.uniform(0, 1, width)) * t + rng.uniform(0, 6, width))
    trans = np.concatenate([0.8 * t, 0.1 * np.sin(3 * t), 0.05 * np.cos(2 * t)], axis=1)
    betas = rng.normal(0, 1, 16)
    np.savez(path, poses=poses, trans=trans, betas=betas, gender=np.array(gender), **{rate_key: np.array(fps)})
    return poses, trans, betas


def reference_joints(v_template, shapedirs, poses, trans, betas, parents=PARENTS):
    """Forward kinematics by hand: rest joints from the shape, axis-angle rotations down the tree."""
    count = len(parents)
    rest = v_template[:count] + shapedirs[:count] @ betas[:10]
    local = Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(len(poses), count, 3, 3)
    world = np.empty_like(local)
    joints = np.empty((len(poses), 22, 3))
    for j in range(22):
        parent = parents[j]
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


def test_smpl_72d_poses_with_a_pickled_neutral_model(tmp_path):
    v_template, shapedirs = write_body_model(tmp_path / "models" / "smpl" / "SMPL_NEUTRAL.pkl", parents=SMPL_PARENTS)
    poses, trans, betas = write_motion(tmp_path / "clip.npz", width=72, gender="neutral", fps=30.0)
    with pytest.raises(InputError, match="SMPL_NEUTRAL.pkl: is a pickle, which runs code") as refused:
        load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models"))
    assert "give --trust-pickle" in describe(refused.value)
    motion = load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models", trust_pickle=True))
    expected = resample_linear(reference_joints(v_template, shapedirs, poses, trans, betas, SMPL_PARENTS), 30.0, 20.0)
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
    with pytest.raises(InputError, match="SMPLH female body model") as missing:
        load_motion(tmp_path / "clip.npz")
    assert describe(missing.value).endswith("give --body-models DIR")
    (tmp_path / "models").mkdir()
    with pytest.raises(InputError, match=r"not found in .*smplh/female/model.npz.*mano"):
        load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / "models"))


def test_not_an_amass_file(tmp_path):
    np.savez(tmp_path / "other.npz", data=np.zeros(3))
    with pytest.raises(InputError, match="no poses"):
        load_motion(tmp_path / "other.npz")


class _Payload:
    """Unpickling this runs a command: what a malicious body model does."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_body_models_never_run_their_pickles_unless_trusted(tmp_path):
    """A .pkl model and an .npz model with an object entry each carry a payload that creates a file when unpickled:
    neither runs without --trust-pickle, and each is refused in one line saying why."""
    write_motion(tmp_path / "clip.npz", width=72, gender="neutral", fps=30.0)
    marker = tmp_path / "payload-ran"
    pkl = tmp_path / "pkl" / "smpl" / "SMPL_NEUTRAL.pkl"
    pkl.parent.mkdir(parents=True)
    pkl.write_bytes(pickle.dumps({"v_template": _Payload(marker)}))
    npz = tmp_path / "npz" / "smpl" / "SMPL_NEUTRAL.npz"
    npz.parent.mkdir(parents=True)
    np.savez(npz, v_template=np.array([_Payload(marker)], dtype=object))
    for folder, problem in (("pkl", "is a pickle"), ("npz", "pickled \\(object\\) entries")):
        with pytest.raises(InputError, match=problem) as refused:
            load_motion(tmp_path / "clip.npz", LoadOptions(body_models=tmp_path / folder))
        assert re.search("runs? code when loaded.*give --trust-pickle", describe(refused.value))
    assert not marker.exists()


@pytest.mark.parametrize(
    "change, problem",
    [
        ({"mocap_framerate": np.array([30.0, 60.0])}, "frame rate is an array"),
        ({"mocap_framerate": np.array("fast")}, "frame rate holds"),
        ({"mocap_framerate": np.array(0.0)}, "frame rate 0"),
        ({"mocap_framerate": np.array(np.nan)}, "frame rate nan"),
        ({"mocap_framerate": np.array(1e-6)}, "frame rate 1e-06"),
        ({"poses": np.array([["a"] * 72])}, "poses holds"),
        ({"gender": np.array("x" * 100)}, "gender"),
    ],
)
def test_bad_amass_fields_are_one_clear_error(tmp_path, change, problem):
    write_motion(tmp_path / "clip.npz", width=72, gender="neutral", fps=30.0)
    fields = dict(np.load(tmp_path / "clip.npz")) | change
    np.savez(tmp_path / "bad.npz", **fields)
    with pytest.raises(InputError, match=problem):
        load_motion(tmp_path / "bad.npz", LoadOptions(body_models=tmp_path))


def test_truncated_amass_zip(tmp_path):
    write_motion(tmp_path / "clip.npz")
    (tmp_path / "cut.npz").write_bytes((tmp_path / "clip.npz").read_bytes()[:500])
    with pytest.raises(InputError, match="cut.npz: not a readable .npz"):
        load_motion(tmp_path / "cut.npz")
