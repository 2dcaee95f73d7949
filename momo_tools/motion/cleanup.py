"""Leading frames that do not belong to the motion: a reference pose, or a jump into the clip.

The cgspeed CMU releases start with a T-pose that blends into the motion over a few frames; some clips start with
frames far from the rest (cmu_daz_07_12: two frames 85 cm below). Both show as per-frame pose or position changes far
faster than the clip's own. We look for them in the first quarter second only, and once found, also drop the frames
right after them that still move much faster than the clip (the end of a blend).
"""

from __future__ import annotations

import numpy as np

LEAD_WINDOW_S = 0.25
_POSE_SPEED_FACTOR = 4.0  # x the clip's median pose speed: a glitch
_POSE_SPEED_MIN = 1.2  # statures per second of mean root-relative joint speed, at the least
_BLEND_FACTOR = 2.0  # x the median: still blending, after a glitch
_JUMP_SPEED = 20.0  # statures per second for the fastest joint: nothing in a body moves that fast
_JUMP_FACTOR = 5.0


_CHUNK = 1 << 16  # frames at a time: an hour at 120 fps keeps its temporaries small


def _speeds(joints: np.ndarray, fps: float, stature: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame step, in statures per second: the pose's mean joint speed relative to the root, and the fastest
    joint's speed. Computed over chunks of frames (each step within one), as over the whole clip, value for value."""
    pose, jump = [], []
    for start in range(0, len(joints) - 1, _CHUNK):
        part = joints[start : start + _CHUNK + 1]
        relative = part - part[:, :1]
        pose.append(np.linalg.norm(np.diff(relative, axis=0), axis=-1).mean(axis=1) * fps / stature)
        jump.append(np.linalg.norm(np.diff(part, axis=0), axis=-1).max(axis=1) * fps / stature)
    return np.concatenate(pose), np.concatenate(jump)


def leading_glitch_frames(joints: np.ndarray, fps: float) -> int:
    """How many leading frames to drop from joints (F, 22, 3) sampled at `fps`."""
    if len(joints) < 3:
        return 0
    stature = float(np.median(np.ptp(joints[..., 1], axis=1)))  # per frame, so glitch frames do not inflate it
    if stature <= 0:
        return 0
    pose_speed, jump_speed = _speeds(joints, fps, stature)
    window = min(int(np.ceil(LEAD_WINDOW_S * fps)), max(len(pose_speed) // 2, 1))
    pose_median = float(np.median(pose_speed))
    glitch = (pose_speed[:window] > max(_POSE_SPEED_FACTOR * pose_median, _POSE_SPEED_MIN)) | (
        jump_speed[:window] > max(_JUMP_FACTOR * float(np.median(jump_speed)), _JUMP_SPEED)
    )
    hits = np.flatnonzero(glitch)
    if not len(hits):
        return 0
    last = int(hits[-1])
    while last + 1 < window and pose_speed[last + 1] > _BLEND_FACTOR * pose_median:
        last += 1
    return last + 1
