"""The MDM / MoMo denoiser: a transformer over [leading token; motion frames] that estimates the clean motion x0.

Reads top to bottom: sinusoidal positions, the timestep embedding, the two layer kinds (post-norm, exact GELU), and
the model. Tensors are batch first: motions are [B, T, F] (F = 263 HumanML3D features, normalised), frame masks
[B, T] with True for a real frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from momo_tools.model.attention import Attention, AttentionProcessor, BlockMixing, Routing
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.dropout import Dropout
from momo_tools.model.text_features import TextFeatures


def sinusoidal_positions(length: int, width: int) -> Tensor:
    """Table [length, width]: even channels sin(p * 10000^(-2i/width)), odd channels cos of the same (interleaved)."""
    position = torch.arange(length, dtype=torch.float32)[:, None]
    frequency = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(10000.0) / width))
    table = torch.zeros(length, width)
    table[:, 0::2] = torch.sin(position * frequency)
    table[:, 1::2] = torch.cos(position * frequency)
    return table


class FeedForward(nn.Module):
    def __init__(self, width: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.linear1 = nn.Linear(width, hidden)
        self.linear2 = nn.Linear(hidden, width)
        self.dropout = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        return self.linear2(self.dropout(F.gelu(self.linear1(x))))


class EncoderLayer(nn.Module):
    """x = norm1(x + SA(x)); x = norm2(x + FF(x))."""

    def __init__(self, config: DenoiserConfig) -> None:
        super().__init__()
        d = config.width
        self.self_attn = Attention(d, config.heads, config.dropout)
        self.feed_forward = FeedForward(d, config.ff_size, config.dropout)
        self.norm1, self.norm2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.dropout1, self.dropout2 = Dropout(config.dropout), Dropout(config.dropout)

    def forward(
        self,
        x: Tensor,
        padding: Tensor | None,
        memory: Tensor | None,
        memory_padding: Tensor | None,
        processor: AttentionProcessor | None,
    ) -> Tensor:
        routing = _routing(self.self_attn, x, padding, processor)
        x = self.norm1(x + self.dropout1(self.self_attn(x, padding, processor)))
        return self.norm2(x + self.dropout2(_routed(routing, "feed-forward", self.feed_forward(x))))


class DecoderLayer(nn.Module):
    """x = norm1(x + SA(x)); x = norm2(x + CA(x, memory)); x = norm3(x + FF(x))."""

    def __init__(self, config: DenoiserConfig) -> None:
        super().__init__()
        d = config.width
        self.self_attn = Attention(d, config.heads, config.dropout)
        self.cross_attn = Attention(d, config.heads, config.dropout)
        self.feed_forward = FeedForward(d, config.ff_size, config.dropout)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.dropout1, self.dropout2, self.dropout3 = (Dropout(config.dropout) for _ in range(3))

    def forward(
        self,
        x: Tensor,
        padding: Tensor | None,
        memory: Tensor | None,
        memory_padding: Tensor | None,
        processor: AttentionProcessor | None,
    ) -> Tensor:
        routing = _routing(self.self_attn, x, padding, processor)
        x = self.norm1(x + self.dropout1(self.self_attn(x, padding, processor)))
        if memory is not None:
            attended = self.cross_attn.attend_memory(x, memory, memory_padding)
            x = self.norm2(x + self.dropout2(_routed(routing, "cross-attention", attended)))
        return self.norm3(x + self.dropout3(_routed(routing, "feed-forward", self.feed_forward(x))))


def _routing(
    attn: Attention, x: Tensor, padding: Tensor | None, processor: AttentionProcessor | None
) -> Routing | None:
    """Where a layer mixes blocks beyond self-attention (`BlockMixing`), how its outputs draw on their followers'
    frames, from the layer's input as its self-attention sees it."""
    return processor.routing(attn, x, padding) if isinstance(processor, BlockMixing) else None


def _routed(routing: Routing | None, block: str, result: Tensor) -> Tensor:
    return result if routing is None else routing.route(block, result)


