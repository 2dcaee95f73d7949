"""Noise schedules as the published MDM/MoMo code computes them: float64 tables, used as float32."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass(frozen=True)
class NoiseSchedule:
    """The cumulative signal level alpha_bar_t for t = 0 .. steps-1 (float64).

    A respaced schedule (`respaced`) walks a subset of a trained schedule's levels: step i is the network's timestep
    `timesteps[i]`, which is what the network sees and what mixing windows are written in."""

    alphas_cumprod: np.ndarray
    name: str
    timesteps: tuple[int, ...] | None = None  # the trained timestep of each step; None: step i is timestep i

    @property
    def step_count(self) -> int:
        """How many DDIM steps sampling takes with this schedule (a count; a step's timestep is `timestep`)."""
        return len(self.alphas_cumprod)

    @property
    def trained_step_count(self) -> int:
        """The number of timesteps of the schedule the network was trained with (mixing windows count these)."""
        return self.timesteps[-1] + 1 if self.timesteps else self.step_count

    def timestep(self, step: int) -> int:
        """The network's timestep at step `step`."""
        return self.timesteps[step] if self.timesteps else step

    def respaced(self, steps: int) -> NoiseSchedule:
        """`steps` of this schedule's levels, evenly spaced from the cleanest to the noisiest (both kept), for DDIM
        with fewer network passes; the schedule itself when `steps` is all of them."""
        if self.timesteps is not None:
            raise ValueError("a respaced schedule is respaced from the trained one")
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 2 <= steps <= self.step_count:
            raise ValueError(f"sampling steps must be a whole number from 2 to {self.step_count}, not {steps!r}")
        if steps == self.step_count:
            return self
        chosen = np.round(np.linspace(0, self.step_count - 1, steps)).astype(int)
        return NoiseSchedule(self.alphas_cumprod[chosen], self.name, tuple(int(t) for t in chosen))

    def alpha_bar(self, t: int) -> float:
        """alpha_bar_t; alpha_bar_{-1} = 1 (the clean motion) and alpha_bar_{steps} = 0 (pure noise)."""
        if t < 0:
            return 1.0
        if t >= self.step_count:
            return 0.0
        return float(self.alphas_cumprod[t])

    def coefficient(self, value: float, like: Tensor) -> Tensor:
        """A schedule number as a float32 tensor, as the published code casts its tables."""
        return torch.tensor(np.float32(value), dtype=torch.float32, device=like.device)


def cosine_schedule(steps: int, max_beta: float = 0.999) -> NoiseSchedule:
    """alpha_bar(s) = cos^2((s + 0.008) / 1.008 * pi / 2), betas clipped at `max_beta` (Nichol & Dhariwal 2021)."""

    def level(s: float) -> float:
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = np.array([min(1 - level((i + 1) / steps) / level(i / steps), max_beta) for i in range(steps)])
    return NoiseSchedule(np.cumprod(1.0 - betas), "cosine")


def linear_schedule(steps: int) -> NoiseSchedule:
    """DDPM's linear betas, scaled so that any step count spans the same noise range as 1000 steps."""
    scale = 1000 / steps
    betas = np.linspace(scale * 0.0001, scale * 0.02, steps, dtype=np.float64)
    return NoiseSchedule(np.cumprod(1.0 - betas), "linear")


MAX_STEPS = 10_000  # the published models use 100 (MoMo) and 1000 (MDM)


def make_schedule(name: str, steps: int) -> NoiseSchedule:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 1 <= steps <= MAX_STEPS:
        raise ValueError(f"diffusion steps must be a whole number from 1 to {MAX_STEPS}, not {steps!r}")
    if name == "cosine":
        return cosine_schedule(steps)
    if name == "linear":
        return linear_schedule(steps)
    raise ValueError(f"unknown noise schedule {name!r} (cosine or linear)")
