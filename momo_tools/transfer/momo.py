"""MoMo transfer: members (leaders and followers) and outputs denoised together, the outputs mixing attention.

A `TransferBatch` holds members, each once, and outputs: an output starts from its leader's noise, has its leader's
length, and inside the transfer window takes its queries from its leader and its keys and values from its followers.
`sample` denoises a batch; `transfer` is the one-leader case. The library and `momo transfer` both plan through
`TransferBatch`, so guidance and batching are the same in both.

Guidance follows the published rule: a member that was inverted retraces its inversion only with the conditional,
unguided predictor, so when any member of a transfer is inverted, its inverted members and its outputs use scale 1
and its generated members the given scale; when nothing is inverted, everyone uses the given scale.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import StepCallback
from momo_tools.diffusion.motions import frame_mask, guidance_scales, padded_batch
from momo_tools.model.attention import KeyDropout
from momo_tools.model.motion_model import MotionModel
from momo_tools.model.text_encoders import PromptEncoder
from momo_tools.transfer.attention_record import AttentionRecord
from momo_tools.transfer.mixing_window import MixingWindow
from momo_tools.transfer.sampling import Imposition, OutputRows, sample_transfer


@dataclass(frozen=True)
class Member:
    """A leader or follower: its prompt, length in frames, and noise [T, F] (inverted, or drawn for generation)."""

    prompt: str
    length: int
    noise: Tensor
    inverted: bool = False


@dataclass(frozen=True)
class PlannedOutput:
    """One output: the member rows it uses (its leader, its followers, its attention), its prompt and guidance
    scale."""

    rows: OutputRows
    prompt: str
    guidance: float


def guidance_rule(inverted: Sequence[bool], guidance: float) -> tuple[list[float], float]:
    """(each member's scale, the outputs' scale) for one transfer whose members (leader and followers) are inverted
    or not: an inverted member uses 1, a generated one `guidance`; the outputs use 1 as soon as any member is
    inverted, else `guidance`."""
    return [1.0 if one else guidance for one in inverted], 1.0 if any(inverted) else guidance


@dataclass
class TransferBatch:
    """The members and outputs of one or more transfers that are denoised together."""

    guidance: float = 2.5
    members: list[Member] = field(default_factory=list)
    outputs: list[PlannedOutput] = field(default_factory=list)

    def add_member(self, member: Member) -> int:
        """The member's row."""
        self.members.append(member)
        return len(self.members) - 1

    def add_transfer(
        self,
        leader: int,
        groups: Sequence[Sequence[int]],
        prompts: Sequence[str | None] | None = None,
        nearest_neighbour: bool = False,
        weights: Sequence[Sequence[float]] | None = None,
    ) -> list[int]:
        """One output per follower group of one leader (rows from `add_member`); its prompt is the given one or its
        first follower's, its guidance the rule's over this transfer's members; `nearest_neighbour` and `weights`
        (per group, one per row; None: unweighted) as in `OutputRows`. Returns the outputs' indices."""
        inverted = [self.members[row].inverted for row in [leader, *(row for group in groups for row in group)]]
        _, scale = guidance_rule(inverted, self.guidance)
        prompts = prompts or [None] * len(groups)
        weighing = weights or [()] * len(groups)
        start = len(self.outputs)
        for group, prompt, group_weights in zip(groups, prompts, weighing, strict=True):
            rows = OutputRows(leader, tuple(group), nearest_neighbour, tuple(group_weights))
            self.outputs.append(PlannedOutput(rows, prompt or self.members[group[0]].prompt, scale))
        return list(range(start, len(self.outputs)))

    @property
    def rows(self) -> int:
        """Rows the network sees per pass (members and outputs, before guidance doubles some)."""
        return len(self.members) + len(self.outputs)


def sample(
    model: MotionModel,
    encoder: PromptEncoder,
    batch: TransferBatch,
    window: MixingWindow | None = None,
    keep_members: bool = False,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
    imposition: Imposition | None = None,
    dropout: KeyDropout | None = None,
    attention: list[AttentionRecord] | None = None,
) -> Tensor:
    """Denoise a batch: normalised [M + O, T, F] (members first) with `keep_members`, else the outputs [O, T, F].

    T is the longest member; output j is valid for its leader's length. Members longer than the model's training
    crops are denoised as overlapping windows (`diffusion/windows.py`). `on_step(t, x_t, x0)` sees each step of the
    whole [M + O] batch (without `keep_members`, member rows below the window are placeholders). `dtype` (e.g.
    torch.bfloat16) runs the network under autocast; `device` defaults to the noise's. `imposition` sets
    channels of the outputs' x0 at every step (each output's values over its leader's frames, padded here);
    `dropout` (one seed per output) makes each output one take of several; a list given as `attention` receives
    one `AttentionRecord` per output (the follower frames it attended, `transfer/attention_record.py`).
    """
    members = batch.members
    device = device or members[0].noise.device
    frames = max(m.length for m in members)
    noise = padded_batch([m.noise for m in members], frames).to(device)
    mask = frame_mask([m.length for m in members], frames, device)
    text = encoder.encode([m.prompt for m in members] + [o.prompt for o in batch.outputs]).to(device, noise.dtype)
    member_scales, _ = guidance_rule([m.inverted for m in members], batch.guidance)
    scales = guidance_scales(model, member_scales + [o.guidance for o in batch.outputs], batch.rows)
    window = window or MixingWindow.of_model(model)
    if imposition is not None:
        imposition = replace(
            imposition,
            values={j: padded_batch([v], frames)[0].to(device, noise.dtype) for j, v in imposition.values.items()},
        )
    return sample_transfer(
        model.denoiser,
        model.schedule,
        noise,
        mask,
        text,
        scales,
        [o.rows for o in batch.outputs],
        window,
        keep_members=keep_members,
        on_step=on_step,
        dtype=dtype,
        window_frames=model.training_frames,
        imposition=imposition,
        dropout=dropout,
        attention=attention,
    )


@dataclass(frozen=True)
class TransferResult:
    outputs: Tensor  # [O, T, F] normalised; output j is valid for the leader's length
    members: Tensor | None  # [M, T, F] the denoised leader and followers, when asked for
    output_prompts: list[str]
    length: int


def transfer(
    model: MotionModel,
    encoder: PromptEncoder,
    leader: Member,
    followers: Sequence[Member | Sequence[Member]],
    guidance: float = 2.5,
    window: MixingWindow | None = None,
    keep_members: bool = False,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
) -> TransferResult:
    """One output per entry of `followers`; an entry that is a sequence is one output following several motions."""
    groups = [list(f) if isinstance(f, Sequence) else [f] for f in followers]
    batch = TransferBatch(guidance)
    leader_row = batch.add_member(leader)
    batch.add_transfer(leader_row, [[batch.add_member(m) for m in group] for group in groups])
    result = sample(model, encoder, batch, window, keep_members, on_step, dtype)
    members = len(batch.members)
    return TransferResult(
        outputs=result[members:] if keep_members else result,
        members=result[:members] if keep_members else None,
        output_prompts=[o.prompt for o in batch.outputs],
        length=leader.length,
    )