class Denoiser(nn.Module):
    positions: Tensor  # buffers, registered in __init__
    signal: Tensor
    noise_level: Tensor

    def __init__(self, config: DenoiserConfig, alphas_cumprod: Sequence[float] | np.ndarray | None = None) -> None:
        """`alphas_cumprod` (the noise schedule's alpha_bar_t) is needed when the network predicts v."""
        super().__init__()
        self.config = config
        if config.prediction == "v":
            if alphas_cumprod is None:
                raise ValueError("a v-prediction denoiser needs the noise schedule (alphas_cumprod)")
            alpha_bar = torch.as_tensor(np.asarray(alphas_cumprod, dtype=np.float32))
            self.register_buffer("signal", alpha_bar.sqrt(), persistent=False)
            self.register_buffer("noise_level", (1 - alpha_bar).sqrt(), persistent=False)
        d = config.width
        self.input_proj = nn.Linear(config.n_features, d)
        self.register_buffer("positions", sinusoidal_positions(config.max_positions, d), persistent=False)
        self.time_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        uses_tokens = config.has_cross_attention and "cond" in config.memory and config.token_dim is not None
        uses_sentence = "cond" in config.leading or ("cond" in config.memory and not uses_tokens)
        self.token_proj = nn.Linear(config.token_dim, d) if uses_tokens and config.token_dim else None
        self.sentence_proj = nn.Linear(config.sentence_dim, d) if uses_sentence and config.sentence_dim else None
        layer = DecoderLayer if config.arch == "decoder" else EncoderLayer
        self.layers = nn.ModuleList(layer(config) for _ in range(config.layers))
        self.input_dropout = Dropout(config.dropout)
        self.output_proj = nn.Linear(d, config.n_features)

    def forward(
        self,
        x: Tensor,
        timesteps: Tensor,
        text: TextFeatures,
        frame_mask: Tensor,
        self_attention: Sequence[AttentionProcessor | None] | None = None,
    ) -> Tensor:
        """Estimate x0 from x_t [B, T, F] at `timesteps` [B].

        `self_attention[i]` is the processor for layer i's self-attention (None = plain), e.g. MoMo's mixed attention
        inside a transfer window.
        """
        batch, frames, _ = x.shape
        if frames + self.config.has_leading_token > self.config.max_positions:
            raise ValueError(f"{frames} frames exceed this model's {self.config.max_positions} positions")
        time = self.time_mlp(self.positions[timesteps])
        h = self.input_proj(x)
        padding = ~frame_mask
        leading = self._leading_token(time, text)
        if leading is not None:
            h = torch.cat([leading[:, None], h], dim=1)
            padding = torch.cat([padding.new_zeros(batch, 1), padding], dim=1)
        h = self.input_dropout(h + self.positions[: h.shape[1]])
        key_padding = padding if self.config.mask_frames else None
        memory, memory_padding = self._memory(time, text)
        for index, layer in enumerate(self.layers):
            processor = self_attention[index] if self_attention is not None else None
            h = layer(h, key_padding, memory, memory_padding, processor)
        if leading is not None:
            h = h[:, 1:]
        output = self._output_in_float32(h)
        if self.config.prediction == "x0":
            return output
        return self.signal[timesteps, None, None] * x - self.noise_level[timesteps, None, None] * output

    def _output_in_float32(self, h: Tensor) -> Tensor:
        """The output projection outside autocast (a no-op in float32): rounded to bf16, every frame's x0 would carry
        its own rounding error, which the jitter figures pick up (+4.5 % on generated motions, measured with
        benchmarks/bf16_figures.py); float32 here halves bf16's error for a layer of about 1 % of the work."""
        with torch.autocast(h.device.type, enabled=False):
            return self.output_proj(h.float())

    def _leading_token(self, time: Tensor, text: TextFeatures) -> Tensor | None:
        mode = self.config.leading
        if mode == "none":
            return None
        if mode == "t":
            return time
        assert self.sentence_proj is not None and text.sentence is not None  # the config asks for a sentence
        sentence = self.sentence_proj(text.sentence)
        return sentence + time if mode == "tcond" else sentence

    def _memory(self, time: Tensor, text: TextFeatures) -> tuple[Tensor | None, Tensor | None]:
        mode = self.config.memory
        if not self.config.has_cross_attention:
            return None, None
        if mode == "t":
            return time[:, None], None
        if self.token_proj is not None:
            assert text.tokens is not None and text.token_mask is not None  # the config asks for tokens
            memory, padding = self.token_proj(text.tokens), ~text.token_mask
        else:
            assert self.sentence_proj is not None and text.sentence is not None
            memory, padding = self.sentence_proj(text.sentence)[:, None], None
        return (memory + time[:, None] if mode == "tcond" else memory), padding
