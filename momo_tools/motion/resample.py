"""Resampling motions in time by interpolation (never by stride: 59.94 or 250 Hz break an integer stride)."""

from __future__ import annotations

import numpy as np


def resample_times(frame_count: int, source_fps: float, target_fps: float) -> np.ndarray:
    """Times k / target_fps, k = 0, 1, ..., for every time up to the last source frame's."""
    duration = (frame_count - 1) / source_fps
    count = int(np.floor(duration * target_fps + 1e-9)) + 1
    return np.arange(count) / target_fps


def resample_linear(values: np.ndarray, source_fps: float, target_fps: float) -> np.ndarray:
    """Linear interpolation along axis 0 from `source_fps` to `target_fps`."""
    if abs(source_fps - target_fps) < 1e-9:
        return values.copy()
    position = resample_times(len(values), source_fps, target_fps) * source_fps
    lower = np.minimum(np.floor(position).astype(int), len(values) - 1)
    upper = np.minimum(lower + 1, len(values) - 1)
    weight = (position - lower).reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - weight) * values[lower] + weight * values[upper]
