"""`momo export --skeleton SOURCE.bvh`: a motion onto a user's own BVH skeleton.

Every source joint that the joint map names for an SMPL joint follows the motion: its rotation turns its rest frame
(built, as for the SMPL skeleton, from the direction to the next mapped joint and a twist direction) into the motion's
frame at that SMPL joint. Unmapped joints (fingers, twist bones, extra spine segments) keep their rest pose. The root
moves with the pelvis, scaled by the ratio of the two skeletons' leg lengths. Channels, rotation orders, offsets and
end sites are the source file's.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.bvh import read_bvh, rest_positions, world_positions
from momo_tools.io.bvh_write import skeleton_of, write_bvh
from momo_tools.io.motion_in import LoadOptions, bvh_joint_map, detect_up_axis
from momo_tools.motion.body_ik import (
    BONE_CHILD,
    REST_BONE,
    REST_SECOND,
    frame_from,
    global_rotations,
    swing,
    unit,
)
from momo_tools.motion.features import Joint
from momo_tools.motion.joint_map import (
    apply_joint_map,
    normalize_name,
    target_names,
)
from momo_tools.motion.skeleton import SMPL_JOINTS, humanml3d_skeleton
from momo_tools.motion.units import leg_length
from momo_tools.pipeline.export import LockGuide, prepared_motion


def export_onto_skeleton(
    source: str | Path,
    out: str | Path,
    skeleton_file: str | Path,
    joint_map: str | Path | None = None,
    fps: float | None = None,
    foot_lock: bool = False,
    options: LoadOptions | None = None,
    guide: LockGuide | None = None,
) -> None:
    """Write the motion in `source` onto `skeleton_file`'s rig, at `fps` (default: the skeleton file's rate)."""
    bvh = read_bvh(skeleton_file)
    fps = fps or bvh.fps
    motion = prepared_motion(source, fps, foot_lock, options, guide)
    joints = motion.joints
    names = bvh.point_names
    mapping = bvh_joint_map(bvh, Path(joint_map) if joint_map else None, [], setting="skeleton_map")
    index = {normalize_name(n): i for i, n in enumerate(names)}
    rest = rest_positions(bvh)
    # as `momo convert` places them (a rest pose need not face ahead: its sides are not checked)
    rest_joints = apply_joint_map(rest[None], names, mapping, skeleton_file, sides_checked=False)[0]
    smpl_rest = {name: rest_joints[s] for s, name in enumerate(SMPL_JOINTS)}
    animated = apply_joint_map(world_positions(replace(bvh, values=bvh.values[:50])), names, mapping, skeleton_file)
    try:
        up = detect_up_axis(animated)
    except ValueError as error:
        raise InputError(skeleton_file, str(error)) from None
    if up != "y":
        raise InputError(skeleton_file, "only Y-up skeletons can be exported onto for now (this one is Z-up)")

    smpl = humanml3d_skeleton()
    motion_rotation = global_rotations(joints, smpl)
    frames = len(joints)
    scale = leg_length(rest_joints[None]) / leg_length(joints)  # file units per metre
    named = {}  # source joint index -> the SMPL joint that the map names it for
    for s, name in enumerate(SMPL_JOINTS):
        target = mapping.joints.get(name)
        if isinstance(target, str) and "/" not in target and normalize_name(target) in index:
            if index[normalize_name(target)] < len(bvh.names):
                named[index[normalize_name(target)]] = s
    pelvis_joint = index[normalize_name(target_names(mapping.joints["pelvis"])[0])]
    above_pelvis = set(_ancestors(bvh, pelvis_joint)) | {pelvis_joint}

    world = np.zeros((frames, len(bvh.names), 3, 3))
    relative = np.zeros((frames, len(bvh.names), 3))  # positions from the root, in file units
    for joint, parent in enumerate(bvh.parents):
        parent_world = world[:, parent] if parent >= 0 else np.broadcast_to(np.eye(3), (frames, 3, 3))
        if parent >= 0:
            relative[:, joint] = relative[:, parent] + parent_world @ bvh.offsets[joint]
        world[:, joint] = parent_world
        s = named.get(joint)
        end = _next_mapped(s, smpl_rest) if s is not None and s in BONE_CHILD else None
        if end is not None:
            user_bone = smpl_rest[SMPL_JOINTS[end]] - smpl_rest[SMPL_JOINTS[s]]
            user_frame = frame_from(user_bone[None], _user_second(s, smpl_rest, user_bone)[None])[0]
            motion_second = motion_rotation[:, s] @ np.array(REST_SECOND[s], float)
            world[:, joint] = frame_from(joints[:, end] - joints[:, s], motion_second) @ user_frame.T
        elif s is None and joint not in above_pelvis:
            child = next((c for c in range(len(bvh.names)) if bvh.parents[c] == joint and c in named), None)
            if child is not None and np.linalg.norm(bvh.offsets[child]) > 0:
                # An unmapped joint between mapped ones (a collar the map interpolates): aim its bone along the
                # motion's direction from the SMPL joint nearest to it in the rest pose to its mapped child.
                near = int(np.argmin([np.linalg.norm(rest_joints[k] - rest[joint]) for k in range(len(SMPL_JOINTS))]))
                now = unit(parent_world @ bvh.offsets[child])
                wanted = unit(joints[:, named[child]] - joints[:, near])
                world[:, joint] = swing(now, wanted) @ parent_world
    local = world.copy()
    for joint, parent in enumerate(bvh.parents):
        if parent >= 0:
            local[:, joint] = np.swapaxes(world[:, parent], -1, -2) @ world[:, joint]

    translations = np.broadcast_to(bvh.offsets, (frames,) + bvh.offsets.shape).copy()
    translations[:, 0] = joints[:, 0] * scale - relative[:, pelvis_joint]
    contacts = motion.contacts
    feet = _foot_points(bvh, mapping, index)
    ends = [relative[:, j, 1] + (world[:, j] @ offset)[:, 1] for j, offset in bvh.end_sites.items() if j in feet]
    lowest = translations[:, 0, 1] + np.min(np.stack([relative[:, j, 1] for j in feet] + ends, axis=1), axis=1)
    translations[:, 0, 1] -= floor_offsets(lowest, contacts.max(axis=1) > 0.5)
    target = skeleton_of(bvh)
    if not target.position_channels[0]:
        raise InputError(skeleton_file, "the root joint has no position channels to move the body with")
    write_bvh(out, target, translations, local, fps)


def _foot_points(bvh, mapping, index: dict[str, int]) -> list[int]:
    """The user skeleton's joints that make up the feet: the mapped ankles and everything below them."""
    ankles = {index[normalize_name(target_names(mapping.joints[f"{side}_ankle"])[0])] for side in ("left", "right")}
    feet = []
    for joint in range(len(bvh.names)):
        if joint in ankles or ankles & set(_ancestors(bvh, joint)):
            feet.append(joint)
    return feet


