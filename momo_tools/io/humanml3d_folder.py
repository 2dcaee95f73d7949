"""A HumanML3D-layout folder as the evaluation reads it: `<split>.txt` (one id per line), `new_joint_vecs/<id>.npy`
(features, not normalised) and `texts/<id>.txt` (`caption#word/POS word/POS ...#start#end` lines)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.arrays import load_npy
from momo_tools.motion.features import FEATURE_DIM, FPS

# The published text-to-motion loader keeps motions of 40 to 199 rows.
MIN_ROWS, MAX_ROWS = 40, 200


@dataclass(frozen=True)
class Caption:
    text: str
    tokens: tuple[str, ...]  # `word/POS`


@dataclass(frozen=True)
class Item:
    name: str
    features: np.ndarray  # [T, 263] float32
    captions: tuple[Caption, ...]


def read_split(folder: str | Path, split: str = "test") -> list[str]:
    path = Path(folder) / f"{split}.txt"
    try:
        names = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None
    if not names:
        raise InputError(path, "lists no motion id")
    return names


def read_caption_lines(path: Path) -> list[tuple[Caption, float, float]]:
    """Every caption line of a HumanML3D text file with its (start, end) in seconds; (0, 0) marks a whole-motion
    caption, anything else a sub-clip (a missing or NaN time counts as 0, as the published loader reads it)."""
    lines = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split("#")
        if len(parts) < 2 or not parts[0].strip():
            raise InputError(path, f"line {number}: not 'caption#word/POS ...#start#end'")
        try:
            start, end = (float(p) if p.strip() else 0.0 for p in (parts[2:4] + ["", ""])[:2])
        except ValueError:
            raise InputError(path, f"line {number}: its start and end are not numbers") from None
        start, end = (0.0 if math.isnan(t) else t for t in (start, end))
        lines.append((Caption(parts[0].strip(), tuple(parts[1].split())), start, end))
    return lines


def _features(folder: Path, name: str) -> np.ndarray:
    path = folder / "new_joint_vecs" / f"{name}.npy"
    features = load_npy(path)
    if features.ndim != 2 or features.shape[1] != FEATURE_DIM or not np.isfinite(features).all():
        raise InputError(path, f"shape {features.shape}, or NaN/inf: not finite (T, {FEATURE_DIM}) features")
    return features.astype(np.float32)


def _caption_lines(folder: Path, name: str) -> list[tuple[Caption, float, float]]:
    text = folder / "texts" / f"{name}.txt"
    if not text.is_file():
        raise InputError(text, "no such caption file")
    return read_caption_lines(text)


def _kept(frames: int) -> bool:
    return MIN_ROWS <= frames < MAX_ROWS


def read_item(folder: str | Path, name: str) -> Item | None:
    """One whole motion with its whole-motion captions; None where the published loader would drop it (too short or
    long, no whole-motion caption). Sub-clip captions are not read: the corrected evaluation does not cut them out."""
    folder = Path(folder)
    features = _features(folder, name)
    captions = tuple(caption for caption, start, end in _caption_lines(folder, name) if start == end == 0.0)
    if not _kept(len(features)) or not captions:
        return None
    return Item(name, features, captions)


def read_published_items(folder: str | Path, names: list[str]) -> list[Item]:
    """The motions the published text-to-motion loader lists for the split `names`, in its order.

    For each motion of 40 to 199 rows: every sub-clip caption line cut out as its own item (rows `int(start * 20)`
    to `int(end * 20)`, kept at 40 to 199 rows, named `<id>_sub<line>` where the published loader draws a random
    `X_<id>`), then the whole motion with its whole-motion captions when it has any. The list is sorted by length,
    stably, as the loader sorts it; the benchmark resolves an id to the first item whose name contains it, which
    can be a sub-clip or the mirrored `M<id>`. Names without a features file are skipped, as the loader skips them.
    """
    folder = Path(folder)
    items = []
    for name in names:
        if not (folder / "new_joint_vecs" / f"{name}.npy").is_file():
            continue
        features = _features(folder, name)
        if not _kept(len(features)):
            continue
        whole = []
        for number, (caption, start, end) in enumerate(_caption_lines(folder, name), 1):
            if start == end == 0.0:
                whole.append(caption)
                continue
            clip = features[int(start * FPS) : int(end * FPS)]
            if _kept(len(clip)):
                items.append(Item(f"{name}_sub{number}", clip, (caption,)))
        if whole:
            items.append(Item(name, features, tuple(whole)))
    return sorted(items, key=lambda item: len(item.features))


def containing(items: list[Item], benchmark_id: str) -> Item | None:
    """The first item whose name contains `benchmark_id` (the published resolution of a benchmark id)."""
    return next((item for item in items if benchmark_id in item.name), None)
