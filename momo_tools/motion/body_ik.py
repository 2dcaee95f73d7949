"""Joint positions -> joint rotations on the 22-joint SMPL skeleton, with twists that follow the body.

Each non-leaf joint gets a frame built from two directions: its bone (towards its child) and a second, body-defined
direction that fixes the twist about that bone: across the hips for the pelvis, across the collars for the upper
spine and neck, the hinge axis of the elbow or knee for the limbs (falling back to the parent's own axis when a limb
is straight, so nothing flips), the parent's axis for collars and ankles. The same construction on the rest pose
gives the rest frame; global rotation = current frame x rest frame^T. Joints with several children (pelvis, spine3)
use one child for the bone and another for the second direction, so on a rigid body every child lands exactly.
Leaves (head, wrists, feet) keep their parent's orientation.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import Joint as J
from momo_tools.motion.skeleton import Skeleton, humanml3d_skeleton

# joint -> (child that gives the bone direction, how the second direction is found)
BONE_CHILD: dict[int, int] = {
    J.PELVIS: J.SPINE1,
    J.SPINE1: J.SPINE2,
    J.SPINE2: J.SPINE3,
    J.SPINE3: J.NECK,
    J.NECK: J.HEAD,
    J.LEFT_HIP: J.LEFT_KNEE,
    J.RIGHT_HIP: J.RIGHT_KNEE,
    J.LEFT_KNEE: J.LEFT_ANKLE,
    J.RIGHT_KNEE: J.RIGHT_ANKLE,
    J.LEFT_ANKLE: J.LEFT_FOOT,
    J.RIGHT_ANKLE: J.RIGHT_FOOT,
    J.LEFT_COLLAR: J.LEFT_SHOULDER,
    J.RIGHT_COLLAR: J.RIGHT_SHOULDER,
    J.LEFT_SHOULDER: J.LEFT_ELBOW,
    J.RIGHT_SHOULDER: J.RIGHT_ELBOW,
    J.LEFT_ELBOW: J.LEFT_WRIST,
    J.RIGHT_ELBOW: J.RIGHT_WRIST,
}
_LEFT_ARM = (J.LEFT_SHOULDER, J.LEFT_ELBOW, J.LEFT_WRIST)
_RIGHT_ARM = (J.RIGHT_SHOULDER, J.RIGHT_ELBOW, J.RIGHT_WRIST)
_LEFT_LEG = (J.LEFT_HIP, J.LEFT_KNEE, J.LEFT_ANKLE)
_RIGHT_LEG = (J.RIGHT_HIP, J.RIGHT_KNEE, J.RIGHT_ANKLE)
HINGES: dict[int, tuple[int, int, int]] = {
    J.LEFT_SHOULDER: _LEFT_ARM,
    J.LEFT_ELBOW: _LEFT_ARM,
    J.RIGHT_SHOULDER: _RIGHT_ARM,
    J.RIGHT_ELBOW: _RIGHT_ARM,
    J.LEFT_HIP: _LEFT_LEG,
    J.LEFT_KNEE: _LEFT_LEG,
    J.RIGHT_HIP: _RIGHT_LEG,
    J.RIGHT_KNEE: _RIGHT_LEG,
}
# The BVH rest pose is a T-pose (Y up, facing +Z, the body's left at +X): each joint's bone direction and the
# direction that fixes its twist there. Elbows bend forward and knees backward about these hinge axes.
REST_BONE: dict[int, tuple[float, float, float]] = {
    J.PELVIS: (0, 1, 0),
    J.SPINE1: (0, 1, 0),
    J.SPINE2: (0, 1, 0),
    J.SPINE3: (0, 1, 0),
    J.NECK: (0, 1, 0),
    J.LEFT_HIP: (0, -1, 0),
    J.RIGHT_HIP: (0, -1, 0),
    J.LEFT_KNEE: (0, -1, 0),
    J.RIGHT_KNEE: (0, -1, 0),
    J.LEFT_ANKLE: (0, 0, 1),
    J.RIGHT_ANKLE: (0, 0, 1),
    J.LEFT_COLLAR: (1, 0, 0),
    J.RIGHT_COLLAR: (-1, 0, 0),
    J.LEFT_SHOULDER: (1, 0, 0),
    J.RIGHT_SHOULDER: (-1, 0, 0),
    J.LEFT_ELBOW: (1, 0, 0),
    J.RIGHT_ELBOW: (-1, 0, 0),
}
REST_SECOND: dict[int, tuple[float, float, float]] = {
    J.PELVIS: (1, 0, 0),
    J.SPINE1: (1, 0, 0),
    J.SPINE2: (1, 0, 0),
    J.SPINE3: (1, 0, 0),
    J.NECK: (1, 0, 0),
    J.LEFT_HIP: (1, 0, 0),
    J.RIGHT_HIP: (1, 0, 0),
    J.LEFT_KNEE: (1, 0, 0),
    J.RIGHT_KNEE: (1, 0, 0),
    J.LEFT_ANKLE: (1, 0, 0),
    J.RIGHT_ANKLE: (1, 0, 0),
    J.LEFT_COLLAR: (0, 0, 1),
    J.RIGHT_COLLAR: (0, 0, 1),
    J.LEFT_SHOULDER: (0, -1, 0),
    J.RIGHT_SHOULDER: (0, 1, 0),
    J.LEFT_ELBOW: (0, -1, 0),
    J.RIGHT_ELBOW: (0, 1, 0),
}
STRAIGHT = np.sin(np.deg2rad(15.0))  # below this bend the hinge axis blends into the parent's


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def frame_from(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Rotation matrices whose columns are the bone direction, the second direction made orthogonal, their cross."""
    x = unit(primary)
    y = unit(secondary - np.sum(secondary * x, axis=-1, keepdims=True) * x)
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def _across(joints: np.ndarray, left: int, right: int, parent: int) -> np.ndarray:
    """Left minus right as unit directions from their common parent: independent of the two bones' lengths, which
    HumanML3D's retargeting changes while it keeps their directions."""
    origin = joints[..., parent, :]
    return unit(unit(joints[..., left, :] - origin) - unit(joints[..., right, :] - origin))


