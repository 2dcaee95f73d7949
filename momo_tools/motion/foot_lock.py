"""Foot locking: feet stay where they are planted while the features mark them in contact.

During each contact stretch of an ankle or toe, its horizontal position is held at the stretch's mean (blended in
and out over a few frames); the leg then reaches the held ankle by two-bone IK in its own bend plane, and the foot
points at the held toe, with every bone length kept.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import Joint

FEET = ((Joint.LEFT_HIP, Joint.LEFT_KNEE, Joint.LEFT_ANKLE, Joint.LEFT_FOOT),
        (Joint.RIGHT_HIP, Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE, Joint.RIGHT_FOOT))
CONTACT_COLUMNS = {7: 0, 10: 1, 8: 2, 11: 3}  # joint -> column of the (left ankle, left toe, right ankle, right toe) contacts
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
            inside = 1.0 if start <= frame < stop else 1.0 - (min(abs(frame - start), abs(frame - stop + 1)) / (BLEND + 1))
            if inside > weight[frame]:
                weight[frame] = inside
                target[frame, [0, 2]] = anchor
    held[:, [0, 2]] = (1 - weight[:, None]) * track[:, [0, 2]] + weight[:, None] * target[:, [0, 2]]
    return held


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


def lock_feet(joints: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """Joints [F, 22, 3] with the feet held during contacts [F, 4] (> 0.5 = in contact).

    Where only the toe is planted (the heel lifting off), the foot pivots about the held toe: the ankle's goal is the
    toe's held place plus the foot as the motion holds it, so a planted toe does not drag with the ankle."""
    out = joints.copy()
    for hip, knee, ankle, toe in FEET:
        ankle_planted = contacts[:, CONTACT_COLUMNS[ankle]] > 0.5
        toe_planted = contacts[:, CONTACT_COLUMNS[toe]] > 0.5
        goal_ankle = _held_positions(joints[:, ankle], ankle_planted)
        goal_toe = _held_positions(joints[:, toe], toe_planted)
        foot = joints[:, ankle] - joints[:, toe]
        pivoting = toe_planted & ~ankle_planted
        goal_ankle[pivoting] = goal_toe[pivoting] + foot[pivoting]
        out[:, knee], out[:, ankle] = _two_bone(joints[:, hip], joints[:, knee], joints[:, ankle], goal_ankle)
        length = np.linalg.norm(foot, axis=-1, keepdims=True)
        pointing = np.where(toe_planted[:, None], goal_toe - out[:, ankle], -foot)
        out[:, toe] = out[:, ankle] + length * _unit(pointing)
    return out
