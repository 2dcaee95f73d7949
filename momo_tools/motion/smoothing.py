"""A light temporal smoothing of a motion's body channels, for transfer outputs.

MoMo's mixed attention gives each output frame values drawn from the follower's frames, and neighbouring frames may
draw on different ones: on the dataset-2 tuning pairs of `benchmarks/planted_feet.py` the outputs' joints jerk twice
as much as either input's (about 150 against 98 m/s^3), while the leader and follower denoised beside them keep their
own. The excess is frame to frame: a Gaussian of 0.75 frames over the body takes out much of it. The root channels
(the path `--direction` lays down) and the contact labels are kept; the transfer plants a planted output's feet again
afterwards (`pipeline/transfer.py`), since smoothing loosens them.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from momo_tools.motion.features import POSITIONS, VELOCITIES

BODY = slice(POSITIONS.start, VELOCITIES.stop)  # joint positions, rotations and velocities, the root's excepted


def smooth_body(features: np.ndarray, sigma: float) -> np.ndarray:
    """`features` [F, 263] with the body channels smoothed along time by a Gaussian of `sigma` frames (0: as given);
    the ends are held (the first and last frame repeated), so a clip keeps its first and last pose."""
    if sigma < 0:
        raise ValueError(f"a smoothing of {sigma:g} frames: give 0 (none) or more")
    smoothed = np.array(features, copy=True)
    if sigma > 0 and len(features) > 1:
        body = gaussian_filter1d(features[:, BODY].astype(np.float64), sigma, axis=0, mode="nearest")
        smoothed[:, BODY] = body.astype(features.dtype)
    return smoothed