def _second_direction(joint: int, joints: np.ndarray, parent_axis: np.ndarray) -> np.ndarray:
    """The twist-defining direction of `joint` in poses `joints` [F, 22, 3]; `parent_axis` is the fallback."""
    if joint == J.PELVIS:
        return _across(joints, J.LEFT_HIP, J.RIGHT_HIP, J.PELVIS)
    if joint in (J.SPINE3, J.NECK):
        return _across(joints, J.LEFT_COLLAR, J.RIGHT_COLLAR, J.SPINE3)
    if joint in (J.SPINE1, J.SPINE2):
        weight = 1 / 3 if joint == J.SPINE1 else 2 / 3
        return (1 - weight) * _across(joints, J.LEFT_HIP, J.RIGHT_HIP, J.PELVIS) + weight * _across(
            joints, J.LEFT_COLLAR, J.RIGHT_COLLAR, J.SPINE3
        )
    if joint in HINGES:
        return _hinge_axes(joints, *HINGES[joint], parent_axis[0] if parent_axis.ndim > 1 else parent_axis)
    return parent_axis


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotations [F, 3, 3] taking unit vectors a to b [F, 3] (no twist about either)."""
    v, c = np.cross(a, b), np.sum(a * b, axis=-1)
    k = np.zeros(a.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    factor = (1.0 / np.maximum(1.0 + c, 1e-9))[..., None, None]
    return np.eye(3) + k + k @ k * factor


def joint_frames(joints: np.ndarray, skeleton: Skeleton | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations [F, 22, 3, 3] taking the T-pose rest frames to the frames of `joints` [F, 22, 3], and the
    rest frames [22, 3, 3]. A limb's fallback twist axis is its rest hinge carried by the parent's rotation and the
    limb's own swing, so a straight limb keeps the twist it had while bent."""
    skeleton = skeleton or humanml3d_skeleton()
    count, frames = len(skeleton.joints), len(joints)
    rest_frames = np.broadcast_to(np.eye(3), (count, 3, 3)).copy()
    global_rotation = np.zeros((frames, count, 3, 3))
    for joint in range(count):
        parent = int(skeleton.parents[joint])
        parent_rotation = global_rotation[:, parent] if parent >= 0 else np.broadcast_to(np.eye(3), (frames, 3, 3))
        if joint not in BONE_CHILD:
            global_rotation[:, joint] = parent_rotation
            continue
        rest_bone, rest_second = np.array(REST_BONE[joint], np.float64), np.array(REST_SECOND[joint], np.float64)
        rest_frames[joint] = frame_from(rest_bone[None], rest_second[None])[0]
        bone = joints[:, BONE_CHILD[joint]] - joints[:, joint]
        fallback = parent_rotation @ rest_second
        if joint in (J.LEFT_SHOULDER, J.RIGHT_SHOULDER, J.LEFT_HIP, J.RIGHT_HIP):
            local_bone = unit(np.einsum("fji,fj->fi", parent_rotation, bone))
            turned = swing(np.broadcast_to(rest_bone, local_bone.shape), local_bone) @ rest_second
            fallback = np.einsum("fij,fj->fi", parent_rotation, turned)
        current = frame_from(bone, _second_direction(joint, joints, fallback))
        global_rotation[:, joint] = current @ rest_frames[joint].T
    return global_rotation, rest_frames


