"""`momo export`: features or joints -> a BVH on the 22-joint SMPL skeleton (or the user's own, see retarget).

Rotations come from the joint positions by inverse kinematics (`motion/body_ik.py`), never from the 6-D rotation
channels, which are not BVH rotations. A features file of T rows is written as T + 1 frames: the joints of the T rows
and the frame after them that the last row's velocities imply, so `momo convert` of the BVH gives the T rows back.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError, MomoError
from momo_tools.io.bvh_write import BvhSkeleton, write_bvh
from momo_tools.io.motion_files import features_or_joints
from momo_tools.io.motion_in import MAX_METRES, MIN_ROWS, LoadOptions, convert_file, require_file
from momo_tools.motion.body_ik import fitted_offsets, global_rotations, local_rotations
from momo_tools.motion.features import CONTACTS, FPS, Joint
from momo_tools.motion.foot_lock import ankle_strides, lock_feet
from momo_tools.motion.humanml3d import recover_with_next_frame
from momo_tools.motion.resample import resample_linear
from momo_tools.motion.skeleton import SMPL_JOINTS, humanml3d_skeleton

END_SITES = {
    Joint.HEAD: (0.0, 0.12, 0.0),
    Joint.LEFT_WRIST: (0.0, -0.08, 0.0),
    Joint.RIGHT_WRIST: (0.0, -0.08, 0.0),
    Joint.LEFT_FOOT: (0.0, 0.0, 0.05),
    Joint.RIGHT_FOOT: (0.0, 0.0, 0.05),
}
ORDERS = {"".join(p) for p in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")}
# HumanML3D's skeleton keeps each bone's direction, not rigid bodies: the hips move against the pelvis and the collars
# against spine3 as the torso twists. These joints carry position channels (their place in the parent's frame), so
# the BVH holds every bone direction exactly; the others carry rotations only.
TRANSLATING = (0, 1, 2, 13, 14)


@dataclass(frozen=True)
class ExportedMotion:
    joints: np.ndarray  # [F, 22, 3] the positions the BVH reproduces
    contacts: np.ndarray  # [F, 4] foot contacts (left ankle, left toe, right ankle, right toe), from the features
    fps: float
    from_joints: bool = False  # read from a joints file, which holds no contacts (all zero here)


def read_export_input(path: str | Path, options: LoadOptions | None = None) -> ExportedMotion:
    """Joints to export from a features `.npy` (T, 263), a joints `.npy` (T, 22, 3), or any file `momo convert`
    reads (converted with `options`, then exported as its features), checked."""
    path = Path(path)
    require_file(path)
    if path.suffix.lower() != ".npy":
        array, _ = convert_file(path, options)
        return _from_features(array.astype(np.float64))
    kind, array = features_or_joints(path)
    rows = len(array) - 1 if kind == "joints" else len(array)
    if rows < MIN_ROWS:
        raise InputError(
            path,
            f"{len(array)} {'frame' if kind == 'joints' else 'row'}(s): a motion needs at least "
            f"{MIN_ROWS} feature rows ({MIN_ROWS + 1} joint frames)",
        )
    array = array.astype(np.float64)
    if not np.isfinite(array).all() or np.abs(array).max() > MAX_METRES:
        raise InputError(path, f"holds NaN, inf or values beyond {MAX_METRES:g}")
    if kind == "joints":
        return ExportedMotion(array, np.zeros((len(array), 4)), FPS, from_joints=True)
    return _from_features(array)


def _from_features(array: np.ndarray) -> ExportedMotion:
    joints = recover_with_next_frame(array)
    contacts = np.concatenate([array[:, CONTACTS], array[-1:, CONTACTS]]) > 0.5
    return ExportedMotion(joints, contacts.astype(np.float64), FPS)


@dataclass(frozen=True)
class LockGuide:
    """What a foot lock follows instead of the motion's own contacts: another motion's (a transfer's leader) contacts
    [T, 4] for T feature rows and, to retime the swings between its stances, its `ankle_strides` [T, 2] (between the
    T + 1 frames written), in steps of PACE_UNIT so that a sidecar holds them exactly."""

    contacts: np.ndarray
    pace: np.ndarray | None = None


PACE_UNIT = 1e-5  # metres: the resolution of a guide's ankle strides, as a sidecar stores them


def leader_guide(leader: np.ndarray) -> LockGuide:
    """The guide of a lock by the leader's features [T, 263]: its contacts, and its swings' pace."""
    strides = ankle_strides(recover_with_next_frame(leader.astype(np.float64)))
    return LockGuide(leader[:, CONTACTS], np.round(strides / PACE_UNIT) * PACE_UNIT)


def foot_lock_record(on: bool, guide: LockGuide | None) -> dict:
    """What a transfer sidecar says about the foot lock of its output's BVH, so that `momo export` of the output
    locks the same way: whether it is on, and unless it follows the output's own contacts, the guide's contacts (one
    '0'/'1' string per channel) and pace (each ankle's strides in PACE_UNITs)."""
    record: dict = {"on": on, "by": "own" if guide is None else "leader"}
    if guide is not None:
        record["contacts"] = ["".join("1" if value > 0.5 else "0" for value in channel) for channel in guide.contacts.T]
    if guide is not None and guide.pace is not None:
        record["pace"] = [[int(step) for step in side] for side in np.round(guide.pace / PACE_UNIT).astype(int).T]
    return record


def transfer_foot_lock(motion: Path) -> tuple[bool, LockGuide | None]:
    """(lock by default, the guide to lock by or None for the motion's own contacts) for a motion file: a transfer
    output (its `.json` sidecar holds a foot-lock record) locks as its transfer did; anything else is not locked by
    default. A record from before the pace was kept locks by the leader's stances alone, as its transfer did."""
    try:
        record = json.loads(motion.with_suffix(".json").read_text()).get("foot_lock")
    except (OSError, ValueError, AttributeError):
        return False, None
    if not isinstance(record, dict):
        return False, None
    channels = record.get("contacts")
    if not (
        isinstance(channels, list)
        and len(channels) == 4
        and all(isinstance(c, str) for c in channels)
        and len({len(c) for c in channels}) == 1
    ):
        return bool(record.get("on")), None
    contacts = np.array([[c == "1" for c in channel] for channel in channels], np.float64).T
    sides = record.get("pace")
    if not (
        isinstance(sides, list)
        and len(sides) == 2
        and all(
            isinstance(side, list) and len(side) == len(contacts) and all(isinstance(v, int) for v in side)
            for side in sides
        )
    ):
        return bool(record.get("on")), LockGuide(contacts)
    return bool(record.get("on")), LockGuide(contacts, np.array(sides, np.float64).T * PACE_UNIT)


def prepared_motion(
    source: str | Path, fps: float, foot_lock: bool, options: LoadOptions | None, guide: LockGuide | None = None
) -> ExportedMotion:
    """The motion to write: read, its planted feet held still when asked (at 20 fps, where the contacts are; by
    `guide` when given, else the motion's own contacts), then resampled to the output rate."""
    motion = read_export_input(source, options)
    joints, contacts, pace = motion.joints, motion.contacts, None
    if guide is not None:  # rows of features: the frame after the last row keeps its contacts, as above
        planted = np.asarray(guide.contacts) > 0.5
        contacts, pace = np.concatenate([planted, planted[-1:]]).astype(np.float64), guide.pace
        if len(contacts) != len(joints):
            raise ValueError(f"{len(guide.contacts)} rows of contacts for a motion of {len(joints) - 1} rows")
    if foot_lock:
        joints = lock_feet(joints, contacts, pace)
    if abs(fps - motion.fps) > 1e-9:
        joints, contacts = resample_linear(joints, motion.fps, fps), resample_linear(contacts, motion.fps, fps)
    return ExportedMotion(joints, contacts, fps)


def export_bvh(
    source: str | Path,
    out: str | Path,
    fps: float = FPS,
    order: str = "ZYX",
    foot_lock: bool = False,
    options: LoadOptions | None = None,
    guide: LockGuide | None = None,
) -> ExportedMotion:
    """Write `out` (.bvh) for the motion in `source`; returns what was written (positions at the output rate).
    `guide`: what the foot lock follows instead of the motion's own contacts."""
    order = order.upper()
    if order not in ORDERS:
        raise MomoError(f"rotation order must be one of {', '.join(sorted(ORDERS))}, not {order!r}")
    motion = prepared_motion(source, fps, foot_lock, options, guide)
    joints, contacts = motion.joints, motion.contacts
    skeleton = humanml3d_skeleton()
    rotation = global_rotations(joints, skeleton)
    offsets = fitted_offsets(joints, rotation, skeleton)
    local = local_rotations(rotation, skeleton)
    translations = np.zeros_like(joints)
    translations[:, 0] = joints[:, 0]
    for joint in TRANSLATING[1:]:
        parent = skeleton.parents[joint]
        translations[:, joint] = np.einsum("fji,fj->fi", rotation[:, parent], joints[:, joint] - joints[:, parent])
    bvh = BvhSkeleton(
        names=SMPL_JOINTS,
        parents=skeleton.parents,
        offsets=offsets,
        end_sites={j: np.array(v) for j, v in END_SITES.items()},
        orders=(order,) * len(SMPL_JOINTS),
        position_channels=tuple(j in TRANSLATING for j in range(len(SMPL_JOINTS))),
    )
    write_bvh(out, bvh, translations, local, fps)
    return ExportedMotion(joints, contacts, fps)
