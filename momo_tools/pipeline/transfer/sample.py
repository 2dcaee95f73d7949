"""Stage 3, sample: a planned batch denoised, its outputs mixing attention inside the window; with `plant`, each
output's x0 takes its leader's path and has its feet planted at every step; with `parts`, its x0 takes the
leader's channels outside those parts at the last steps (motion inpainting)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import torch

from momo_tools.errors import SettingError
from momo_tools.model.attention import KeyDropout
from momo_tools.model.motion_model import MotionModel
from momo_tools.motion.body_parts import leader_channels
from momo_tools.motion.features import CONTACTS
from momo_tools.motion.foot_lock import ankle_strides
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.planting import plant_feet
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.plan import PlannedBatch
from momo_tools.pipeline.transfer.resolve import Members
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings
from momo_tools.pipeline.transfer.steering import Steering, parts_held_below
from momo_tools.progress import progress
from momo_tools.transfer.attention_record import AttentionRecord
from momo_tools.transfer.direction import direction_channels
from momo_tools.transfer.momo import sample
from momo_tools.transfer.sampling import Imposition


def keeps_members(planned: PlannedBatch, members: Members, settings: TransferSettings) -> bool:
    """Whether the denoised members are kept: for root copy, the GIF and the page (a cache or prompt member is shown
    as denoised), their own files, and a foot lock by the contacts of a leader without a file."""
    method, files = settings.method, settings.files
    return (
        method.direction != "none"
        or files.gif
        or files.html
        or files.members
        or (method.lock_by == "leader" and any(members[t.job.leader].features is None for t in planned.targets))
    )


def sample_batch(
    runtime: Runtime,
    planned: PlannedBatch,
    members: Members,
    settings: TransferSettings,
    name: str,
) -> tuple[np.ndarray, list[AttentionRecord] | None]:
    """Denoised features [M + O, T, 263] of the batch, members first (member rows are zeros past the window unless
    `keeps_members`), and with `files.attention` each output's attention record."""
    batch = planned.batch
    keep = keeps_members(planned, members, settings)
    steering = planned.targets[0].job.steering  # a batch's jobs are steered alike (`plan.batches`)
    imposition = _imposition(runtime, planned, members, settings.method, steering)
    dropout = (
        KeyDropout(steering.variation, tuple(target.job.steering.take_seed for target in planned.targets))
        if steering.variation
        else None
    )
    attention: list[AttentionRecord] | None = [] if settings.files.attention else None
    model = transfer_model(runtime, settings.method)
    with progress(f"transferring {len(batch.outputs)} output(s), {name}", model.schedule.step_count) as advance:
        result = sample(
            model,
            runtime.encoder,
            batch,
            steering.window_of(runtime.model, settings.method.window),
            keep_members=keep,
            on_step=lambda t, x, x0: advance(),
            dtype=runtime.dtype,
            device=runtime.device,
            imposition=imposition,
            dropout=dropout,
            attention=attention,
        )
    features = runtime.model.normaliser.denormalise(result.float()).cpu().numpy()
    if not keep:
        features = np.concatenate([np.zeros((len(batch.members),) + features.shape[1:], features.dtype), features])
    return features, attention


def transfer_model(runtime: Runtime, method: TransferMethod) -> MotionModel:
    """The model as the transfer samples it: at `method.transfer_steps` of its trained steps where given (the
    members having been inverted at the runtime's)."""
    if method.transfer_steps is None:
        return runtime.model
    if runtime.model.schedule.timesteps is not None:
        raise SettingError(
            "transfer_steps", method.transfer_steps, "needs the model at every trained step (no --sampling-steps)"
        )
    try:
        return replace(runtime.model, schedule=runtime.model.schedule.respaced(method.transfer_steps))
    except ValueError as error:
        raise SettingError("transfer_steps", method.transfer_steps, str(error)) from None


def stances_of(leader: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A leader's contact labels and its ankles' strides: the stances a planted output holds, and the pace of its
    swings between them."""
    return leader[:, CONTACTS], ankle_strides(recover_from_ric(leader.astype(np.float64)))


def _imposition(
    runtime: Runtime,
    planned: PlannedBatch,
    members: Members,
    method: TransferMethod,
    steering: Steering,
) -> Imposition | None:
    """With `plant`: the root channels `direction` copies, set in each output's x0 while it is denoised (from the
    leader's file for `path`, else the denoised leader's, as the copy afterwards takes them), and its feet planted
    on that path by the contacts of `lock_by` (the leader's: its file's, else its x0 of the same step; or the
    output's own), the leader's swings setting the pace of the output's. With parts, the leader's channels
    outside them are set too at the last timesteps (`steering.parts_held_below`; from its file, else from its x0 of
    the same step)."""
    if not method.plant and not steering.parts:
        return None
    normaliser = runtime.model.normaliser
    leaders = {target.output: members[target.job.leader] for target in planned.targets}
    channels = direction_channels(method.direction) if method.plant else direction_channels("none")
    late = torch.as_tensor(leader_channels(steering.parts)) & ~channels if steering.parts else None
    below = parts_held_below(runtime.model)
    values = {
        j: normaliser.normalise(torch.as_tensor(leader.features, dtype=torch.float32))
        for j, leader in leaders.items()
        if leader.features is not None and (method.direction == "path" or steering.parts)
    }
    if not method.plant:
        return Imposition(channels, values, late_channels=late, late_below=below)

    def planting(length: int, stances: tuple[np.ndarray, np.ndarray] | None) -> Callable[[torch.Tensor], torch.Tensor]:
        """Output x0 -> planted on `stances` (None: its own contacts, at its own pace)."""

        def plant(x0: torch.Tensor) -> torch.Tensor:
            features = normaliser.denormalise(x0[:length]).cpu().numpy()
            contacts, pace = stances if stances is not None else (features[:, CONTACTS], None)
            planted = x0.clone()
            planted[:length] = normaliser.normalise(torch.as_tensor(plant_feet(features, contacts, pace)).to(x0))
            return planted

        return plant

    def by_denoised_leader(length: int) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """(output x0, leader x0) -> the output planted on its leader's stances as denoised at the same step."""
        return lambda x0, leader_x0: planting(
            length, stances_of(normaliser.denormalise(leader_x0[:length]).cpu().numpy())
        )(x0)

    plants, leader_plants = {}, {}
    for j, leader in leaders.items():
        length = leader.member.length
        if method.lock_by == "own":
            plants[j] = planting(length, None)
        elif leader.features is not None:
            plants[j] = planting(length, stances_of(leader.features))
        else:
            leader_plants[j] = by_denoised_leader(length)
    return Imposition(channels, values, plants, leader_plants, late, below)