def _hinge_axes(joints: np.ndarray, a: int, b: int, c: int, start: np.ndarray) -> np.ndarray:
    """Per frame, the hinge axis of the limb a-b-c: the normal of its bend plane, signed to agree with the previous
    frame's axis (so it never flips), blending into the previous axis as the limb straightens. `start` seeds frame 0."""
    upper, lower = joints[:, b] - joints[:, a], joints[:, c] - joints[:, b]
    normal = np.cross(upper, lower)
    size = np.linalg.norm(normal, axis=-1)
    bend = size / np.maximum(np.linalg.norm(upper, axis=-1) * np.linalg.norm(lower, axis=-1), 1e-12)
    normal = normal / np.maximum(size, 1e-12)[:, None]
    weight = np.clip(bend / STRAIGHT, 0.0, 1.0)
    axes = np.empty_like(normal)
    previous = unit(start)
    for frame in range(len(joints)):
        n = normal[frame] if normal[frame] @ previous >= 0 else -normal[frame]
        previous = unit(weight[frame] * n + (1 - weight[frame]) * previous)
        axes[frame] = previous
    return axes


def global_rotations(joints: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """Global rotation matrices [F, 22, 3, 3] that turn the rest pose (identity rotations) into `joints` [F, 22, 3]."""
    return joint_frames(joints, skeleton)[0]


def fitted_offsets(joints: np.ndarray, global_rotation: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """Rest offsets [22, 3] under which forward kinematics of `global_rotation` reproduces `joints`: each child's
    position in its parent's frame, averaged over frames (exact when the motion is rigid, as codec output is:
    HumanML3D's own skeleton is not, its pelvis and upper-spine triangles follow the source's)."""
    skeleton = skeleton or humanml3d_skeleton()
    offsets = np.zeros((len(skeleton.joints), 3))
    for joint, parent in enumerate(skeleton.parents):
        if parent >= 0:
            local = np.einsum("fji,fj->fi", global_rotation[:, parent], joints[:, joint] - joints[:, parent])
            offsets[joint] = local.mean(axis=0)
    return offsets


def local_rotations(global_rotation: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """Parent-relative rotations [F, 22, 3, 3]; the root's is its global rotation."""
    skeleton = skeleton or humanml3d_skeleton()
    local = global_rotation.copy()
    for joint, parent in enumerate(skeleton.parents):
        if parent >= 0:
            local[:, joint] = np.swapaxes(global_rotation[:, parent], -1, -2) @ global_rotation[:, joint]
    return local
