"""Motions as the model commands take them: 263-d features from a `.npy`, or any file `momo convert` reads."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.arrays import load_npy
from momo_tools.io.captions import first_caption
from momo_tools.io.motion_in import MAX_METRES, MIN_ROWS, LoadOptions, convert_file, require_file
from momo_tools.io.noise_cache import content_hash
from momo_tools.motion.features import FEATURE_DIM


@dataclass(frozen=True)
class MotionFile:
    path: Path
    features: np.ndarray  # [T, 263] float32, not normalised
    caption: str | None
    content_hash: str


def features_or_joints(path: Path) -> tuple[str, np.ndarray]:
    """("features", [T, 263]) or ("joints", [T, 22, 3]) from a `.npy`, refusing any other shape."""
    array = load_npy(path)
    if array.ndim == 2 and array.shape[1] == FEATURE_DIM:
        return "features", array
    if array.ndim == 3 and array.shape[1:] == (22, 3):
        return "joints", array
    raise InputError(path, f"shape {array.shape} is neither features (T, {FEATURE_DIM}) nor joints (T, 22, 3)")


def read_motion(path: str | Path, options: LoadOptions | None = None) -> MotionFile:
    """Features of a motion: a features `.npy` (T, 263) as it is, anything else converted as `momo convert` does
    (with its reading `options`)."""
    path = Path(path)
    require_file(path)
    features = None
    if path.suffix.lower() == ".npy":
        kind, array = features_or_joints(path)
        features = array if kind == "features" else None
    if features is None:
        features, _ = convert_file(path, options)
    if len(features) < MIN_ROWS:
        raise InputError(path, f"{len(features)} feature row(s): a motion needs at least {MIN_ROWS}")
    if not np.isfinite(features).all() or np.abs(features).max() > MAX_METRES:
        raise InputError(path, f"features hold NaN, inf or values beyond {MAX_METRES:g}")
    features = np.asarray(features, dtype=np.float32)
    return MotionFile(path, features, first_caption(path), content_hash(features.tobytes()))
