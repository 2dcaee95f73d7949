"""Motions longer than the model was trained on, denoised as overlapping windows blended at every step.

A model trained on crops of at most N frames has seen positions 0..N-1 only; asked for a longer motion it loses the
thread (an 8.9 s walk through a 6 s model stands still). So a row longer than N is cut into windows of N frames that
overlap by about half, the network predicts x0 for every window as a row of its own, and the predictions are
averaged back onto the row with weights that ramp across each overlap (MultiDiffusion, Bar-Tal et al. 2023, for
DDIM's x0). DDIM's update is linear in x0, so blending x0 is blending the steps: the windows agree where they
overlap from the first step on, and no seam forms. Rows no longer than N stay one window of their own, unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import Predictor


def window_starts(length: int, size: int, overlap: int) -> list[int]:
    """First frames of the fewest windows of `size` frames that cover `length` frames, neighbours sharing at least
    `overlap` frames, spread evenly (the first at 0, the last ending at `length`)."""
    if length <= size:
        return [0]
    count = 1 + math.ceil((length - size) / (size - overlap))
    return [round(k * (length - size) / (count - 1)) for k in range(count)]


def window_edges(length: int, size: int, overlap: int | None = None) -> list[int]:
    """The frames inside a motion of `length` frames where one of its windows starts or ends (none when it is one
    window), where a seam would show."""
    overlap = size // 2 if overlap is None else overlap
    starts = window_starts(length, size, overlap)
    return sorted({s for s in starts if s > 0} | {s + size for s in starts if s + size < length})


def _ramp_weights(start: int, size: int, previous_end: int | None, next_start: int | None) -> Tensor:
    """A window's blending weights: 1 inside, ramping linearly towards the window's edge across each overlap."""
    weights = torch.ones(size)
    frames = torch.arange(size, dtype=torch.float32)
    if previous_end is not None:  # overlap with the previous window: frames start .. previous_end
        shared = previous_end - start
        weights = torch.minimum(weights, (frames + 1) / (shared + 1))
    if next_start is not None:  # overlap with the next window: frames next_start .. start + size
        shared = start + size - next_start
        weights = torch.minimum(weights, (size - frames) / (shared + 1))
    return weights


@dataclass(frozen=True)
class WindowPlan:
    """How the rows of a batch [B, T, F] become window rows [W, size, F] and back.

    `owner[w]` is window w's batch row, `start[w]` its first frame there, `length[w]` its valid frames (a row no
    longer than `size` is one window of its own length). Windows are ordered by row, then by start.
    """

    rows: int
    frames: int
    size: int
    owner: tuple[int, ...]
    start: tuple[int, ...]
    length: tuple[int, ...]
    weights: Tensor  # [W, size]: blending weight of each window frame (0 past its length)

    @classmethod
    def of(cls, lengths: Sequence[int], frames: int, size: int, overlap: int | None = None) -> WindowPlan:
        """Windows of at most `size` frames for rows of `lengths` in a batch of `frames` frames; neighbouring
        windows share at least `overlap` frames (default: half a window)."""
        overlap = size // 2 if overlap is None else overlap
        if not 0 <= overlap < size:
            raise ValueError(f"window overlap {overlap} must be at least 0 and less than the window ({size} frames)")
        owner, start, length, weights = [], [], [], []
        for row, row_length in enumerate(lengths):
            starts = window_starts(row_length, size, overlap)
            for k, first in enumerate(starts):
                valid = min(size, row_length - first)
                ramp = _ramp_weights(
                    first, size, starts[k - 1] + size if k else None, starts[k + 1] if k + 1 < len(starts) else None
                )
                ramp[valid:] = 0
                owner.append(row)
                start.append(first)
                length.append(valid)
                weights.append(ramp)
        return cls(
            len(lengths),
            frames,
            min(size, frames),
            tuple(owner),
            tuple(start),
            tuple(length),
            torch.stack(weights)[:, : min(size, frames)],
        )

    @property
    def is_identity(self) -> bool:
        """Every row is one window: windowing would change nothing."""
        return len(self.owner) == self.rows

    def windows_of(self, row: int) -> list[int]:
        """The window rows of batch row `row`, in order."""
        return [w for w, owner in enumerate(self.owner) if owner == row]

    def frame_mask(self, device: torch.device | str = "cpu") -> Tensor:
        """[W, size] True for each window's valid frames."""
        return torch.arange(self.size, device=device)[None] < torch.tensor(self.length, device=device)[:, None]

    def split(self, x: Tensor) -> Tensor:
        """[B, T, F] -> [W, size, F] (frames past a window's length are zero)."""
        windows = x.new_zeros(len(self.owner), self.size, x.shape[2])
        for w, (row, first, valid) in enumerate(zip(self.owner, self.start, self.length)):
            windows[w, :valid] = x[row, first : first + valid]
        return windows

    def merge(self, windows: Tensor) -> Tensor:
        """[W, size, F] -> [B, T, F]: each frame the weighted mean of the windows that hold it (zero past a row)."""
        total = windows.new_zeros(self.rows, self.frames, windows.shape[2])
        weight = windows.new_zeros(self.rows, self.frames, 1)
        weights = self.weights.to(windows.device, windows.dtype)
        for w, (row, first, valid) in enumerate(zip(self.owner, self.start, self.length)):
            total[row, first : first + valid] += weights[w, :valid, None] * windows[w, :valid]
            weight[row, first : first + valid] += weights[w, :valid, None]
        return total / weight.clamp_min(1e-12)

    def around(self, predict: Predictor) -> Predictor:
        """A predictor of the batch made of `predict`, a predictor of the window rows."""

        def blended(x: Tensor, t: int) -> Tensor:
            return self.merge(predict(self.split(x), t))

        return blended
