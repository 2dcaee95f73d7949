"""The HumanML3D 263-d motion features: joints (T, 22, 3) -> features (T-1, 263) and back.

This reproduces the published processing (`motion_representation.ipynb` of HumanML3D, Guo et al. 2022), including
the quirks its numbers depend on; each is marked QUIRK where it lives. Written from a specification of that
notebook, in vectorised float64 numpy (the published code rounds to float32 inside its
quaternion helpers; the difference is ~1e-5). Output features are float32 as published.

The feature layout (which channels hold what) is in `features.py`.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from momo_tools.errors import CodecError
from momo_tools.motion.features import (
    FEATURE_DIM,
    NUM_JOINTS,
    POSITIONS,
    ROTATIONS,
    VELOCITIES,
    Joint,
)
from momo_tools.motion.rotations import (
    cont6d_to_matrix,
    normalize,
    qbetween,
    qinv,
    qmul,
    qrot,
    quat_to_cont6d,
    quat_to_matrix,
    yaw_quat,
)
from momo_tools.motion.skeleton import Skeleton, humanml3d_skeleton

FOOT_THRESHOLD = 0.002  # squared per-frame displacement, m^2 (0.894 m/s at 20 fps)
HEADING_SMOOTHING_SIGMA = 20.0
FEET_LEFT = (Joint.LEFT_ANKLE, Joint.LEFT_FOOT)
FEET_RIGHT = (Joint.RIGHT_ANKLE, Joint.RIGHT_FOOT)
_HIP_R, _HIP_L = Joint.RIGHT_HIP, Joint.LEFT_HIP
_SHOULDER_R, _SHOULDER_L = Joint.RIGHT_SHOULDER, Joint.LEFT_SHOULDER
_LEG_BONES = (Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE)  # the right thigh and shin set the root's scale

_CHAIN_START_JOINTS = (1, 2, 3, 13, 14)
_CHUNK_FRAMES = 2048  # frames encoded at a time: large batches of small arrays run faster when they fit the cache


def _check_joints(joints: np.ndarray) -> np.ndarray:
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3):
        raise CodecError(f"expected joints of shape (T, 22, 3), got {joints.shape}")
    if joints.shape[0] < 2:
        raise CodecError(f"a motion needs at least 2 frames to give one feature row, got {joints.shape[0]}")
    if not np.all(np.isfinite(joints)):
        raise CodecError("joints contain NaN or inf")
    return joints


def _bone_vectors(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(T, 21, 3) vectors from each joint's parent to the joint, for joints 1..21."""
    return joints[:, 1:] - joints[:, skeleton.parents[1:]]


def uniform_skeleton(joints: np.ndarray, skeleton: Skeleton | None = None) -> np.ndarray:
    """Put the motion on the target skeleton: keep every bone's direction, give it the target length.

    The root trajectory (height included) is scaled by the ratio of the right leg's length (thigh + shin, measured
    on frame 0) of the target to the source; so input units do not matter. The published code does this by IK then
    FK; since its FK only depends on the bones' world directions, re-lengthening bones along their directions is the
    same map without the float32 round trip.
    """
    skeleton = skeleton or humanml3d_skeleton()
    first = np.linalg.norm(_bone_vectors(joints[:1], skeleton)[0], axis=-1)
    source_leg = first[_LEG_BONES[0] - 1] + first[_LEG_BONES[1] - 1]
    target_leg = skeleton.bone_lengths[_LEG_BONES[0]] + skeleton.bone_lengths[_LEG_BONES[1]]
    scale = target_leg / source_leg if source_leg > 0 else np.nan
    out = np.empty_like(joints)
    for start in range(0, len(joints), _CHUNK_FRAMES):
        chunk = slice(start, start + _CHUNK_FRAMES)
        bones = _bone_vectors(joints[chunk], skeleton)
        lengths = np.linalg.norm(bones, axis=-1)
        if np.any(lengths < 1e-9):
            t, b = np.argwhere(lengths < 1e-9)[0]
            raise CodecError(
                f"joints {skeleton.joints[b + 1]} and {skeleton.joints[skeleton.parents[b + 1]]} coincide at frame "
                f"{start + t}: a zero-length bone has no direction (map a different source joint)"
            )
        directions = bones / lengths[..., None]
        block = out[chunk]
        block[:, 0] = joints[chunk, 0] * scale
        for j in range(1, NUM_JOINTS):
            block[:, j] = block[:, skeleton.parents[j]] + directions[:, j - 1] * skeleton.bone_lengths[j]
    return out


def _facing_angle(across: np.ndarray) -> np.ndarray:
    """Yaw of the forward direction cross(+Y, across): atan2(f_x, f_z) with forward = (across_z, 0, -across_x)."""
    return np.arctan2(across[..., 2], -across[..., 0])


