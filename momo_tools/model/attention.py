"""Multi-head attention whose self-attention is computed by a swappable processor.

The module holds only the weights (packed `[W_q; W_k; W_v]` as the published checkpoints store them) and the core
`attend(query_in, key_in, value_in, key_padding)`. A processor decides *which* rows feed the queries, keys and values:
`PlainAttention` (each sample attends to itself), `MixedAttention` (MoMo: an output's queries come from its leader,
its keys and values from its followers) and `CapturingAttention` (records Q, K, V and the attention maps).
The caller passes a processor per call, so nothing is patched and no module state changes during a transfer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class Attention(nn.Module):
    def __init__(self, width: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.width, self.heads, self.dropout = width, heads, dropout
        self.in_proj_weight = nn.Parameter(torch.empty(3 * width, width))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * width))
        self.out_proj = nn.Linear(width, width)
        nn.init.xavier_uniform_(self.in_proj_weight)
        nn.init.zeros_(self.out_proj.bias)

    def project(self, inputs: Tensor, which: int) -> Tensor:
        """Project `inputs` [B, S, D] with W_q (0), W_k (1) or W_v (2) and split heads -> [B, H, S, D/H]."""
        d = self.width
        out = F.linear(inputs, self.in_proj_weight[which * d : (which + 1) * d], self.in_proj_bias[which * d : (which + 1) * d])
        batch, length, _ = out.shape
        return out.view(batch, length, self.heads, d // self.heads).transpose(1, 2)

    def merge(self, heads: Tensor) -> Tensor:
        """[B, H, S, D/H] -> output projection of [B, S, D]."""
        batch, _, length, _ = heads.shape
        return self.out_proj(heads.transpose(1, 2).reshape(batch, length, self.width))

    def attend(self, query_in: Tensor, key_in: Tensor, value_in: Tensor, key_padding: Tensor | None) -> Tensor:
        """Scaled dot-product attention; `key_padding` [B, S_k] is True where a key must be ignored."""
        q, k, v = self.project(query_in, 0), self.project(key_in, 1), self.project(value_in, 2)
        allowed = None if key_padding is None else ~key_padding[:, None, None, :]
        dropout = self.dropout if self.training else 0.0
        return self.merge(F.scaled_dot_product_attention(q, k, v, attn_mask=allowed, dropout_p=dropout))

    def forward(self, x: Tensor, key_padding: Tensor | None, processor: AttentionProcessor | None = None) -> Tensor:
        """Self-attention of `x` [B, S, D] through `processor` (plain when None)."""
        return (processor or PLAIN)(self, x, key_padding)


class AttentionProcessor(Protocol):
    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor: ...


class PlainAttention:
    """Every sample attends to its own tokens."""

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        return attn.attend(x, x, x, key_padding)


PLAIN = PlainAttention()


@dataclass(frozen=True)
class MixedAttention:
    """MoMo's mixed self-attention for the rows `outs` of a batch.

    Output `outs[j]` takes its queries from row `leaders[j]`'s layer input and its keys and values from the layer
    inputs of the rows `followers[j]`, concatenated along time with their own padding masks (the leading tokens
    included). Every other row, the leaders and followers themselves included, attends to itself as usual.
    """

    outs: tuple[int, ...]
    leaders: tuple[int, ...]
    followers: tuple[tuple[int, ...], ...]

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        batch, length, _ = x.shape
        padding = key_padding if key_padding is not None else x.new_zeros(batch, length, dtype=torch.bool)
        out_set = set(self.outs)
        own = [row for row in range(batch) if row not in out_set]
        result = x.new_empty(x.shape)
        if own:
            own_rows = torch.tensor(own, device=x.device)
            result[own_rows] = attn.attend(x[own_rows], x[own_rows], x[own_rows], padding[own_rows])
        keys, key_padding_rows = _concatenate_followers(x, padding, self.followers)
        queries = x[torch.tensor(self.leaders, device=x.device)]
        result[torch.tensor(self.outs, device=x.device)] = attn.attend(queries, keys, keys, key_padding_rows)
        return result


def _concatenate_followers(
    x: Tensor, padding: Tensor, followers: Sequence[Sequence[int]]
) -> tuple[Tensor, Tensor]:
    """Per output, its followers' tokens one after another along time; groups shorter than the longest are padded."""
    longest = max(len(group) for group in followers) * x.shape[1]
    keys = x.new_zeros(len(followers), longest, x.shape[2])
    mask = padding.new_ones(len(followers), longest)
    for j, group in enumerate(followers):
        rows = torch.tensor(group, device=x.device)
        n = len(group) * x.shape[1]
        keys[j, :n] = x[rows].reshape(n, x.shape[2])
        mask[j, :n] = padding[rows].reshape(n)
    return keys, mask


@dataclass
class CapturingAttention:
    """Computes attention explicitly through `inner`'s row choice and records Q, K, V and the attention maps.

    `records` receives one dict per call with tensors [B, H, S, D/H] (q, k, v) and [B, H, S_q, S_k] (maps), on the
    CPU; the caller keys it (e.g. by step and layer). Only the plain and mixed row choices are supported.
    """

    record: dict[str, Tensor] = field(default_factory=dict)
    inner: PlainAttention | MixedAttention = PLAIN

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        batch, length, _ = x.shape
        padding = key_padding if key_padding is not None else x.new_zeros(batch, length, dtype=torch.bool)
        query_in, key_in, key_padding_rows = x, x, padding
        if isinstance(self.inner, MixedAttention):
            keys, mask = _concatenate_followers(x, padding, self.inner.followers)
            longest = max(length, keys.shape[1])
            key_in = _pad_time(x, longest, 0.0)
            key_padding_rows = _pad_time(padding, longest, True)
            outs = torch.tensor(self.inner.outs, device=x.device)
            query_in = x.clone()
            query_in[outs] = x[torch.tensor(self.inner.leaders, device=x.device)]
            key_in[outs] = _pad_time(keys, longest, 0.0)
            key_padding_rows[outs] = _pad_time(mask, longest, True)
        q, k, v = attn.project(query_in, 0), attn.project(key_in, 1), attn.project(key_in, 2)
        scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
        scores = scores.masked_fill(key_padding_rows[:, None, None, :], float("-inf"))
        maps = scores.softmax(dim=-1)
        self.record.update(q=q.detach().cpu(), k=k.detach().cpu(), v=v.detach().cpu(), maps=maps.detach().cpu())
        return attn.merge(maps @ v)


def _pad_time(t: Tensor, length: int, value: float | bool) -> Tensor:
    if t.shape[1] == length:
        return t.clone()
    pad = t.new_full((t.shape[0], length - t.shape[1], *t.shape[2:]), value)
    return torch.cat([t, pad], dim=1)
