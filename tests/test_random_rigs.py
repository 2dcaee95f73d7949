"""Property-based: random rigs (joint names, rotation orders, end sites, twist bones, props, units, up axis) moving a
real walk with random smooth motion on every joint. Converted, exported onto the rig and converted again, the
features come back; the same motion in other units or Z up converts to the same features; every BVH the writer makes
parses in bvhio as in momo and reads back as written."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import bvhio
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.eval.metrics import reconstruction_error_cm
from momo_tools.io.bvh import local_transforms, read_bvh, world_positions
from momo_tools.io.bvh_write import skeleton_of, write_bvh
from momo_tools.io.motion_in import convert_file
from momo_tools.motion.units import UNITS
from tests.rigs import EditableRig, read_rig, renamed, scaled, with_joint_between, with_leaf, write_rig

pytestmark = pytest.mark.slow  # each example converts and exports a rig

WALK = Path(__file__).resolve().parents[1] / "examples" / "cmu" / "walk.bvh"
ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
# The walk's body joints in three other conventions (its fingers and eyes keep their names, under the prefix).
STYLES = {
    "daz": {},
    "mixamo": dict(
        hip="Hips",
        abdomen="Spine",
        chest="Spine1",
        neck="Neck",
        head="Head",
        rCollar="RightShoulder",
        rShldr="RightArm",
        rForeArm="RightForeArm",
        rHand="RightHand",
        lCollar="LeftShoulder",
        lShldr="LeftArm",
        lForeArm="LeftForeArm",
        lHand="LeftHand",
        rButtock="RightHip",
        rThigh="RightUpLeg",
        rShin="RightLeg",
        rFoot="RightFoot",
        lButtock="LeftHip",
        lThigh="LeftUpLeg",
        lShin="LeftLeg",
        lFoot="LeftFoot",
    ),  # fmt: skip
    "snake": dict(
        hip="pelvis",
        abdomen="spine_01",
        chest="spine_02",
        neck="neck_01",
        head="head",
        rCollar="clavicle_r",
        rShldr="upperarm_r",
        rForeArm="lowerarm_r",
        rHand="hand_r",
        lCollar="clavicle_l",
        lShldr="upperarm_l",
        lForeArm="lowerarm_l",
        lHand="hand_l",
        rButtock="hip_r",
        rThigh="thigh_r",
        rShin="calf_r",
        rFoot="foot_r",
        lButtock="hip_l",
        lThigh="thigh_l",
        lShin="calf_l",
        lFoot="foot_l",
    ),  # fmt: skip
}
PREFIXES = ("", "mixamorig:", "Character1_", "Armature|", "CC_Base_")
FRAMES = 240  # two seconds at the walk's 120 fps
Y_TO_Z_UP = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def _base() -> EditableRig:
    rig = read_rig(WALK)
    return replace(rig, rotations=rig.rotations[:FRAMES], translations=rig.translations[:FRAMES])


BASE = _base()


def _wiggled(rig: EditableRig, rng: np.random.Generator) -> EditableRig:
    """Every joint's rotation turned, frame by frame, by up to 8 degrees about its own random axis at its own slow
    rate (a smooth motion of its own on top of the walk)."""
    frames, joints = rig.rotations.shape[:2]
    time = np.arange(frames) / rig.fps
    axis = rng.normal(size=(joints, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.radians(rng.uniform(0, 8, joints)) * np.sin(
        2 * np.pi * rng.uniform(0.3, 1.5, joints) * time[:, None] + rng.uniform(0, 2 * np.pi, joints)
    )
    turn = Rotation.from_rotvec((angle[..., None] * axis).reshape(-1, 3)).as_matrix().reshape(frames, joints, 3, 3)
    return replace(rig, rotations=rig.rotations @ turn)


def _z_up(rig: EditableRig) -> EditableRig:
    """The same motion with Z up: the root turned a quarter about X in every frame."""
    root = rig.parents.index(-1)
    rotations, translations = rig.rotations.copy(), rig.translations.copy()
    rotations[:, root] = Y_TO_Z_UP @ rotations[:, root]
    translations[:, root] = translations[:, root] @ Y_TO_Z_UP.T
    return replace(rig, rotations=rotations, translations=translations)


@st.composite
def rigs(draw) -> tuple[EditableRig, tuple[str, ...], dict]:
    """A rig, its rotation orders by joint, and what was drawn (for the failure report)."""
    style, prefix = draw(st.sampled_from(sorted(STYLES))), draw(st.sampled_from(PREFIXES))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    rig = _wiggled(BASE, rng)
    if draw(st.booleans()):
        rig = with_joint_between(rig, "lForeArm", "lForeArmTwist")
    if draw(st.booleans()):
        rig = with_leaf(rig, "rHand", "weapon_slot", (0.0, -3.0, 2.0))
    names = {name: prefix + STYLES[style].get(name, name) for name in rig.names}
    rig = renamed(rig, names)
    kept = draw(st.sampled_from(["all", "none", "some"]))
    ends = {j: e for j, e in rig.end_sites.items() if kept == "all" or (kept == "some" and rng.random() < 0.5)}
    rig = replace(rig, end_sites=ends)
    unit = draw(st.sampled_from(sorted(UNITS)))
    rig = scaled(rig, UNITS["cmu"] / UNITS[unit])  # the walk is in CMU units
    orders = tuple(draw(st.sampled_from(ORDERS)) for _ in rig.names)
    return rig, orders, {"style": style, "prefix": prefix, "seed": seed, "end sites": kept, "unit": unit}


def _parses_in_bvhio_as_in_momo(path: Path) -> None:
    ours = read_bvh(path)
    theirs = bvhio.readAsBvh(str(path))
    joints, stack = [], [theirs.Root]
    while stack:
        joint = stack.pop()
        joints.append(joint)
        stack.extend(reversed(joint.Children))
    assert tuple(j.Name for j in joints) == ours.names
    assert tuple(tuple(j.Channels) for j in joints) == ours.channels
    assert np.allclose([list(j.Offset) for j in joints], ours.offsets, atol=1e-5)
    assert theirs.FrameCount == ours.frame_count == len(ours.values)
    assert abs(theirs.FrameTime - ours.frame_time) < 1e-9


def _reads_back_as_written(path: Path, folder: Path) -> None:
    """Read, written again from what was read, read again: the same hierarchy and world positions."""
    bvh = read_bvh(path)
    rotations, translations = local_transforms(bvh)
    write_bvh(folder / "again.bvh", skeleton_of(bvh), translations, rotations, 1 / bvh.frame_time)
    again = read_bvh(folder / "again.bvh")
    assert (
        again.names == bvh.names and again.channels == bvh.channels and again.end_sites.keys() == bvh.end_sites.keys()
    )
    assert np.allclose(again.offsets, bvh.offsets, atol=1e-6)
    scale = np.abs(bvh.offsets).max()
    assert np.abs(world_positions(again) - world_positions(bvh)).max() < 1e-5 * scale


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(rigs())
def test_a_random_rig_converts_exports_onto_itself_and_converts_back(drawn) -> None:
    rig, orders, what = drawn
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        source = write_rig(rig, folder / "rig.bvh", orders)
        _parses_in_bvhio_as_in_momo(source)
        _reads_back_as_written(source, folder)
        features, _ = convert_file(source)
        assert np.isfinite(features).all() and len(features) == 39, what  # 2 s at 20 fps, less the last frame

        z_up = write_rig(_z_up(rig), folder / "z_up.bvh", orders)
        z_features, _ = convert_file(z_up)
        assert np.abs(z_features - features).max() < 1e-3, f"Z up converts otherwise: {what}"
        metres = write_rig(scaled(rig, UNITS[what["unit"]]), folder / "metres.bvh", orders)
        assert np.abs(convert_file(metres)[0] - features).max() < 1e-3, f"in metres it converts otherwise: {what}"

        np.save(folder / "features.npy", features)
        run = CliRunner().invoke(
            app, ["export", str(folder / "features.npy"), "-o", str(folder / "back.bvh"), "--skeleton", str(source)]
        )
        assert run.exit_code == 0, (what, run.output)
        _parses_in_bvhio_as_in_momo(folder / "back.bvh")
        _reads_back_as_written(folder / "back.bvh", folder)
        back = read_bvh(folder / "back.bvh")
        assert back.names == read_bvh(source).names, what
        again, _ = convert_file(folder / "back.bvh")
        assert again.shape == features.shape, what
        assert reconstruction_error_cm(again, features)[0] < 2.0, f"root-relative cm: {what}"
