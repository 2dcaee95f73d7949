"""The MoMo sampling loop: DDIM over members and outputs, the outputs mixing attention inside the window.

A batch holds M members (rows 0..M-1, each from its own noise: generated or inverted) and one output per
`OutputRows`, appended after them. An output starts from its leader's noise with its leader's frame mask, and inside
the window takes queries from its leader and keys/values from its followers. Members are only denoised while an
output still needs them, unless `keep_members` asks for their results.

Rows longer than the model's training crops are denoised as overlapping windows (`diffusion/windows.py`): an output
window takes its queries from the same frames of its leader and its keys and values from every window of its
followers, as a short output takes them from its followers' every frame.

An `Imposition` overwrites chosen channels of the outputs' x0 at every step (their leader's root motion) and may
rewrite more of it (feet planted on that path), so that the network generates the rest of each output to fit.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import Predictor, StepCallback, ddim_sample
from momo_tools.diffusion.predictors import every_row, guided, imposing, mixing, rows_from
from momo_tools.diffusion.windows import WindowPlan
from momo_tools.model.attention import AttentionProcessor, BlockMixing, KeyDropout, MixedAttention
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.schedule import NoiseSchedule
from momo_tools.model.text_features import TextFeatures
from momo_tools.transfer.attention_record import AttentionRecord, AttentionRecorder
from momo_tools.transfer.mixing_window import MixingWindow


@dataclass(frozen=True)
class OutputRows:
    """The rows of one output: the member row that leads it and the member rows that it follows;
    `nearest_neighbour`: each of its queries takes the single best-matching follower value
    (`MixedAttention.nearest_neighbour`, the latent nearest-neighbour baseline)."""

    leader: int
    followers: tuple[int, ...]
    nearest_neighbour: bool = False
    weights: tuple[float, ...] = ()  # a blend: one weight per follower row (`MixedAttention.weights`); (): all 1


@dataclass(frozen=True)
class Imposition:
    """Channels (`channels`, a [F] bool mask) of each output's x0 set at every step: output j's to `values[j]`
    ([T, F], normalised) where given, else to its leader's x0 of the same step (the leader is then denoised
    throughout). Then output j's x0 is rewritten (its feet planted) at every step, the last included (left to
    themselves, the network's last few steps slide the feet again): by `plants[j](x0)` where its stances are known
    beforehand, or by `leader_plants[j](x0, its leader's x0)` where they are its leader's as denoised (a leader
    without a file, which is then denoised throughout too). `late_channels` are set as `channels` are, but only at
    the timesteps below `late_below` (body parts: the network shapes the whole body freely first)."""

    channels: Tensor
    values: dict[int, Tensor]
    plants: dict[int, Callable[[Tensor], Tensor]] = field(default_factory=dict)
    leader_plants: dict[int, Callable[[Tensor, Tensor], Tensor]] = field(default_factory=dict)
    late_channels: Tensor | None = None  # further channels set only at the timesteps below `late_below`
    late_below: int = 0

    def predictor(self, predict: Predictor, outputs: Sequence[OutputRows], members: int) -> Predictor:
        predict = self._imposing(predict, outputs, members, self.channels)
        if self.late_channels is not None:
            late = self._imposing(predict, outputs, members, self.late_channels)
            predict = _below(self.late_below, late, predict)
        if not self.plants and not self.leader_plants:
            return predict

        def planted(x: Tensor, t: int) -> Tensor:
            x0 = predict(x, t)
            for j, output in enumerate(outputs):
                if j in self.plants:
                    x0[members + j] = self.plants[j](x0[members + j])
                elif j in self.leader_plants:
                    x0[members + j] = self.leader_plants[j](x0[members + j], x0[output.leader])
            return x0

        return planted

    def follows_leader_rows(self, outputs: int) -> bool:
        """Whether some output takes its channels or its planting from its leader's row (which must then be
        denoised throughout)."""
        channels = self.channels if self.late_channels is None else self.channels | self.late_channels
        return (bool(channels.any()) and len(self.values) < outputs) or bool(self.leader_plants)

    def _imposing(self, predict: Predictor, outputs: Sequence[OutputRows], members: int, channels: Tensor) -> Predictor:
        if not channels.any():
            return predict
        given = sorted(self.values)
        if given:
            predict = imposing(
                predict,
                torch.tensor([members + j for j in given]),
                channels,
                torch.stack([self.values[j] for j in given]),
            )
        led = [j for j in range(len(outputs)) if j not in self.values]
        if led:
            predict = imposing(
                predict,
                torch.tensor([members + j for j in led]),
                channels,
                sources=torch.tensor([outputs[j].leader for j in led]),
            )
        return predict


def _below(timestep: int, late: Predictor, early: Predictor) -> Predictor:
    """`late` at the timesteps below `timestep`, `early` at the others."""
    return lambda x, t: late(x, t) if t < timestep else early(x, t)


def with_outputs(noise: Tensor, frame_mask: Tensor, outputs: Sequence[OutputRows]) -> tuple[Tensor, Tensor]:
    """The members' noise and frame mask [M, ...] with each output's leader's appended: [M + O, ...]."""
    leaders = torch.tensor([o.leader for o in outputs], dtype=torch.long)
    return (
        torch.cat([noise, noise[leaders.to(noise.device)]]),
        torch.cat([frame_mask, frame_mask[leaders.to(frame_mask.device)]]),
    )


