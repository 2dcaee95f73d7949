"""A HumanML3D-layout folder as the evaluation reads it: `<split>.txt` (one id per line), `new_joint_vecs/<id>.npy`
(features, not normalised) and `texts/<id>.txt` (`caption#word/POS word/POS ...#start#end` lines)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.arrays import load_npy
from momo_tools.motion.features import FEATURE_DIM

# The published text-to-motion loader keeps motions of 40 to 199 rows.
MIN_ROWS, MAX_ROWS = 40, 200


@dataclass(frozen=True)
class Caption:
    text: str
    tokens: tuple[str, ...]  # `word/POS`


@dataclass(frozen=True)
class Item:
    name: str
    features: np.ndarray          # [T, 263] float32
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


def read_caption_lines(path: Path) -> tuple[Caption, ...]:
    """The whole-motion captions of a HumanML3D text file (lines with a start or end time describe a sub-clip, which
    the corrected evaluation does not cut out)."""
    captions = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split("#")
        if len(parts) < 2 or not parts[0].strip():
            raise InputError(path, f"line {number}: not 'caption#word/POS ...#start#end'")
        start, end = (float(p) if p.strip() else 0.0 for p in (parts[2:4] + ["", ""])[:2])
        if start == 0.0 and end == 0.0:
            captions.append(Caption(parts[0].strip(), tuple(parts[1].split())))
    return tuple(captions)


def read_item(folder: str | Path, name: str) -> Item | None:
    """One motion with its captions; None where the published loader would drop it (too short or long, no whole-motion
    caption)."""
    folder = Path(folder)
    features = load_npy(folder / "new_joint_vecs" / f"{name}.npy")
    if features.ndim != 2 or features.shape[1] != FEATURE_DIM or not np.isfinite(features).all():
        raise InputError(folder / "new_joint_vecs" / f"{name}.npy", f"shape {features.shape}, or NaN/inf: not "
                                                                     f"finite (T, {FEATURE_DIM}) features")
    text = folder / "texts" / f"{name}.txt"
    if not text.is_file():
        raise InputError(text, "no such caption file")
    captions = read_caption_lines(text)
    if not (MIN_ROWS <= len(features) < MAX_ROWS) or not captions:
        return None
    return Item(name, features.astype(np.float32), captions)
