"""Multi-head attention whose self-attention is computed by a swappable processor.

The module holds only the weights (packed `[W_q; W_k; W_v]` as the published checkpoints store them) and the core
`attend(query_in, key_in, value_in, key_padding)`. A processor decides *which* rows feed the queries, keys and values:
`PlainAttention` (each sample attends to itself), `MixedAttention` (MoMo: an output's queries come from its leader,
its keys and values from its followers) and `CapturingAttention` (runs any other processor and records the Q, K, V
and attention maps it computes). Every processor weighs values through `Attention.weigh`, the one place attention
weights are computed. The caller passes a processor per call, so nothing is patched and no module state changes
during a transfer. `BlockMixing` carries the mixing beyond self-attention: a layer given one routes its followers'
cross-attention or feed-forward results to the outputs along the mixed self-attention's maps (`Routing`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from momo_tools.model.dropout import dropped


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
        out = F.linear(
            inputs, self.in_proj_weight[which * d : (which + 1) * d], self.in_proj_bias[which * d : (which + 1) * d]
        )
        batch, length, _ = out.shape
        return out.view(batch, length, self.heads, d // self.heads).transpose(1, 2)

    def project_all(self, inputs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Queries, keys and values of the same `inputs` [B, S, D] in one product with the packed weights (one large
        matrix product runs faster than three small ones), each [B, H, S, D/H]."""
        out = F.linear(inputs, self.in_proj_weight, self.in_proj_bias)
        batch, length, _ = out.shape
        q, k, v = out.view(batch, length, 3, self.heads, self.width // self.heads).unbind(2)
        return q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2)

    def merge(self, heads: Tensor) -> Tensor:
        """[B, H, S, D/H] -> output projection of [B, S, D]."""
        batch, _, length, _ = heads.shape
        return self.out_proj(heads.transpose(1, 2).reshape(batch, length, self.width))

    def weigh(self, q: Tensor, k: Tensor, v: Tensor, allowed: Tensor | None) -> Tensor:
        """softmax(q k^T / sqrt(d) + bias) v per head: `allowed` (broadcast to [B, H, S_q, S_k]; None: all keys)
        is True for the keys attended, or a float bias added to the scores (-inf for a key not attended).
        Training with dropout computes the maps explicitly (as the fused kernels then do) to drop them with the
        faster `dropped`."""
        if not (self.training and self.dropout > 0):
            return F.scaled_dot_product_attention(q, k, v, attn_mask=allowed)
        return dropped(attention_maps(q, k, allowed), self.dropout) @ v

    def attend(self, query_in: Tensor, key_in: Tensor, value_in: Tensor, key_padding: Tensor | None) -> Tensor:
        """Scaled dot-product attention; `key_padding` [B, S_k] is True where a key must be ignored."""
        if query_in is key_in is value_in:
            q, k, v = self.project_all(query_in)
        else:
            q, k, v = self.project(query_in, 0), self.project(key_in, 1), self.project(value_in, 2)
        allowed = None if key_padding is None else ~key_padding[:, None, None, :]
        return self.merge(self.weigh(q, k, v, allowed))

    def attend_memory(self, x: Tensor, memory: Tensor, memory_padding: Tensor | None) -> Tensor:
        """Cross-attention of `x` [B, S, D] to `memory` [B, L, D].

        A row whose memory tokens are all the same vector (the zeroed text of an unconditional guidance pass) gets
        that token's value for every query, without scores: its attention weights sum to one over equal values.
        """
        uniform = (memory == memory[:, :1]).all(dim=2).all(dim=1)
        if memory_padding is not None:
            uniform &= ~memory_padding[:, 0]
        if not bool(uniform.any()):
            return self.attend(x, memory, memory, memory_padding)
        d = self.width
        value = self.out_proj(F.linear(memory[uniform, 0], self.in_proj_weight[2 * d :], self.in_proj_bias[2 * d :]))
        if bool(uniform.all()):
            return value[:, None].expand(x.shape)
        rest = ~uniform
        padding = None if memory_padding is None else memory_padding[rest]
        attended = self.attend(x[rest], memory[rest], memory[rest], padding)
        result = attended.new_empty(x.shape)
        result[uniform] = value[:, None].expand(-1, x.shape[1], -1).to(result.dtype)
        result[rest] = attended
        return result

    def forward(self, x: Tensor, key_padding: Tensor | None, processor: AttentionProcessor | None = None) -> Tensor:
        """Self-attention of `x` [B, S, D] through `processor` (plain when None)."""
        return (processor or PLAIN)(self, x, key_padding)


