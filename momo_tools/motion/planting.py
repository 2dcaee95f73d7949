"""Feet planted in the features themselves: the legs' root-relative positions and velocities rewritten so that each
ankle and toe stays where it is during its contact stretches, given the features' own root path.

The legs are locked as the written BVH's are (`foot_lock.lock_feet`: held feet, two-bone IK with the bone lengths
kept), then written back into the position and velocity channels of the knees, ankles and toes. Used on a transfer
output's x0 prediction while it is denoised (`--plant`), so that the network generates the rest of the body (hips,
pelvis, pace) to fit the planted feet, where the lock of the written BVH can only bend the leg afterwards.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import POSITIONS, VELOCITIES
from momo_tools.motion.foot_lock import FEET, lock_feet
from momo_tools.motion.humanml3d import recover_from_ric, recover_root
from momo_tools.motion.rotations import qrot

LEG_JOINTS = tuple(joint for _, *below_hip in FEET for joint in below_hip)  # knees, ankles, toes


def _position_columns(joint: int) -> slice:
    start = POSITIONS.start + (joint - 1) * 3
    return slice(start, start + 3)


def _velocity_columns(joint: int) -> slice:
    start = VELOCITIES.start + joint * 3
    return slice(start, start + 3)


def plant_feet(features: np.ndarray, contacts: np.ndarray, pace: np.ndarray | None = None) -> np.ndarray:
    """Features [T, 263] (unnormalised) whose feet hold still while `contacts` [T, 4] (> 0.5) mark them planted, the
    legs bent to reach them; every channel but the knees', ankles' and toes' positions and velocities unchanged.
    With `pace` (`foot_lock.ankle_strides` [T - 1, 2] of the motion the contacts are from), each swing is retimed to
    its pace (`lock_feet`)."""
    heading, root = recover_root(features)
    locked = lock_feet(recover_from_ric(features), contacts, pace)
    planted = np.array(features, dtype=np.float64, copy=True)
    for joint in LEG_JOINTS:
        world = locked[:, joint]
        planted[:, _position_columns(joint)] = qrot(heading, world - root * np.array([1.0, 0.0, 1.0]))
        planted[:-1, _velocity_columns(joint)] = qrot(heading[:-1], world[1:] - world[:-1])
    return planted.astype(features.dtype)
