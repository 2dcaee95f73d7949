"""Deterministic DDIM (eta = 0): sampling from noise to motion and inversion from motion to noise.

A predictor maps (x_t, t) to the model's x0 estimate, t being the network's timestep (on a respaced schedule, the
trained timestep of the step: `NoiseSchedule.timestep`); everything else is the closed-form DDIM update. The numbers
follow the published code: schedule values as float32, square roots taken in float32. Inversion runs t = 0 .. S-1 with
alpha_bar_S = 0, so its last step returns the implied noise, which sampling then uses as x_{S-1}.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from momo_tools.model.schedule import NoiseSchedule

Predictor = Callable[[Tensor, int], Tensor]
StepCallback = Callable[[int, Tensor, Tensor], None]


def implied_noise(schedule: NoiseSchedule, x_t: Tensor, x0: Tensor, t: int) -> Tensor:
    """The noise eps for which x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) eps."""
    alpha_bar = schedule.alpha_bar(t)
    recip = schedule.coefficient((1.0 / alpha_bar) ** 0.5, x_t)
    recip_minus_one = schedule.coefficient((1.0 / alpha_bar - 1.0) ** 0.5, x_t)
    return (recip * x_t - x0) / recip_minus_one


def noised(x0: Tensor, noise: Tensor, alpha_bar: Tensor) -> Tensor:
    """sqrt(alpha_bar) x0 + sqrt(1 - alpha_bar) noise, for one level (a 0-d tensor) or one per row ([B])."""
    level = alpha_bar.reshape(alpha_bar.shape + (1,) * (x0.dim() - alpha_bar.dim()))
    return x0 * torch.sqrt(level) + torch.sqrt(1 - level) * noise


def move_to_level(schedule: NoiseSchedule, x0: Tensor, noise: Tensor, t: int) -> Tensor:
    """x0 noised to level t, with t = -1 meaning the clean motion."""
    return noised(x0, noise, schedule.coefficient(schedule.alpha_bar(t), x0))


def ddim_step(schedule: NoiseSchedule, x_t: Tensor, x0: Tensor, t: int) -> Tensor:
    """x_t -> x_{t-1} given the x0 prediction at t (at t = 0 the result is x0)."""
    return move_to_level(schedule, x0, implied_noise(schedule, x_t, x0, t), t - 1)


def ddim_reverse_step(schedule: NoiseSchedule, x_t: Tensor, x0: Tensor, t: int) -> Tensor:
    """x_t -> x_{t+1} given the x0 prediction at t (at the last t the result is the implied noise)."""
    return move_to_level(schedule, x0, implied_noise(schedule, x_t, x0, t), t + 1)


@torch.no_grad()
def ddim_sample(
    predict: Predictor, noise: Tensor, schedule: NoiseSchedule, on_step: StepCallback | None = None
) -> Tensor:
    """Denoise from x_{S-1} = `noise` down to x0; `on_step(t, x_t, x0_prediction)` sees every step."""
    x = noise
    for step in reversed(range(schedule.step_count)):
        t = schedule.timestep(step)
        x0 = predict(x, t)
        if on_step is not None:
            on_step(t, x, x0)
        x = ddim_step(schedule, x, x0, step)
    return x


@torch.no_grad()
def ddim_invert(predict: Predictor, x0: Tensor, schedule: NoiseSchedule, on_step: StepCallback | None = None) -> Tensor:
    """Run DDIM backwards from the clean motion to its noise; `on_step(t, x_t, x0_prediction)` sees every step."""
    x = x0
    for step in range(schedule.step_count):
        t = schedule.timestep(step)
        prediction = predict(x, t)
        if on_step is not None:
            on_step(t, x, prediction)
        x = ddim_reverse_step(schedule, x, prediction, step)
    return x