def floor_offsets(lowest: np.ndarray, in_contact: np.ndarray) -> np.ndarray:
    """Per-frame heights to take off the root so the lowest foot point stands on the floor (y = 0) in every frame
    with a foot in contact, eased linearly across the frames between contacts (a jump keeps its arc)."""
    frames = np.arange(len(lowest))
    if not in_contact.any():
        return np.full(len(lowest), lowest.min())
    return np.interp(frames, frames[in_contact], lowest[in_contact])


def _next_mapped(s: int, smpl_rest: dict) -> int | None:
    """The SMPL joint along `s`'s bone chain that `s`'s rotation aims at: its bone child, or the next one when the
    source places both at one point (a zero-length bone has no direction)."""
    joint = BONE_CHILD.get(s)
    origin = smpl_rest[SMPL_JOINTS[s]]
    scale = max(np.linalg.norm(p - origin) for p in smpl_rest.values())
    while joint is not None:
        if np.linalg.norm(smpl_rest[SMPL_JOINTS[joint]] - origin) > 1e-3 * scale:
            return joint
        joint = BONE_CHILD.get(joint)
    return None


def _user_second(s: int, smpl_rest: dict, user_bone: np.ndarray) -> np.ndarray:
    """The source rest pose's twist direction at SMPL joint `s`, made as the SMPL skeleton's is."""

    def across(left: str, right: str, parent: str) -> np.ndarray:
        origin = smpl_rest[parent]
        return unit(unit(smpl_rest[left] - origin) - unit(smpl_rest[right] - origin))

    hips, collars = across("left_hip", "right_hip", "pelvis"), across("left_collar", "right_collar", "spine3")
    if s == Joint.PELVIS:
        return hips
    if s in (Joint.SPINE3, Joint.NECK):
        return collars
    if s in (Joint.SPINE1, Joint.SPINE2):
        weight = 1 / 3 if s == Joint.SPINE1 else 2 / 3
        return (1 - weight) * hips + weight * collars
    turned = swing(np.array(REST_BONE[s], float)[None], unit(user_bone)[None])[0]
    return turned @ np.array(REST_SECOND[s], float)


def _ancestors(bvh, joint: int) -> list[int]:
    chain = []
    while bvh.parents[joint] >= 0:
        joint = int(bvh.parents[joint])
        chain.append(joint)
    return chain
