"""Training data: a HumanML3D-layout folder (as `momo convert` writes it) read into memory, its normalisation, and
the deterministic random crops of each training step.

Every random choice of step s comes from generators seeded by (seed, s), so a resumed run draws exactly what an
uninterrupted one would, with no data-loader state to save.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import MomoError
from momo_tools.io.captions import read_captions
from momo_tools.model.motion_model import Normaliser
from momo_tools.motion.features import FEATURE_DIM, GROUPS

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainingClip:
    name: str
    features: np.ndarray  # [T, 263] float32, not normalised
    captions: tuple[str, ...]


def load_training_folder(folder: str | Path, min_frames: int = 16) -> list[TrainingClip]:
    """Every clip with features and at least one caption; a file that cannot be used is reported and skipped."""
    folder = Path(folder)
    feature_dir, text_dir = folder / "new_joint_vecs", folder / "texts"
    if not feature_dir.is_dir():
        raise FileNotFoundError(f"{folder}: no new_joint_vecs/ folder (write one with `momo convert ... -o {folder}`)")
    clips = []
    for path in sorted(feature_dir.glob("*.npy")):
        problem = None
        try:
            features = np.load(path)
        except (OSError, ValueError) as error:
            problem = f"unreadable ({error})"
        else:
            if features.ndim != 2 or features.shape[1] != FEATURE_DIM:
                problem = f"shape {features.shape} is not (T, {FEATURE_DIM})"
            elif not np.isfinite(features).all():
                problem = "holds NaN or inf"
            elif len(features) < min_frames:
                problem = f"{len(features)} frames, fewer than {min_frames}"
        caption_path = text_dir / f"{path.stem}.txt"
        captions = read_captions(caption_path)
        if problem is None and not captions:
            problem = f"no caption in {caption_path}"
        if problem is not None:
            log.warning("skipped %s: %s", path, problem)
            continue
        clips.append(TrainingClip(path.stem, features.astype(np.float32), captions))
    if not clips:
        raise MomoError(f"{folder}: no usable training clip")
    return clips


def normaliser_from_clips(clips: list[TrainingClip]) -> Normaliser:
    """Mean over all frames; standard deviation averaged within each HumanML3D feature group (root yaw velocity,
    root xz velocity, root height, joint positions, rotations, velocities, foot contacts), as HumanML3D does."""
    frames = np.concatenate([clip.features for clip in clips]).astype(np.float64)
    mean, std = frames.mean(axis=0), frames.std(axis=0)
    for group in GROUPS:
        std[group] = std[group].mean()
    return Normaliser(mean.astype(np.float32), np.maximum(std, 1e-6).astype(np.float32))


@dataclass(frozen=True)
class Batch:
    features: np.ndarray  # [B, T, 263] normalised, zero-padded
    lengths: np.ndarray  # [B]
    captions: list[str]


def draw_batch(
    clips: list[TrainingClip],
    normaliser: Normaliser,
    batch: int,
    max_frames: int,
    seed: int,
    step: int,
    rank: int = 0,
    by_frames: bool = False,
) -> Batch:
    """Step `step`'s batch for data-parallel rank `rank`: random clips, random captions, random crops.

    `by_frames` draws a clip in proportion to its length, so that a corpus of few long clips (CMU's takes of 10-30 s)
    weighs by its motion rather than by its count against many short ones."""
    rng = np.random.default_rng([seed, step, rank])
    if by_frames:
        weights = np.array([len(clip.features) for clip in clips], dtype=np.float64)
        chosen = rng.choice(len(clips), size=batch, p=weights / weights.sum())
    else:
        chosen = rng.integers(len(clips), size=batch)
    lengths = np.array([min(len(clips[i].features), max_frames) for i in chosen])
    features = np.zeros((batch, int(lengths.max()), FEATURE_DIM), dtype=np.float32)
    captions = []
    for row, (index, length) in enumerate(zip(chosen, lengths)):
        clip = clips[index]
        start = int(rng.integers(len(clip.features) - length + 1))
        crop = clip.features[start : start + length]
        features[row, :length] = (crop - normaliser.mean) / normaliser.std
        captions.append(clip.captions[int(rng.integers(len(clip.captions)))])
    return Batch(features, lengths, captions)
