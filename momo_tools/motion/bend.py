"""Follower augmentation for direction: copies of a motion whose path bends at a constant turning rate.

The 263-d features are heading-normalised, so turning a whole clip changes nothing; what lets each leader frame find
follower frames going its way is a follower that turns. A copy turning at `rate` degrees per second has frame k's
pose turned by rate * k / fps about the vertical axis through its root, and its root displacements turned likewise,
then re-encoded with the codec so that every channel stays consistent.

Not only the root channels change: HumanML3D's 6-D joint rotations (67..192) are the shortest rotations from fixed
rest directions to each bone's direction in the clip's frame (the first frame facing +Z), made relative to the
parent's, so for bones whose rest direction is not vertical (hips, collars, arms) they depend on how far a frame has
turned since the first. A bent copy therefore differs from its source in those channels too, as a real turning
motion does in the training data.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import FPS

DEFAULT_RATES = (-45.0, -22.5, 22.5, 45.0)  # with the original (0) these are the --rotations defaults


def _yaw(vectors: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Turn (..., 3) vectors about +Y by per-frame `angles` (radians; the first axis is frames)."""
    c, s = np.cos(angles), np.sin(angles)
    shape = (-1,) + (1,) * (vectors.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    out = vectors.copy()
    out[..., 0] = c * vectors[..., 0] + s * vectors[..., 2]
    out[..., 2] = -s * vectors[..., 0] + c * vectors[..., 2]
    return out


def bend_path(features: np.ndarray, rate_deg_per_s: float) -> np.ndarray:
    """Features [T, 263] of the same motion turning by an extra `rate_deg_per_s` (same number of rows).

    A positive rate raises the root yaw velocity (channel 0). Where the turned heading passes 180 degrees from the
    first frame's, the codec's heading quirk shows as a short spike in channel 0, as HumanML3D itself gives.
    """
    # The codec (and scipy) is imported here: the command line reads DEFAULT_RATES on every start.
    from momo_tools.motion.humanml3d import joints_to_features, recover_from_ric

    joints = recover_from_ric(features.astype(np.float64))
    angles = -np.deg2rad(rate_deg_per_s) * np.arange(len(joints)) / FPS
    root = joints[:, :1].copy()
    root[..., 1] = 0.0
    steps = _yaw(np.diff(root[:, 0], axis=0, prepend=root[:1, 0]), angles)
    new_root = np.cumsum(steps, axis=0)[:, None] + root[:1]
    bent = new_root + _yaw(joints - root, angles)
    extra = 2 * bent[-1] - bent[-2]  # T joint frames give T-1 rows: extend by one frame to keep the length
    return joints_to_features(np.concatenate([bent, extra[None]])).astype(np.float32)
