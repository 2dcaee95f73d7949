"""The T2M evaluator's word vectors (HumanML3D's GloVe subset `our_vab`): `<prefix>_data.npy` with the words and their
rows, read without running a pickle.

The published files are `our_vab_data.npy` (float32 [V, 300]), `our_vab_words.pkl` (a list of str) and
`our_vab_idx.pkl` (a dict str -> row). Words and rows are taken from `_words.npy` / `_idx.json` copies when they exist,
else from the pickles through an unpickler that admits nothing but built-in lists, dicts, strings and integers.
"""

from __future__ import annotations

import io
import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.arrays import load_npy

PREFIX = "our_vab"


@dataclass(frozen=True)
class WordVectors:
    vectors: np.ndarray  # [V, D] float32
    rows: dict[str, int]  # word -> row of `vectors`

    def __contains__(self, word: str) -> bool:
        return word in self.rows

    def __getitem__(self, word: str) -> np.ndarray:
        return self.vectors[self.rows[word]]


class _PlainUnpickler(pickle.Unpickler):
    """Built-in containers and scalars only: a pickle that names any class or function is refused."""

    def find_class(self, module: str, name: str):
        raise pickle.UnpicklingError(f"refused to load {module}.{name}: a word list holds only strings and integers")


def _plain_pickle(path: Path):
    try:
        return _PlainUnpickler(io.BytesIO(path.read_bytes())).load()
    except (pickle.UnpicklingError, EOFError, ValueError, OSError) as error:
        raise InputError(path, f"not a plain pickled word list ({error})") from None


def _rows(folder: Path, prefix: str) -> dict[str, int]:
    if (folder / f"{prefix}_idx.json").is_file():
        try:
            rows = json.loads((folder / f"{prefix}_idx.json").read_text())
        except ValueError as error:
            raise InputError(folder / f"{prefix}_idx.json", f"not valid JSON ({error})") from None
    elif (folder / f"{prefix}_idx.pkl").is_file():
        rows = _plain_pickle(folder / f"{prefix}_idx.pkl")
    else:
        raise InputError(folder, f"no {prefix}_idx.json or {prefix}_idx.pkl (the word -> row index)")
    if not isinstance(rows, dict) or not all(isinstance(k, str) and isinstance(v, int) for k, v in rows.items()):
        raise InputError(folder, f"{prefix}_idx must map words to row numbers")
    return rows


def load_word_vectors(folder: str | Path, prefix: str = PREFIX) -> WordVectors:
    """The vectors and word index of a GloVe folder as the evaluation reads it (always through the index)."""
    folder = Path(folder)
    data = folder / f"{prefix}_data.npy"
    if not data.is_file():
        raise InputError(folder, f"no {data.name}: give the folder of HumanML3D's word vectors (glove/)")
    vectors = load_npy(data).astype(np.float32, copy=False)
    rows = _rows(folder, prefix)
    if vectors.ndim != 2 or any(not 0 <= row < len(vectors) for row in rows.values()):
        raise InputError(data, f"vectors of shape {vectors.shape} do not fit the word index")
    for needed in ("sos", "eos", "unk"):
        if needed not in rows:
            raise InputError(folder, f"the vocabulary has no {needed!r} row, which every caption needs")
    return WordVectors(vectors, rows)