def face_z_rotation(joints: np.ndarray) -> np.ndarray:
    """The yaw rotation (quaternion) that turns frame 0 to face +Z, from hips and shoulders (the correct order)."""
    first = joints[0]
    across = (first[_HIP_R] - first[_HIP_L]) + (first[_SHOULDER_R] - first[_SHOULDER_L])
    return yaw_quat(-_facing_angle(across))


def heading_rotations(joints: np.ndarray) -> np.ndarray:
    """Per-frame rotations (T, 4) from world to heading frame, as the published IK computes them.

    QUIRK (kept, the features depend on it): the published IK unpacks `face_joint_idx` in the wrong order, so its
    `across` is shoulders MINUS hips: (L_hip - R_hip) + (R_shoulder - L_shoulder).
    QUIRK: the forward direction is smoothed over time with a Gaussian of sigma 20 frames (radius 80, edges by
    'nearest'), so a frame's heading depends on 80 frames either side; and frame 0's rotation is forced to identity
    (its true heading then shows up in row 0's rotation velocity).
    """
    across = (joints[:, _HIP_L] - joints[:, _HIP_R]) + (joints[:, _SHOULDER_R] - joints[:, _SHOULDER_L])
    across = normalize(across)
    forward = np.stack([across[:, 2], np.zeros(len(across)), -across[:, 0]], axis=-1)  # cross(+Y, across)
    forward = gaussian_filter1d(forward, HEADING_SMOOTHING_SIGMA, axis=0, mode="nearest")
    rotations = yaw_quat(-np.arctan2(forward[:, 0], forward[:, 2]))  # = qbetween(forward, +Z)
    rotations[0] = (1.0, 0.0, 0.0, 0.0)
    return rotations


def ik_local_rotations(joints: np.ndarray, root_rotations: np.ndarray) -> np.ndarray:
    """HumanML3D's IK local rotations as quaternions (T, 22, 4); index 0 holds the root (heading) rotation.

    Each bone's world rotation is the shortest arc from its raw rest direction to its direction: a swing with no
    twist. QUIRK: every chain, the two arm chains that branch at spine3 included, starts from the root rotation, so a
    chain-start joint (hips, spine1, collars) stores inv(root) ⊗ swing and carries the heading.
    """
    skeleton = humanml3d_skeleton()
    directions = normalize(_bone_vectors(joints, skeleton))
    swings = qbetween(skeleton.raw_offsets[1:], directions)  # (T, 21, 4)
    world = np.concatenate([root_rotations[:, None], swings], axis=1)
    previous = skeleton.parents.copy()
    previous[0] = 0
    previous[list(_CHAIN_START_JOINTS)] = 0
    local = qmul(qinv(world[:, previous]), world)
    local[:, 0] = world[:, 0]
    return local


def foot_contacts(global_joints: np.ndarray, threshold: float = FOOT_THRESHOLD) -> np.ndarray:
    """(T-1, 4) contact labels: squared displacement to the next frame below `threshold` (strictly)."""
    feet = list(FEET_LEFT + FEET_RIGHT)
    step = global_joints[1:, feet] - global_joints[:-1, feet]
    return (np.sum(step * step, axis=-1) < threshold).astype(np.float64)


def frame_contacts(global_joints: np.ndarray) -> np.ndarray:
    """(T, 4) contact labels, one per frame: `foot_contacts`, the last frame repeating the one before (none planted
    in a clip of one frame)."""
    labels = foot_contacts(global_joints)
    return np.concatenate([labels, labels[-1:]]) if len(labels) else np.zeros((len(global_joints), 4))


def canonicalize(joints: np.ndarray) -> np.ndarray:
    """Uniform skeleton, on the floor, root at the XZ origin at frame 0, facing +Z at frame 0.

    QUIRK: the floor is the lowest point of ANY joint over ALL frames, not the feet.
    """
    positions = uniform_skeleton(joints)
    floor = positions[:, :, 1].min()
    origin = positions[0, 0] * np.array([1.0, 0.0, 1.0]) + np.array([0.0, floor, 0.0])
    facing = face_z_rotation(positions - origin)
    for start in range(0, len(positions), _CHUNK_FRAMES):
        chunk = positions[start : start + _CHUNK_FRAMES]
        chunk[:] = qrot(facing, chunk - origin)
    return positions


def joints_to_features(joints: np.ndarray, foot_threshold: float = FOOT_THRESHOLD) -> np.ndarray:
    """Encode joints (T, 22, 3) in SMPL order, metres, Y up, 20 fps into HumanML3D features (T-1, 263) float32.

    T frames give T-1 rows: every channel is truncated to the first T-1 frames or is a difference to the next.
    Only the floor and the heading need the whole clip; the rows are then encoded in chunks that fit the cache.
    """
    positions = canonicalize(_check_joints(joints))
    heading = heading_rotations(positions)
    features = np.empty((len(positions) - 1, FEATURE_DIM), dtype=np.float32)
    for start in range(0, len(features), _CHUNK_FRAMES):
        stop = min(start + _CHUNK_FRAMES, len(features))
        features[start:stop] = _encode_rows(positions[start : stop + 1], heading[start : stop + 1], foot_threshold)
    return features


