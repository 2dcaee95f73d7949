"""The MoMo sampling loop: DDIM over members and outputs, the outputs mixing attention inside the window.

A batch holds M members (rows 0..M-1, each from its own noise: generated or inverted) and one output per
`OutputSpec`, appended after them. An output starts from its leader's noise with its leader's frame mask, and inside
the window takes queries from its leader and keys/values from its followers. Members are only denoised while an
output still needs them, unless `keep_members` asks for their results.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import StepCallback, ddim_sample
from momo_tools.diffusion.predictors import every_row, guided, mixing, rows_from
from momo_tools.model.attention import MixedAttention
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.schedule import NoiseSchedule
from momo_tools.model.text_features import TextFeatures
from momo_tools.transfer.window import TransferWindow


@dataclass(frozen=True)
class OutputSpec:
    """One output: the member row that leads it and the member rows that it follows."""

    leader: int
    followers: tuple[int, ...]


def with_outputs(noise: Tensor, frame_mask: Tensor, outputs: Sequence[OutputSpec]) -> tuple[Tensor, Tensor]:
    """The members' noise and frame mask [M, ...] with each output's leader's appended: [M + O, ...]."""
    leaders = torch.tensor([o.leader for o in outputs], dtype=torch.long)
    return (torch.cat([noise, noise[leaders.to(noise.device)]]),
            torch.cat([frame_mask, frame_mask[leaders.to(frame_mask.device)]]))


def mixed_attention(outputs: Sequence[OutputSpec], members: int, hard: bool = False) -> MixedAttention:
    """The attention processor of outputs appended after `members` member rows."""
    return MixedAttention(
        outs=tuple(members + j for j in range(len(outputs))),
        leaders=tuple(o.leader for o in outputs),
        followers=tuple(tuple(o.followers) for o in outputs),
        hard=hard,
    )


@torch.no_grad()
def sample_transfer(
    denoiser: Denoiser,
    schedule: NoiseSchedule,
    noise: Tensor,
    frame_mask: Tensor,
    text: TextFeatures,
    scales: Tensor,
    outputs: Sequence[OutputSpec],
    window: TransferWindow,
    keep_members: bool = True,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
    hard_attention: bool = False,
) -> Tensor:
    """Denoise members and outputs; returns [M + O, T, F] (members first) or [O, T, F] without `keep_members`.

    `noise` and `frame_mask` are the members'; `text` and `scales` have M + O rows (the outputs' prompts and guidance
    scales after the members'). `dtype` (e.g. torch.bfloat16) runs the network under autocast; the DDIM updates
    stay float32. `on_step(t, x_t, x0)` sees every step of the whole batch. `hard_attention` makes the outputs take
    the single best-matching follower value (`MixedAttention.hard`), the latent nearest-neighbour baseline.
    """
    members = noise.shape[0]
    x, mask = with_outputs(noise, frame_mask, outputs)
    predict = mixing(guided(denoiser, text, mask, scales, dtype), mixed_attention(outputs, members, hard_attention), window.layers,
                     window.steps, len(denoiser.layers))
    if keep_members:
        full = every_row(predict)
    else:
        last = window.last_mixing_step
        full = rows_from(predict, torch.arange(members, len(x)), schedule.steps if last is None else last)
    result = ddim_sample(full, x, schedule, on_step)
    return result if keep_members else result[members:]