def attention_maps(q: Tensor, k: Tensor, allowed: Tensor | None) -> Tensor:
    """softmax(q k^T / sqrt(d)) over the keys `allowed` (a bool mask, or a float bias as `Attention.weigh` takes)."""
    scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    return (scores if allowed is None else _restricted(scores, allowed)).softmax(dim=-1)


def _restricted(scores: Tensor, allowed: Tensor) -> Tensor:
    """Scores with the keys not `allowed` at -inf (a bool mask), or with the float bias `allowed` added."""
    return scores.masked_fill(~allowed, float("-inf")) if allowed.dtype == torch.bool else scores + allowed


class AttentionProcessor(Protocol):
    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor: ...


class PlainAttention:
    """Every sample attends to its own tokens."""

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        return attn.attend(x, x, x, key_padding)


PLAIN = PlainAttention()


@dataclass(frozen=True)
class KeyDropout:
    """Output j (of a `MixedAttention`) ignores a random `share` of its followers' frames, drawn in blocks of `block`
    frames from a generator seeded with `seeds[j]` (the leading tokens always stay): a take draws on its own part
    of the follower's motion. The draw depends on the seed and the frame numbers alone, so it is the same at every
    step and layer and whatever else the batch holds."""

    share: float
    seeds: tuple[int, ...]
    block: int = 10
    most_blocks: int = 1024  # blocks drawn per follower row, whatever its length, so draws do not shift with it

    def mask(self, followers: Sequence[Sequence[int]], length: int) -> Tensor:
        """[O, longest group x `length`] True where a key is dropped (token 0 of each follower row is its leading
        token, when the model has one: frames count from 1 then, as the keys' positions do)."""
        longest = max(len(group) for group in followers) * length
        mask = torch.zeros(len(followers), longest, dtype=torch.bool)
        blocks = (torch.arange(length) - 1).clamp_min(0) // self.block
        for j, group in enumerate(followers):
            drawn = torch.rand(len(group), self.most_blocks, generator=torch.Generator().manual_seed(self.seeds[j]))
            for n in range(len(group)):
                dropped = drawn[n, blocks] < self.share
                dropped[0] = False  # the leading token (or the first frame) always stays
                mask[j, n * length : (n + 1) * length] = dropped
        return mask