def _encode_rows(positions: np.ndarray, heading: np.ndarray, foot_threshold: float) -> np.ndarray:
    """Feature rows for frames 0..n-2 of canonical positions (n, 22, 3) with their headings (n, 4)."""
    rows = len(positions) - 1
    contacts = foot_contacts(positions, foot_threshold)
    cont6d = quat_to_cont6d(ik_local_rotations(positions[:-1], heading[:-1])[:, 1:]).reshape(rows, -1)

    # QUIRK: the root's velocity is expressed in the NEXT frame's heading, the joints' velocities in the CURRENT one.
    root_velocity = qrot(heading[1:], positions[1:, 0] - positions[:-1, 0])
    # y of r_rot[t+1] ⊗ inv(r_rot[t]) for yaw quaternions is sin of half the yaw step: store the half angle.
    turn = heading[1:, 0] * -heading[:-1, 2] + heading[1:, 2] * heading[:-1, 0]
    root_turn = np.arcsin(np.clip(turn, -1.0, 1.0))

    relative = positions[:-1].copy()
    relative[..., [0, 2]] -= positions[:-1, :1, [0, 2]]  # QUIRK: x and z only, height stays absolute
    relative = qrot(heading[:-1, None], relative)
    local_velocity = qrot(heading[:-1, None], positions[1:] - positions[:-1])

    return np.concatenate(
        [
            root_turn[:, None],
            root_velocity[:, [0, 2]],
            relative[:, 0, 1:2],
            relative[:, 1:].reshape(rows, -1),
            cont6d,
            local_velocity.reshape(rows, -1),
            contacts,
        ],
        axis=-1,
    )


def _check_features(features: np.ndarray) -> np.ndarray:
    features = np.asarray(features, dtype=np.float64)
    if features.ndim != 2 or features.shape[1] != FEATURE_DIM:
        raise CodecError(f"expected features of shape (T, 263), got {features.shape}")
    if len(features) == 0:
        raise CodecError("the motion is empty (0 feature rows)")
    if not np.all(np.isfinite(features)):
        raise CodecError("features contain NaN or inf")
    return features


def recover_root(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Heading rotations (T, 4) and root positions (T, 3) integrated from the root channels."""
    features = _check_features(features)
    angle = np.zeros(len(features))
    angle[1:] = np.cumsum(features[:-1, 0])
    heading = yaw_quat(2.0 * angle)  # (cos a, 0, sin a, 0): the half angle is stored
    step = np.zeros((len(features), 3))
    step[1:, [0, 2]] = features[:-1, 1:3]
    root = np.cumsum(qrot(qinv(heading), step), axis=0)
    root[:, 1] = features[:, 3]
    return heading, root


def recover_from_ric(features: np.ndarray) -> np.ndarray:
    """Joint positions (T, 22, 3) from the root-relative position channels (HumanML3D's `recover_from_ric`)."""
    heading, root = recover_root(features)
    relative = features[:, POSITIONS].astype(np.float64).reshape(len(features), 21, 3)
    joints = qrot(qinv(heading)[:, None], relative)
    joints[..., 0] += root[:, None, 0]
    joints[..., 2] += root[:, None, 2]
    return np.concatenate([root[:, None], joints], axis=1)


def recover_from_rot(features: np.ndarray) -> np.ndarray:
    """Joint positions (T, 22, 3) by forward kinematics of the 6-D rotation channels on the target skeleton."""
    skeleton = humanml3d_skeleton()
    heading, root = recover_root(features)
    local = np.empty((len(features), NUM_JOINTS, 3, 3))
    local[:, 0] = quat_to_matrix(heading)
    local[:, 1:] = cont6d_to_matrix(features[:, ROTATIONS].astype(np.float64).reshape(len(features), 21, 6))
    joints = np.empty((len(features), NUM_JOINTS, 3))
    joints[:, 0] = root
    for chain in skeleton.kinematic_chains:
        world = local[:, 0]
        for parent, child in zip(chain[:-1], chain[1:]):
            world = world @ local[:, child]
            joints[:, child] = joints[:, parent] + world @ skeleton.offsets[child]
    return joints


def recover_with_next_frame(features: np.ndarray) -> np.ndarray:
    """Joints (T + 1, 22, 3): the T frames of `recover_from_ric` plus the frame after the last, which the last row's
    velocities imply (T rows come from T + 1 joint frames, so this restores the clip the features were made from)."""
    heading, _ = recover_root(features)
    joints = recover_from_ric(features)
    velocity = np.asarray(features[-1, VELOCITIES], dtype=np.float64).reshape(NUM_JOINTS, 3)
    following = joints[-1] + qrot(qinv(heading[-1])[None], velocity)
    return np.concatenate([joints, following[None]])
