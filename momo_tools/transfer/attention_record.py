"""Where each output frame's pose comes from: the outputs' mixed attention over their followers' frames, recorded
while a transfer samples (`momo transfer --attention`, `momo view`).

Inside the window an output frame's query (its leader's frame) weighs every follower frame's key; the weights say
which follower frames its pose is drawn from, as the paper's correspondence figure shows. `AttentionRecorder` is a
processor that runs the transfer's `MixedAttention` with its maps computed explicitly and keeps, for each mixed
layer and step, each output's weights over its followers' frames, averaged over the heads and mapped from window
tokens to frames (an output window's query frames to the output's, a follower window's key frames to the
follower's; frames that two windows share are averaged). It keeps per step only the most attended follower frame and
its weight, and per layer the weights averaged over the steps, so a long transfer does not hold every map.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from momo_tools.diffusion.windows import WindowPlan
from momo_tools.io.atomic import write_atomically
from momo_tools.io.noise_cache import content_hash
from momo_tools.model.attention import Attention, CapturingAttention, MixedAttention


@dataclass(frozen=True)
class AttentionRecord:
    """One output's attention over its followers' frames (the followers one after another, `follower_lengths`).

    `frames[l, s, i]` is the follower frame output frame i attends most at mixed layer `layers[l]` and timestep
    `timesteps[s]`, `weight[l, s, i]` the share of its attention that frame draws; `maps[l]` [T, F] is layer l's
    attention averaged over the steps; `most_attended[i]` is the follower frame output frame i attends most over
    every mixed layer and step."""

    layers: tuple[int, ...]
    timesteps: tuple[int, ...]
    follower_lengths: tuple[int, ...]
    frames: np.ndarray  # [L, S, T] int
    weight: np.ndarray  # [L, S, T] float
    maps: np.ndarray  # [L, T, F] float

    @property
    def most_attended(self) -> np.ndarray:
        return self.maps.mean(axis=0).argmax(axis=1)

    def arrays(self) -> dict[str, np.ndarray]:
        """What `momo transfer --attention` writes (`np.savez`)."""
        return {
            "layers": np.array(self.layers),
            "timesteps": np.array(self.timesteps),
            "follower_lengths": np.array(self.follower_lengths),
            "frames": self.frames.astype(np.int32),
            "weight": self.weight.astype(np.float32),
            "maps": self.maps.astype(np.float32),
            "most_attended": self.most_attended.astype(np.int32),
        }


@dataclass
class AttentionRecorder:
    """Runs `inner` and records its outputs' attention, call by call (one call per mixed layer, `layers` in order,
    and step).

    `plan` maps the batch's window rows to its rows and frames; `members` is the number of member rows (output j is
    row members + j); `followers[j]` are output j's follower rows and `lengths` every row's frames."""

    inner: MixedAttention
    plan: WindowPlan
    members: int
    followers: Sequence[Sequence[int]]
    lengths: Sequence[int]
    layers: Sequence[int]
    best: list[tuple[Tensor, Tensor]] = field(default_factory=list)  # per call: the most attended frames, weights
    sums: list[Tensor] = field(default_factory=list)  # per mixed layer: [O, T, F] weights summed over the steps

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        maps: list[Tensor] = []
        result = CapturingAttention(self.inner, maps, lambda call: call["maps"], exact=True)(attn, x, key_padding)
        weights = self._in_frames(maps[-1])  # the outputs' weighing comes last
        values, indices = weights.max(dim=-1)
        self.best.append((indices, values))
        layer = (len(self.best) - 1) % len(self.layers)
        if len(self.sums) <= layer:
            self.sums.append(weights)
        else:
            self.sums[layer] += weights
        return result

    def _in_frames(self, maps: Tensor) -> Tensor:
        """[O_w, H, S, S_k] maps of the output windows -> [O, T, F] weights of each output frame over its followers'
        frames (F: their frames one after another)."""
        maps = maps.float().mean(dim=1)
        lead = (
            maps.shape[1] - self._row_frames
        )  # a leading token (time or text) before the frames, if the model has one
        frames, width = self._shape
        total = torch.zeros(len(self.followers), frames, width)
        count = torch.zeros(len(self.followers), frames, 1)
        for i, (j, first, valid, keys) in enumerate(self._layout):
            for n, (column, key_valid) in enumerate(keys):
                tokens = n * (self._row_frames + lead) + lead
                total[j, first : first + valid, column : column + key_valid] += maps[
                    i, lead : lead + valid, tokens : tokens + key_valid
                ]
            count[j, first : first + valid] += 1
        return total / count.clamp_min(1)

    @cached_property
    def _row_frames(self) -> int:
        """Frames per attention row (a window's, or the whole batch's)."""
        return self.plan.frames if self.plan.is_identity else self.plan.size

    @cached_property
    def _shape(self) -> tuple[int, int]:
        """(the longest output's frames, the most follower frames of an output)."""
        frames = max(self.lengths[self.members + j] for j in range(len(self.followers)))
        return frames, max(sum(self.lengths[row] for row in group) for group in self.followers)

    @cached_property
    def _layout(self) -> list[tuple[int, int, int, list[tuple[int, int]]]]:
        """Per output window (the mixed attention's order): its output, first frame and valid frames, and per key
        window its first column among the output's follower frames and its valid frames; the same at every call."""
        layout = []
        for window, key_windows in zip(self.inner.outs, self.inner.followers):
            j = self.plan.owner[window] - self.members
            offsets = _offsets(self.followers[j], self.lengths)
            keys = [
                (offsets[self.plan.owner[key]] + self.plan.start[key], self.plan.length[key]) for key in key_windows
            ]
            layout.append((j, self.plan.start[window], self.plan.length[window], keys))
        return layout

    def records(self, timesteps: Sequence[int]) -> list[AttentionRecord]:
        """One record per output, the calls labelled by `layers` within each of `timesteps` (the mixed timesteps in
        sampling order)."""
        if len(self.best) != len(self.layers) * len(timesteps):
            raise RuntimeError(f"{len(self.best)} attention calls recorded for {len(self.layers)} x {len(timesteps)}")
        shape = (len(timesteps), len(self.layers), *self.best[0][0].shape)  # [S, L, O, T]
        indices = torch.stack([i for i, _ in self.best]).view(shape).permute(2, 1, 0, 3)  # [O, L, S, T]
        values = torch.stack([v for _, v in self.best]).view(shape).permute(2, 1, 0, 3)
        mean = torch.stack(self.sums, dim=1) / len(timesteps)  # [O, L, T, F]
        records = []
        for j, group in enumerate(self.followers):
            length = self.lengths[self.members + j]
            width = sum(self.lengths[row] for row in group)
            records.append(
                AttentionRecord(
                    tuple(self.layers),
                    tuple(timesteps),
                    tuple(self.lengths[row] for row in group),
                    indices[j, :, :, :length].numpy(),
                    values[j, :, :, :length].numpy(),
                    mean[j, :, :length, :width].numpy(),
                )
            )
        return records


def features_hash(features: np.ndarray) -> str:
    """The hash an attention file holds of the float32 features it explains (a file left beside an output that was
    made again without it no longer matches)."""
    return content_hash(np.ascontiguousarray(features, dtype=np.float32).tobytes())


def save_attention(path: Path, record: AttentionRecord, features: np.ndarray) -> None:
    """`record` as `<out>.attention.npz` (written whole or not at all), with the hash of the output's `features`."""
    arrays = record.arrays() | {"features_hash": np.array(features_hash(features))}
    write_atomically(path, lambda tmp: np.savez(tmp, allow_pickle=False, **arrays), ".npz")


def read_attention(path: Path, features: np.ndarray) -> AttentionRecord | None:
    """The attention record at `path` if it explains these `features` (None: no file, or one of other features)."""
    if not path.is_file():
        return None
    with np.load(path) as data:
        if str(data["features_hash"]) != features_hash(features):
            return None
        return AttentionRecord(
            tuple(int(n) for n in data["layers"]),
            tuple(int(n) for n in data["timesteps"]),
            tuple(int(n) for n in data["follower_lengths"]),
            data["frames"],
            data["weight"],
            data["maps"],
        )


def _offsets(group: Sequence[int], lengths: Sequence[int]) -> dict[int, int]:
    """Each follower row's first column in its output's frames of all its followers."""
    offsets, column = {}, 0
    for row in group:
        offsets[row] = column
        column += lengths[row]
    return offsets
