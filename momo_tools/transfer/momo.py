"""MoMo transfer at the library level: one leader, its followers, one output per follower group.

Guidance follows the published rule: a member that was inverted retraces its inversion only with the conditional,
unguided predictor, so when any member is inverted, inverted members and every output use scale 1 and generated
members the given scale; when nothing is inverted, everyone uses the given scale.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from momo_tools.diffusion.motions import frame_mask, guidance_scales, padded_batch
from momo_tools.model.motion_model import MotionModel
from momo_tools.model.text_encoders import PromptEncoder
from momo_tools.transfer.sampling import OutputSpec, StepCallback, sample_transfer
from momo_tools.transfer.window import TransferWindow


@dataclass(frozen=True)
class Member:
    """A leader or follower: its prompt, length in frames, and noise [T, F] (inverted, or drawn for generation)."""

    prompt: str
    length: int
    noise: Tensor
    inverted: bool = False


def guidance_rule(inverted: Sequence[bool], guidance: float) -> tuple[list[float], float]:
    """(each member's scale, the outputs' scale) for one transfer whose members (leader and followers) are inverted
    or not: an inverted member uses 1, a generated one `guidance`; the outputs use 1 as soon as any member is
    inverted, else `guidance`. The one place the rule lives: the library and `momo transfer` both take it here."""
    return [1.0 if one else guidance for one in inverted], 1.0 if any(inverted) else guidance


@dataclass(frozen=True)
class TransferResult:
    outputs: Tensor          # [O, T, F] normalised; output j is valid for the leader's length
    members: Tensor | None   # [M, T, F] the denoised leader and followers, when asked for
    output_prompts: list[str]
    length: int


def transfer(
    model: MotionModel,
    encoder: PromptEncoder,
    leader: Member,
    followers: Sequence[Member | Sequence[Member]],
    guidance: float = 2.5,
    window: TransferWindow | None = None,
    keep_members: bool = False,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
) -> TransferResult:
    """One output per entry of `followers`; an entry that is a sequence is one output following several motions."""
    groups = [list(f) if isinstance(f, Sequence) else [f] for f in followers]
    members = [leader] + [m for group in groups for m in group]
    frames = max(m.length for m in members)
    device = leader.noise.device
    noise = padded_batch([m.noise for m in members], frames).to(device)
    mask = frame_mask([m.length for m in members], frames, device)
    text = encoder.encode([m.prompt for m in members]).to(device, noise.dtype)
    member_rule, output_rule = guidance_rule([m.inverted for m in members], guidance)
    member_scales = guidance_scales(model, member_rule, len(members))
    output_scales = guidance_scales(model, output_rule, len(groups))
    outputs, row = [], 1
    for group in groups:
        outputs.append(OutputSpec(leader=0, followers=tuple(range(row, row + len(group)))))
        row += len(group)
    window = window or TransferWindow.default(len(model.denoiser.layers), model.schedule.steps)
    result = sample_transfer(model.denoiser, model.schedule, noise, mask, text, member_scales, outputs,
                             output_scales, window, keep_members=keep_members, on_step=on_step, dtype=dtype)
    return TransferResult(
        outputs=result[len(members):] if keep_members else result,
        members=result[: len(members)] if keep_members else None,
        output_prompts=[group[0].prompt for group in groups],
        length=leader.length,
    )