@dataclass(frozen=True)
class MixedAttention:
    """MoMo's mixed self-attention for the rows `outs` of a batch.

    Output `outs[j]` takes its queries from row `leaders[j]`'s layer input and its keys and values from the layer
    inputs of the rows `followers[j]`, concatenated along time with their own padding masks (the leading tokens
    included). Every other row, the leaders and followers themselves included, attends to itself as usual. An output
    whose `nearest_neighbour[j]` is set gives each of its queries the value of its best-matching follower key alone
    (the paper's nearest neighbour in latent space) instead of the softmax mixture; no flags: every output mixes.
    An output with `weights[j]` (one per follower row) blends its followers: the scores of follower n's keys get
    log weights[j][n], so the attention mass each follower draws scales with its weight; no weights: all weigh 1.
    `dropout` makes each output ignore its own random part of its followers' frames (one take of several).
    """

    outs: tuple[int, ...]
    leaders: tuple[int, ...]
    followers: tuple[tuple[int, ...], ...]
    nearest_neighbour: tuple[bool, ...] = ()
    weights: tuple[tuple[float, ...], ...] = ()
    dropout: KeyDropout | None = None

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        batch, length, _ = x.shape
        padding = key_padding if key_padding is not None else x.new_zeros(batch, length, dtype=torch.bool)
        out_set = set(self.outs)
        own = [row for row in range(batch) if row not in out_set]
        position = {row: index for index, row in enumerate(own)}
        own_rows = torch.tensor(own, device=x.device)
        q, k, v = attn.project_all(x[own_rows])
        allowed = ~padding[own_rows][:, None, None, :]
        own_result = attn.merge(attn.weigh(q, k, v, allowed))
        result = own_result.new_empty(x.shape)
        result[own_rows] = own_result
        # The outputs reuse the projections of their leaders' and followers' rows: W_q x_leader, W_k x_f, W_v x_f.
        leaders = torch.tensor([position[row] for row in self.leaders], device=x.device)
        keys, values, key_padding_rows = _concatenate_followers(k, v, padding, self.followers, position)
        allowed = self._allowed(key_padding_rows, length, k.shape[2])
        if allowed.is_floating_point():
            allowed = allowed.to(q.dtype)
        queries = q[leaders]
        if not any(self.nearest_neighbour):
            mixed = attn.weigh(queries, keys, values, allowed)
        else:
            nearest = torch.tensor(self.nearest_neighbour, device=x.device)
            mixed = torch.empty_like(queries)
            if not bool(nearest.all()):
                mixed[~nearest] = attn.weigh(queries[~nearest], keys[~nearest], values[~nearest], allowed[~nearest])
            mixed[nearest] = _nearest_value(queries[nearest], keys[nearest], values[nearest], allowed[nearest])
        result[torch.tensor(self.outs, device=x.device)] = attn.merge(mixed).to(result.dtype)
        return result

    def routing(self, attn: Attention, x: Tensor, key_padding: Tensor | None, blocks: frozenset[str]) -> Routing:
        """How each output's frames draw on its followers' frames in this call (the maps of `__call__`, averaged
        over heads; one-hot for a nearest-neighbour output), for `blocks` to route the followers' rows of other
        blocks' results to the outputs."""
        batch, length, _ = x.shape
        padding = key_padding if key_padding is not None else x.new_zeros(batch, length, dtype=torch.bool)
        every = {row: row for row in range(batch)}
        queries = attn.project(x[torch.tensor(self.leaders, device=x.device)], 0)
        k = attn.project(x, 1)
        keys, _, key_padding_rows = _concatenate_followers(k, k, padding, self.followers, every)
        allowed = self._allowed(key_padding_rows, length, length)
        maps = attention_maps(queries.float(), keys.float(), allowed).mean(dim=1)  # [O, S_q, S_k]
        nearest = torch.tensor(self.nearest_neighbour or [False] * len(self.outs), device=x.device)
        if bool(nearest.any()):
            best = _restricted(queries[nearest].float() @ keys[nearest].float().transpose(-1, -2), allowed[nearest])
            votes = F.one_hot(best.argmax(dim=-1), keys.shape[2]).float().mean(dim=1)  # each head's pick, averaged
            maps[nearest] = votes
        sources, tokens = _follower_tokens(self.followers, length, x.device)
        return Routing(torch.tensor(self.outs, device=x.device), sources, tokens, maps, blocks)

    def _allowed(self, key_padding_rows: Tensor, length: int, row_length: int) -> Tensor:
        """The outputs' key mask [O, 1, 1, S_k] (a float bias where followers are weighed): their followers'
        padding, each take's dropped frames, each blend's log weights."""
        if self.dropout is not None:
            key_padding_rows = key_padding_rows | self.dropout.mask(self.followers, length).to(key_padding_rows.device)
        allowed = ~key_padding_rows[:, None, None, :]
        return _blend_bias(allowed, self.weights, row_length) if any(self.weights) else allowed


@dataclass(frozen=True)
class Routing:
    """Which follower tokens each output token draws on in one mixed layer call: `maps` [O, S_q, S_k] over the
    tokens (`sources`[j, s] the batch row of key s, `tokens`[j, s] its position). `route(block, result)` gives the
    outputs' rows (`outs`) of a block's result the weighted followers' rows of the same result, for the `blocks`
    mixed beyond self-attention ("cross-attention", "feed-forward"), and leaves other blocks as they are."""

    outs: Tensor
    sources: Tensor
    tokens: Tensor
    maps: Tensor
    blocks: frozenset[str]

    def route(self, block: str, result: Tensor) -> Tensor:
        if block not in self.blocks:
            return result
        drawn = self.maps.to(result.dtype) @ result[self.sources, self.tokens]  # [O, S_q, D]
        routed = result.clone()
        routed[self.outs] = drawn
        return routed


