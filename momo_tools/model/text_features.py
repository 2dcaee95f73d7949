"""Text conditioning as the denoiser consumes it: token features, their mask, and a sentence feature."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class TextFeatures:
    """A batch of encoded prompts.

    `tokens` [B, L, D_tok] with `token_mask` [B, L] (True = a real token) feed cross-attention; `sentence` [B, D_sent]
    feeds the leading token. Either part may be None when the model does not use it.
    """

    tokens: Tensor | None
    token_mask: Tensor | None
    sentence: Tensor | None

    @property
    def batch(self) -> int:
        part = self.tokens if self.tokens is not None else self.sentence
        return 0 if part is None else part.shape[0]

    def unconditional(self) -> TextFeatures:
        """The classifier-free-guidance null condition: features zeroed, the token mask kept."""
        return TextFeatures(
            None if self.tokens is None else torch.zeros_like(self.tokens),
            self.token_mask,
            None if self.sentence is None else torch.zeros_like(self.sentence),
        )

    def rows(self, index: Tensor | Sequence[int]) -> TextFeatures:
        index = torch.as_tensor(index, dtype=torch.long)
        return TextFeatures(*(None if part is None else part[index.to(part.device)] for part in self._parts()))

    def to(self, device: torch.device | str, dtype: torch.dtype | None = None) -> TextFeatures:
        def move(part: Tensor | None) -> Tensor | None:
            if part is None:
                return None
            return part.to(device) if part.dtype == torch.bool or dtype is None else part.to(device, dtype)

        return TextFeatures(*(move(part) for part in self._parts()))

    def _parts(self) -> tuple[Tensor | None, Tensor | None, Tensor | None]:
        return self.tokens, self.token_mask, self.sentence


def concatenate(batches: Sequence[TextFeatures]) -> TextFeatures:
    """Stack batches along the batch axis, padding token sequences to the longest (padding masked)."""
    first = batches[0]
    tokens = mask = sentence = None
    if first.tokens is not None:
        token_batches = [(b.tokens, b.token_mask) for b in batches if b.tokens is not None and b.token_mask is not None]
        longest = max(t.shape[1] for t, _ in token_batches)
        tokens = torch.cat([_pad_tokens(t, longest, 0.0) for t, _ in token_batches])
        mask = torch.cat([_pad_tokens(m, longest, False) for _, m in token_batches])
    if first.sentence is not None:
        sentence = torch.cat([b.sentence for b in batches if b.sentence is not None])
    return TextFeatures(tokens, mask, sentence)


def _pad_tokens(t: Tensor, length: int, value: float | bool) -> Tensor:
    if t.shape[1] == length:
        return t
    return torch.cat([t, t.new_full((t.shape[0], length - t.shape[1], *t.shape[2:]), value)], dim=1)
