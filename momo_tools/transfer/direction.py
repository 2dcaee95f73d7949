"""Where the output goes: the leader's root motion copied onto it after sampling.

MoMo leaves the path to the model (the paper's evaluation copies the root's yaw rate only), and a model asked for a
zombie walk moves at a zombie's pace, not the leader's. `copy` takes the leader's yaw velocity, so the output turns
where the leader turns; `path` also takes the leader's planar root velocity (in the root's own frame), so the output
walks the leader's trajectory at its pace; `none` keeps the model's.
"""

from __future__ import annotations

import numpy as np
import torch

from momo_tools.motion.features import FEATURE_DIM, ROOT_VELOCITY, ROOT_YAW_VELOCITY

DIRECTIONS = {"none": (), "copy": (ROOT_YAW_VELOCITY,), "path": (ROOT_YAW_VELOCITY, ROOT_VELOCITY)}


def direction_channels(mode: str) -> torch.Tensor:
    """The [263] bool mask of the root channels `mode` copies."""
    mask = torch.zeros(FEATURE_DIM, dtype=torch.bool)
    for channels in DIRECTIONS[mode]:
        mask[channels] = True
    return mask


def apply_direction(output: np.ndarray, leader: np.ndarray, mode: str) -> np.ndarray:
    """The output features [T, 263] with the leader's root channels of `mode` (both unnormalised, T <= leader's)."""
    if mode not in DIRECTIONS:
        raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, not {mode!r}")
    directed = output.copy()
    for channels in DIRECTIONS[mode]:
        directed[:, channels] = leader[: len(output), channels]
    return directed
