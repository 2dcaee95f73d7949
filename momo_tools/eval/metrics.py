"""Motion-transfer metrics on unnormalised 263-d features at 20 fps, over the output's valid frames.

Each function's docstring is its definition: leader foot-contact similarity, follower rotation / location
nearest-neighbour similarity, foot skating ratio, floor penetration, jitter, the inversion reconstruction error, and
the leader-trajectory distance and heading error the direction options are judged by.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import CONTACTS, FOOT_JOINTS, FPS, POSITIONS
from momo_tools.motion.humanml3d import recover_from_ric


def leader_contact_similarity(output: np.ndarray, leader: np.ndarray) -> float:
    """Mean over frames and the 4 contact channels of [out > 0.5] == [leader > 0.5]."""
    n = min(len(output), len(leader))
    return float(np.mean((output[:n, CONTACTS] > 0.5) == (leader[:n, CONTACTS] > 0.5)))


Channels = slice | np.ndarray  # feature channels: a slice of the layout, or a boolean or index array


def follower_similarity(output: np.ndarray, leader: np.ndarray, follower: np.ndarray, channels: Channels) -> float:
    """Fraction of output frames whose nearest frame (L2 over `channels`) is one of the follower's, not the leader's."""
    return float(np.mean(_nearest(output, follower, channels) < _nearest(output, leader, channels)))


def follower_pull(output: np.ndarray, leader: np.ndarray, follower: np.ndarray, channels: Channels) -> float:
    """Mean over output frames of d_leader / (d_leader + d_follower), the distances (L2 over `channels`) to the
    nearest leader and follower frames: 0.5 is halfway, 1 the follower's own frames. Where `follower_similarity`
    has every frame nearer the follower (1.0), this still says how much nearer."""
    to_leader, to_follower = _nearest(output, leader, channels), _nearest(output, follower, channels)
    total = to_leader + to_follower
    return float(np.mean(np.where(total > 0, to_leader / np.where(total > 0, total, 1), 0.5)))


def _nearest(output: np.ndarray, frames: np.ndarray, channels: Channels) -> np.ndarray:
    """Per output frame, the L2 distance over `channels` to the nearest of `frames`."""
    return np.linalg.norm(output[:, None, channels] - frames[None, :, channels], axis=-1).min(axis=1)


def leader_trajectory_distance(output: np.ndarray, leader: np.ndarray) -> float:
    """Mean distance (m) over frames between the output's root path on the floor and the leader's, both recovered
    from their features (so both start at the origin facing the same way)."""
    n = min(len(output), len(leader))
    paths = [recover_from_ric(f[:n].astype(np.float64))[:, 0, [0, 2]] for f in (output, leader)]
    return float(np.linalg.norm(paths[0] - paths[1], axis=-1).mean())


def leader_heading_error_deg(output: np.ndarray, leader: np.ndarray) -> float:
    """Mean absolute difference (degrees) over frames between the output's facing direction and the leader's, both
    integrated from their root yaw velocities (channel 0) from the same start; 0 under root copy by construction."""
    n = min(len(output), len(leader))
    headings = [np.cumsum(f[:n, 0].astype(np.float64)) for f in (output, leader)]
    return float(np.rad2deg(np.abs(headings[0] - headings[1])).mean())


def foot_skating_ratio(features: np.ndarray) -> float:
    """Fraction of frames in which a foot joint is below 5 cm and moves more than 2.5 cm horizontally to the next."""
    joints = recover_from_ric(features)
    feet = joints[:, FOOT_JOINTS]
    low = feet[:-1, :, 1] < 0.05
    moving = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=0), axis=-1) > 0.025
    return float(np.mean(np.any(low & moving, axis=1)))


def floor_penetration(features: np.ndarray) -> float:
    """Mean depth (m) below y = 0 of the lowest foot joint, over the frames where it is below."""
    lowest = recover_from_ric(features)[:, FOOT_JOINTS, 1].min(axis=1)
    below = lowest < 0
    return float(-lowest[below].mean()) if below.any() else 0.0


def jitter(features: np.ndarray) -> float:
    """Mean norm of the third finite difference of joint positions, in m/s^3."""
    return joints_jitter(recover_from_ric(features))


def joints_jitter(joints: np.ndarray) -> float:
    """`jitter` of joint positions [F, J, 3] at 20 fps (e.g. a BVH as written)."""
    if len(joints) < 4:
        return 0.0
    return float(np.linalg.norm(np.diff(joints, n=3, axis=0), axis=-1).mean() * FPS**3)


def reconstruction_error_cm(reconstructed: np.ndarray, original: np.ndarray) -> tuple[float, float]:
    """(root-relative, global) mean joint-position error in cm between two feature sequences."""
    a, b = recover_from_ric(reconstructed), recover_from_ric(original)
    relative = np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1).mean() * 100
    return float(relative), float(np.linalg.norm(a - b, axis=-1).mean() * 100)


def softmax_baseline(leader: np.ndarray, follower: np.ndarray) -> np.ndarray:
    """Each leader frame replaced by the mean of the follower's frames weighted by softmax(l . f / sqrt(63)) over
    their root-relative positions, the form of attention (the root channels kept)."""
    scores = leader[:, POSITIONS].astype(np.float64) @ follower[:, POSITIONS].astype(np.float64).T
    scores /= np.sqrt(POSITIONS.stop - POSITIONS.start)
    weights = np.exp(scores - scores.max(axis=1, keepdims=True))
    weights /= weights.sum(axis=1, keepdims=True)
    out = (weights @ follower.astype(np.float64)).astype(np.float32)
    out[:, :4] = leader[:, :4]
    return out


def nearest_neighbour_baseline(leader: np.ndarray, follower: np.ndarray) -> np.ndarray:
    """Each leader frame replaced by the follower frame nearest in root-relative positions (the root channels kept)."""
    distance = np.linalg.norm(leader[:, None, POSITIONS] - follower[None, :, POSITIONS], axis=-1)
    out = follower[distance.argmin(axis=1)].copy()
    out[:, :4] = leader[:, :4]
    return out


# The paper's methods in its tables' order: MoMo, the two motion-space baselines (computed here from a leader and a
# follower), and MoMo's attention with nearest neighbours in latent space (a transfer of its own).
METHODS = ("momo", "nearest neighbour", "softmax", "latent nearest neighbour")
MOTION_BASELINES = {"nearest neighbour": nearest_neighbour_baseline, "softmax": softmax_baseline}


def method_outputs(
    momo: np.ndarray,
    latent: np.ndarray,
    leader: np.ndarray,
    follower: np.ndarray,
) -> dict[str, np.ndarray]:
    """One pair's output by each of `METHODS`, given MoMo's and the latent baseline's."""
    baselines = {name: baseline(leader, follower) for name, baseline in MOTION_BASELINES.items()}
    return {"momo": momo} | baselines | {"latent nearest neighbour": latent}