def mixed_attention(outputs: Sequence[OutputRows], members: int, dropout: KeyDropout | None = None) -> MixedAttention:
    """The attention processor of outputs appended after `members` member rows (`dropout`: one seed per output)."""
    return MixedAttention(
        outs=tuple(members + j for j in range(len(outputs))),
        leaders=tuple(o.leader for o in outputs),
        followers=tuple(tuple(o.followers) for o in outputs),
        nearest_neighbour=tuple(o.nearest_neighbour for o in outputs),
        weights=tuple(o.weights for o in outputs),
        dropout=dropout,
    )


@torch.no_grad()
def sample_transfer(
    denoiser: Denoiser,
    schedule: NoiseSchedule,
    noise: Tensor,
    frame_mask: Tensor,
    text: TextFeatures,
    scales: Tensor,
    outputs: Sequence[OutputRows],
    window: MixingWindow,
    keep_members: bool = True,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
    window_frames: int | None = None,
    imposition: Imposition | None = None,
    dropout: KeyDropout | None = None,
    attention: list[AttentionRecord] | None = None,
) -> Tensor:
    """Denoise members and outputs; returns [M + O, T, F] (members first) or [O, T, F] without `keep_members`.

    `noise` and `frame_mask` are the members'; `text` and `scales` have M + O rows (the outputs' prompts and guidance
    scales after the members'). `dtype` (e.g. torch.bfloat16) runs the network under autocast; the DDIM updates stay
    float32. `on_step(t, x_t, x0)` sees every step of the whole batch. Rows longer than `window_frames` (None: no limit)
    are denoised as overlapping windows of that many frames. `imposition` sets channels of the outputs' x0 at every
    step; `dropout` (one seed per output) has each output ignore its own random part of its followers' frames.
    A list given as `attention` receives one `AttentionRecord` per output: which follower frames it attended.
    """
    members = noise.shape[0]
    x, mask = with_outputs(noise, frame_mask, outputs)
    lengths = [int(n) for n in mask.sum(dim=1)]
    plan = WindowPlan.of(lengths, x.shape[1], window_frames or x.shape[1])
    if plan.is_identity:
        processor, kept = mixed_attention(outputs, members, dropout), torch.arange(members, len(x))
    else:
        processor, kept = windowed_attention(plan, outputs, members, dropout)
        text, mask, scales = text.rows(plan.owner), plan.frame_mask(x.device), scales[list(plan.owner)]
    recorder = None
    if attention is not None:
        followers = [o.followers for o in outputs]
        recorder = AttentionRecorder(processor, plan, members, followers, lengths, sorted(window.layers))
    layer_processor: AttentionProcessor = recorder or processor
    if window.blocks:
        layer_processor = BlockMixing(layer_processor, processor, window.blocks)
    predict = mixing(
        guided(denoiser, text, mask, scales, dtype),
        layer_processor,
        window.layers,
        window.timesteps,
        len(denoiser.layers),
    )
    if keep_members or (imposition is not None and imposition.follows_leader_rows(len(outputs))):
        rows = every_row(predict)
    else:
        last = window.last_mixing_timestep
        rows = rows_from(predict, kept, schedule.trained_step_count if last is None else last)
    whole = rows if plan.is_identity else plan.around(rows)
    if imposition is not None:
        whole = imposition.predictor(whole, outputs, members)
    result = ddim_sample(whole, x, schedule, on_step)
    if attention is not None and recorder is not None:
        steps = [schedule.timestep(step) for step in reversed(range(schedule.step_count))]
        attention += recorder.records([t for t in steps if t in window.timesteps])
    return result if keep_members else result[members:]


def windowed_attention(
    plan: WindowPlan,
    outputs: Sequence[OutputRows],
    members: int,
    dropout: KeyDropout | None = None,
) -> tuple[MixedAttention, Tensor]:
    """The mixed attention of window rows (each output window led by its leader's window of the same frames and
    following every window of its followers; with `dropout`, under its output's seed) and the output windows'
    indices."""
    outs, leaders, followers, nearest, weights, seeds = [], [], [], [], [], []
    for j, output in enumerate(outputs):
        following = tuple(w for row in output.followers for w in plan.windows_of(row))
        weighing = tuple(weight for row, weight in zip(output.followers, output.weights) for _ in plan.windows_of(row))
        for out_window, leader_window in zip(plan.windows_of(members + j), plan.windows_of(output.leader)):
            outs.append(out_window)
            leaders.append(leader_window)
            followers.append(following)
            nearest.append(output.nearest_neighbour)
            weights.append(weighing)
            seeds.append(dropout.seeds[j] if dropout is not None else 0)
    windowed = None if dropout is None else replace(dropout, seeds=tuple(seeds))
    attention = MixedAttention(tuple(outs), tuple(leaders), tuple(followers), tuple(nearest), tuple(weights), windowed)
    return attention, torch.tensor(outs)
