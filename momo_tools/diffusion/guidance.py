"""Classifier-free guidance in one batched network pass.

The conditional rows of every sample and an unconditional row for each sample whose scale is not 1 go through the
network together; a sample with scale 1 needs no unconditional pass (uncond + 1 * (cond - uncond) = cond). The
unconditional rows come after the conditional ones, so row indices of an attention plan (which refer to the
conditional rows) leave them plain: the unconditional half never mixes attention.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from momo_tools.model.attention import AttentionProcessor
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.text_features import TextFeatures, concatenate


def guided_prediction(
    denoiser: Denoiser,
    x_t: Tensor,
    t: int,
    text: TextFeatures,
    frame_mask: Tensor,
    scales: Tensor,
    self_attention: Sequence[AttentionProcessor | None] | None = None,
) -> Tensor:
    """x0 = uncond + s * (cond - uncond) per sample, from one forward pass."""
    batch = x_t.shape[0]
    guided = torch.nonzero(scales != 1.0).flatten()
    timesteps = torch.full((batch + len(guided),), t, dtype=torch.long, device=x_t.device)
    if len(guided) == 0:
        return denoiser(x_t, timesteps, text, frame_mask, self_attention)
    rows = guided.to(x_t.device)
    both_text = concatenate([text, text.rows(guided).unconditional()])
    both = denoiser(
        torch.cat([x_t, x_t[rows]]), timesteps, both_text, torch.cat([frame_mask, frame_mask[rows]]), self_attention
    )
    cond, uncond = both[:batch].float(), both[batch:].float()
    scale = scales[guided].to(x_t.device, torch.float32)[:, None, None]
    result = cond.clone()
    result[rows] = uncond + scale * (cond[rows] - uncond)
    return result
