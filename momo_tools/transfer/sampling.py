"""The MoMo sampling loop: members (leaders, followers) and outputs denoised together, outputs mixing attention.

A batch holds M members (rows 0..M-1, each from its own noise: generated or inverted) and one output per
`OutputSpec`, appended after them. An output starts from its leader's noise, has its leader's length and its first
follower's prompt, and inside the window takes queries from its leader and keys/values from its followers.
Members are only denoised while an output still needs them, unless `keep_members` asks for their results.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import ddim_step
from momo_tools.diffusion.guidance import guided_prediction
from momo_tools.diffusion.schedule import NoiseSchedule
from momo_tools.model.attention import MixedAttention
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.text_features import TextFeatures, concatenate
from momo_tools.transfer.window import TransferWindow

StepCallback = Callable[[int, Tensor, Tensor, Tensor], None]


@dataclass(frozen=True)
class OutputSpec:
    """One output: the member row that leads it and the member rows that it follows."""

    leader: int
    followers: tuple[int, ...]


@torch.no_grad()
def sample_transfer(
    denoiser: Denoiser,
    schedule: NoiseSchedule,
    noise: Tensor,
    frame_mask: Tensor,
    text: TextFeatures,
    member_scales: Tensor,
    outputs: Sequence[OutputSpec],
    output_scales: Tensor,
    window: TransferWindow,
    keep_members: bool = True,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
    published_schedule: bool = False,
    output_text: TextFeatures | None = None,
) -> Tensor:
    """Denoise members and outputs; returns [M + O, T, F] (members first) or [O, T, F] without `keep_members`.

    `on_step(t, rows, x_t, x0)` sees each step's active rows (indices into the [M + O] batch), their inputs and
    their guided x0 predictions. `dtype` (e.g. torch.bfloat16) runs the network under autocast; the DDIM updates
    stay float32. `published_schedule` runs every member through every step with two sequential guidance passes,
    as the published code does (for speed comparisons; the outputs agree up to float rounding). `output_text`
    replaces the outputs' prompts (default: each output's first follower's).
    """
    keep_members = keep_members or published_schedule
    members = noise.shape[0]
    leaders = torch.tensor([o.leader for o in outputs], dtype=torch.long)
    first_followers = torch.tensor([o.followers[0] for o in outputs], dtype=torch.long)
    x = torch.cat([noise, noise[leaders.to(noise.device)]])
    mask = torch.cat([frame_mask, frame_mask[leaders.to(frame_mask.device)]])
    all_text = concatenate([text, text.rows(first_followers) if output_text is None else output_text])
    scales = torch.cat([member_scales.to(torch.float32), output_scales.to(torch.float32)])
    everyone = torch.arange(members + len(outputs))
    outputs_only = torch.arange(members, members + len(outputs))
    mixing_rows = _mixing_rows(outputs, members)
    for t in reversed(range(schedule.steps)):
        members_needed = keep_members or (window.last_mixing_step is not None and t >= window.last_mixing_step)
        rows = everyone if members_needed else outputs_only
        device_rows = rows.to(x.device)
        processors = None
        if t in window.steps and members_needed:
            mixed = mixing_rows
            processors = [mixed if layer in window.layers else None for layer in range(len(denoiser.layers))]
        x_t = x[device_rows]
        with torch.autocast(x.device.type, dtype=dtype or torch.bfloat16, enabled=dtype is not None):
            x0 = guided_prediction(denoiser, x_t, t, all_text.rows(rows), mask[device_rows], scales[rows], processors,
                                   batched=not published_schedule)
        x0 = x0.to(x.dtype)
        if on_step is not None:
            on_step(t, rows, x_t, x0)
        x[device_rows] = ddim_step(schedule, x_t, x0, t)
    return x if keep_members else x[members:]


def _mixing_rows(outputs: Sequence[OutputSpec], members: int) -> MixedAttention:
    return MixedAttention(
        outs=tuple(members + j for j in range(len(outputs))),
        leaders=tuple(o.leader for o in outputs),
        followers=tuple(tuple(o.followers) for o in outputs),
    )
