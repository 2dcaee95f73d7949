"""Left/right mirroring as HumanML3D augments its data (the `M*` files)."""

from __future__ import annotations

import re

import numpy as np

from momo_tools.motion.skeleton import LEFT_JOINTS, RIGHT_JOINTS

_SWAPS = {"left": "right", "right": "left", "clockwise": "counterclockwise", "counterclockwise": "clockwise"}
_WORD = re.compile(r"\b(left|right|clockwise|counterclockwise)\b", flags=re.IGNORECASE)


def mirror_joints(joints: np.ndarray) -> np.ndarray:
    """Reflect x -> -x and swap the left and right joints of SMPL-22 joints (T, 22, 3)."""
    mirrored = joints.copy()
    mirrored[..., 0] *= -1
    mirrored[:, list(LEFT_JOINTS) + list(RIGHT_JOINTS)] = mirrored[:, list(RIGHT_JOINTS) + list(LEFT_JOINTS)]
    return mirrored


def mirror_caption(text: str) -> str:
    """Swap 'left'/'right' and 'clockwise'/'counterclockwise' in a caption, keeping the case of the first letter."""

    def swap(match: re.Match) -> str:
        word = match.group(0)
        other = _SWAPS[word.lower()]
        return other.capitalize() if word[0].isupper() else other

    return _WORD.sub(swap, text)
