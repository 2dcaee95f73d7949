"""Body parts by name, and the feature channels that describe everything outside them.

A transfer `--parts arms` takes the follower's style on the arms and the leader's motion elsewhere: the channels of
every joint outside the parts (its root-relative position, rotation and velocity), the root's own channels and the
foot contacts of a leg outside them are held to the leader's while the output is denoised (`leader_channels`).
"""

from __future__ import annotations

import numpy as np

from momo_tools.errors import SettingError
from momo_tools.motion.features import CONTACTS, FEATURE_DIM, NUM_JOINTS, POSITIONS, ROTATIONS, VELOCITIES, Joint
from momo_tools.motion.skeleton import humanml3d_skeleton

J = Joint
_LIMBS: dict[str, tuple[Joint, ...]] = {
    "left_arm": (J.LEFT_COLLAR, J.LEFT_SHOULDER, J.LEFT_ELBOW, J.LEFT_WRIST),
    "right_arm": (J.RIGHT_COLLAR, J.RIGHT_SHOULDER, J.RIGHT_ELBOW, J.RIGHT_WRIST),
    "left_leg": (J.LEFT_HIP, J.LEFT_KNEE, J.LEFT_ANKLE, J.LEFT_FOOT),
    "right_leg": (J.RIGHT_HIP, J.RIGHT_KNEE, J.RIGHT_ANKLE, J.RIGHT_FOOT),
    "spine": (J.SPINE1, J.SPINE2, J.SPINE3),
    "head": (J.NECK, J.HEAD),
}
PARTS: dict[str, tuple[Joint, ...]] = _LIMBS | {
    "arms": _LIMBS["left_arm"] + _LIMBS["right_arm"],
    "legs": _LIMBS["left_leg"] + _LIMBS["right_leg"],
    "upper": _LIMBS["spine"] + _LIMBS["head"] + _LIMBS["left_arm"] + _LIMBS["right_arm"],
    "lower": _LIMBS["left_leg"] + _LIMBS["right_leg"],  # the legs: the root (pelvis) is always the leader's
}
# each foot's two contact channels (left ankle, left foot; right ankle, right foot) go with its leg
_CONTACTS_OF = {J.LEFT_ANKLE: (0, 1), J.RIGHT_ANKLE: (2, 3)}


def part_joints(parts: tuple[str, ...]) -> tuple[int, ...]:
    """The joints (HumanML3D order, sorted) of the named parts; the pelvis (the root) is in none of them."""
    unknown = [name for name in parts if name not in PARTS]
    if unknown:
        raise SettingError("parts", unknown[0], f"is not a body part; the parts are {', '.join(PARTS)}")
    return tuple(sorted({int(joint) for name in parts for joint in PARTS[name]}))


def leader_channels(parts: tuple[str, ...]) -> np.ndarray:
    """The [263] bool mask of the channels an output of `parts` takes from its leader: the root's, and every joint's
    outside the parts (position, rotation, velocity; a foot's contacts with its leg)."""
    inside = set(part_joints(parts))
    mask = np.ones(FEATURE_DIM, dtype=bool)
    for joint in inside:
        mask[_channels(joint)] = False
        for contact in _CONTACTS_OF.get(Joint(joint), ()):
            mask[CONTACTS.start + contact] = False
    return mask


def _channels(joint: int) -> list[int]:
    """The feature channels of one joint other than the root: its position, rotation and velocity."""
    position = POSITIONS.start + 3 * (joint - 1)
    rotation = ROTATIONS.start + 6 * (joint - 1)
    velocity = VELOCITIES.start + 3 * joint
    return [*range(position, position + 3), *range(rotation, rotation + 6), *range(velocity, velocity + 3)]


def part_channels(parts: tuple[str, ...], group: slice) -> np.ndarray:
    """The indices of `group` (POSITIONS or ROTATIONS) that belong to the parts' joints, e.g. to measure the
    follower's style on the parts alone."""
    width = 3 if group == POSITIONS else 6
    return np.array([group.start + width * (joint - 1) + k for joint in part_joints(parts) for k in range(width)])


def outside_joints(parts: tuple[str, ...]) -> tuple[int, ...]:
    """The joints the parts leave to the leader (the root among them)."""
    inside = set(part_joints(parts))
    return tuple(joint for joint in range(NUM_JOINTS) if joint not in inside)


def seam_bones(parts: tuple[str, ...]) -> tuple[int, ...]:
    """The bones (named by their child joint) that cross between the parts and the rest."""
    inside = set(part_joints(parts))
    parents = humanml3d_skeleton().parents
    return tuple(joint for joint in range(1, NUM_JOINTS) if (joint in inside) != (int(parents[joint]) in inside))


def boundary_joints(parts: tuple[str, ...]) -> tuple[int, ...]:
    """The joints on either side of a seam between the parts and the rest (both ends of each `seam_bones` bone),
    where a badly joined transfer jerks."""
    parents = humanml3d_skeleton().parents
    return tuple(sorted({end for joint in seam_bones(parts) for end in (joint, int(parents[joint]))}))