@dataclass(frozen=True)
class BlockMixing:
    """A mixing layer's processor when blocks beyond self-attention mix too: the self-attention is `attention`'s
    (the `mixed` one, or a processor wrapping it, e.g. a recorder), and each of `blocks` ("cross-attention",
    "feed-forward") gives an output, in place of its own result, its followers' results of the same block weighed
    as the mixed self-attention weighs their frames (the layer asks `routing`)."""

    attention: AttentionProcessor
    mixed: MixedAttention
    blocks: frozenset[str]

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        return self.attention(attn, x, key_padding)

    def routing(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Routing:
        return self.mixed.routing(attn, x, key_padding, self.blocks)


def _follower_tokens(followers: Sequence[Sequence[int]], length: int, device: torch.device) -> tuple[Tensor, Tensor]:
    """Per output, the batch row and position of each of its followers' tokens, in `_concatenate_followers`' order
    ([O, S_k] each; the padding of shorter groups points at row 0, token 0, whose weight is 0)."""
    longest = max(len(group) for group in followers) * length
    sources = torch.zeros(len(followers), longest, dtype=torch.long)
    tokens = torch.zeros(len(followers), longest, dtype=torch.long)
    for j, group in enumerate(followers):
        for n, row in enumerate(group):
            sources[j, n * length : (n + 1) * length] = row
            tokens[j, n * length : (n + 1) * length] = torch.arange(length)
    return sources.to(device), tokens.to(device)


def _nearest_value(q: Tensor, k: Tensor, v: Tensor, allowed: Tensor) -> Tensor:
    """Per query, the value of the allowed key with the highest score q . k."""
    scores = _restricted(q @ k.transpose(-1, -2), allowed)
    best = scores.argmax(dim=-1, keepdim=True)  # [B, H, S_q, 1]
    return torch.gather(v, 2, best.expand(-1, -1, -1, v.shape[-1]))


def _blend_bias(allowed: Tensor, weights: Sequence[Sequence[float]], length: int) -> Tensor:
    """The attention bias of outputs that blend their followers: log w over each follower row's keys (0 where an
    output gives no weights), -inf over the keys not `allowed` ([O, 1, 1, S_k] either)."""
    bias = torch.zeros(allowed.shape, dtype=torch.float32, device=allowed.device)
    for j, row_weights in enumerate(weights):
        for n, weight in enumerate(row_weights):
            bias[j, ..., n * length : (n + 1) * length] = math.log(weight)
    return bias.masked_fill(~allowed, float("-inf"))


def _concatenate_followers(
    k: Tensor, v: Tensor, padding: Tensor, followers: Sequence[Sequence[int]], position: dict[int, int]
) -> tuple[Tensor, Tensor, Tensor]:
    """Per output, its followers' projected keys and values [H, S, D/H] one after another along time, with their
    padding masks; groups shorter than the longest are padded and masked. `position` maps batch rows to rows of k/v."""
    length = k.shape[2]
    longest = max(len(group) for group in followers) * length
    keys = k.new_zeros(len(followers), k.shape[1], longest, k.shape[3])
    values = torch.zeros_like(keys)
    mask = padding.new_ones(len(followers), longest)
    for j, group in enumerate(followers):
        for n, row in enumerate(group):
            span = slice(n * length, (n + 1) * length)
            keys[j, :, span], values[j, :, span] = k[position[row]], v[position[row]]
            mask[j, span] = padding[row]
    return keys, values, mask


@dataclass
class CapturingAttention:
    """Runs `inner` (any processor) with its attention weights computed explicitly, and records each computation.

    `calls` receives one dict per weighing, in order, with the tensors [B', H, S, D/H] (q, k, v) and
    [B', H, S_q, S_k] (maps) on the CPU, B' being the rows that computation covered (all rows for plain attention;
    the other rows, then the outputs, for mixed attention). The caller keys it (e.g. by step and layer).
    `keep` may turn each dict into what is kept instead (e.g. the maps alone, reduced), so long runs need not hold
    every tensor.
    """

    inner: AttentionProcessor = PLAIN
    calls: list = field(default_factory=list)
    keep: Callable[[dict[str, Tensor]], object] | None = None
    exact: bool = False  # weigh with the module's own kernel (the result byte for byte), the maps computed beside it

    def __call__(self, attn: Attention, x: Tensor, key_padding: Tensor | None) -> Tensor:
        keep = self.keep
        record = self.calls.append if keep is None else lambda call: self.calls.append(keep(call))
        recording = cast(Attention, _Recording(attn, record, self.exact))  # Attention's interface, calls recorded
        return self.inner(recording, x, key_padding)


class _Recording:
    """An `Attention` whose `weigh` computes the maps explicitly and records them; everything else is the module's."""

    def __init__(self, attn: Attention, record: Callable[[dict[str, Tensor]], None], exact: bool) -> None:
        self._attn, self._record, self._exact = attn, record, exact

    def __getattr__(self, name: str):
        return getattr(self._attn, name)

    attend = Attention.attend  # the module's attend, weighing through this object's `weigh`

    def weigh(self, q: Tensor, k: Tensor, v: Tensor, allowed: Tensor | None) -> Tensor:
        maps = attention_maps(q, k, allowed)
        self._record({"q": q.detach().cpu(), "k": k.detach().cpu(), "v": v.detach().cpu(), "maps": maps.detach().cpu()})
        return self._attn.weigh(q, k, v, allowed) if self._exact else maps @ v
