"""Foot locking: feet stay where they are planted while the features mark them in contact.

During each contact stretch of an ankle or toe, its horizontal position is held at the stretch's mean (blended in
and out over a few frames); the leg then reaches the held ankle by two-bone IK in its own bend plane, and the foot
points at the held toe, with every bone length kept.

Given the pace of another motion (a transfer's leader: how far its ankles move from frame to frame, `ankle_strides`),
each swing between two stances is also retimed: the ankle keeps its own path from one planted place to the next, but
covers it as the pace's ankle covers its own swing, so a foot that would stop halfway (a step of its own inside the
leader's swing) moves through instead.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import Joint

FEET = (
    (Joint.LEFT_HIP, Joint.LEFT_KNEE, Joint.LEFT_ANKLE, Joint.LEFT_FOOT),
    (Joint.RIGHT_HIP, Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE, Joint.RIGHT_FOOT),
)
CONTACT_COLUMNS = {
    7: 0,
    10: 1,
    8: 2,
    11: 3,
}  # joint -> column of the (left ankle, left toe, right ankle, right toe) contacts
BLEND = 3  # frames to blend into and out of a lock


def _stretches(flags: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], flags.astype(int), [0]]))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))


def _held_positions(track: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """The horizontal positions of one joint with its contact stretches held still."""
    held = track.copy()
    weight = np.zeros(len(track))
    target = track.copy()
    for start, stop in _stretches(flags):
        anchor = track[start:stop, [0, 2]].mean(axis=0)
        for frame in range(max(0, start - BLEND), min(len(track), stop + BLEND)):
            inside = (
                1.0 if start <= frame < stop else 1.0 - (min(abs(frame - start), abs(frame - stop + 1)) / (BLEND + 1))
            )
            if inside > weight[frame]:
                weight[frame] = inside
                target[frame, [0, 2]] = anchor
    held[:, [0, 2]] = (1 - weight[:, None]) * track[:, [0, 2]] + weight[:, None] * target[:, [0, 2]]
    return held


def ankle_strides(joints: np.ndarray) -> np.ndarray:
    """How far each ankle (left, right) of joints [F, 22, 3] moves from one frame to the next [F - 1, 2]: all that
    retiming swings needs of the motion that sets their pace, small enough to keep beside a transfer's output."""
    return np.stack([np.linalg.norm(np.diff(joints[:, ankle], axis=0), axis=-1) for _, _, ankle, _ in FEET], axis=-1)


def _retimed_swings(track: np.ndarray, swinging: np.ndarray, strides: np.ndarray) -> np.ndarray:
    """`track` [F, 3] with each swing (a stretch of `swinging`) moved along its own path, from the last stance frame
    (or the clip's first) to the first of the next (or the clip's last), at the pace of `strides` [F - 1] (how far
    the pace's ankle moves between frames): the fraction of its path covered by each frame is the fraction the pace
    has covered of its own."""
    retimed = track.copy()
    for start, stop in _stretches(swinging):
        first, last = max(start - 1, 0), min(stop + 1, len(track))
        frames = slice(first, last)
        covered = _covered(track[frames])
        wanted = _cumulative(strides[first : last - 1])
        if covered[-1] < 1e-6 or wanted[-1] < 1e-6:
            continue
        at = np.interp(wanted / wanted[-1] * covered[-1], covered, np.arange(len(covered)))
        below = np.minimum(np.floor(at).astype(int), len(covered) - 2)
        share = (at - below)[:, None]
        retimed[frames] = (1 - share) * track[frames][below] + share * track[frames][below + 1]
    return retimed


def _covered(path: np.ndarray) -> np.ndarray:
    """Cumulative length of `path` [N, 3] at each point (0 at the first), strictly increasing so it can be inverted."""
    return _cumulative(np.linalg.norm(np.diff(path, axis=0), axis=-1))


def _cumulative(steps: np.ndarray) -> np.ndarray:
    """Distance covered at each of N points [N] after steps [N - 1] between them (each lengthened by 1e-9)."""
    return np.concatenate([[0.0], np.cumsum(steps + 1e-9)])


def _two_bone(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New knee and ankle [F, 3] reaching `goal` with the same thigh and shin lengths, in the leg's bend plane."""
    thigh, shin = np.linalg.norm(knee - hip, axis=-1), np.linalg.norm(ankle - knee, axis=-1)
    reach = goal - hip
    distance = np.clip(np.linalg.norm(reach, axis=-1), 1e-6, (thigh + shin) * 0.9999)
    direction = reach / np.maximum(np.linalg.norm(reach, axis=-1, keepdims=True), 1e-9)
    bend = knee - hip - np.sum((knee - hip) * direction, axis=-1, keepdims=True) * direction
    bend /= np.maximum(np.linalg.norm(bend, axis=-1, keepdims=True), 1e-9)
    along = (thigh**2 - shin**2 + distance**2) / (2 * distance)
    across = np.sqrt(np.maximum(thigh**2 - along**2, 0.0))
    new_knee = hip + along[:, None] * direction + across[:, None] * bend
    return new_knee, hip + distance[:, None] * direction


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def lock_feet(joints: np.ndarray, contacts: np.ndarray, pace: np.ndarray | None = None) -> np.ndarray:
    """Joints [F, 22, 3] with the feet held during contacts [F, 4] (> 0.5 = in contact); with `pace` (the
    `ankle_strides` [F - 1, 2] of the motion whose steps these are, e.g. the leader's), each swing retimed to it.

    Where only the toe is planted (the heel lifting off), the foot pivots about the held toe: the ankle's goal is the
    toe's held place plus the foot as the motion holds it, so a planted toe does not drag with the ankle."""
    if pace is not None and pace.shape != (len(joints) - 1, len(FEET)):
        raise ValueError(f"a pace of {pace.shape} ankle strides for {len(joints)} frames")
    out = joints.copy()
    for side, (hip, knee, ankle, toe) in enumerate(FEET):
        ankle_planted = contacts[:, CONTACT_COLUMNS[ankle]] > 0.5
        toe_planted = contacts[:, CONTACT_COLUMNS[toe]] > 0.5
        goal_ankle = _held_positions(joints[:, ankle], ankle_planted)
        goal_toe = _held_positions(joints[:, toe], toe_planted)
        foot = joints[:, ankle] - joints[:, toe]
        pivoting = toe_planted & ~ankle_planted
        goal_ankle[pivoting] = goal_toe[pivoting] + foot[pivoting]
        if pace is not None:
            goal_ankle = _retimed_swings(goal_ankle, ~(ankle_planted | toe_planted), pace[:, side])
        out[:, knee], out[:, ankle] = _two_bone(joints[:, hip], joints[:, knee], joints[:, ankle], goal_ankle)
        length = np.linalg.norm(foot, axis=-1, keepdims=True)
        pointing = np.where(toe_planted[:, None], goal_toe - out[:, ankle], -foot)
        out[:, toe] = out[:, ankle] + length * _unit(pointing)
    return out
