"""The mixing window: which layers mix attention, at which diffusion timesteps (not to be confused with the frame
windows of long motions, `diffusion/windows.py`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from momo_tools.model.motion_model import MotionModel

from momo_tools.errors import MomoError

PUBLISHED_STRENGTH = 0.75  # the strength whose window is the published one
BLOCKS = ("cross-attention", "feed-forward")  # the blocks a window may mix beyond self-attention


@dataclass(frozen=True)
class MixingWindow:
    """0-based layer indices and timesteps (t counts down from steps-1 to 0) at which outputs mix attention, and the
    blocks of those layers that mix beyond self-attention (`model/attention.py:BlockMixing`; none: MoMo's own)."""

    layers: frozenset[int]
    timesteps: frozenset[int]
    blocks: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        unknown = sorted(set(self.blocks) - set(BLOCKS))
        if unknown:
            raise MomoError(
                f"cannot mix {', '.join(unknown)}: the blocks beyond self-attention are {', '.join(BLOCKS)}"
            )

    @classmethod
    def default(cls, n_layers: int, n_steps: int) -> MixingWindow:
        """The published defaults: every layer but the first, timesteps 10 .. n_steps-10 (10..90 of 100)."""
        return cls.from_ranges(n_layers, n_steps, first_layer=1, last_layer=-1, first_step=10, last_step=-10)

    @classmethod
    def of_model(cls, model: MotionModel) -> MixingWindow:
        """The published defaults for `model`: its layers, the timesteps it was trained with."""
        return cls.default(len(model.denoiser.layers), model.schedule.trained_step_count)

    @classmethod
    def from_ranges(
        cls, n_layers: int, n_steps: int, first_layer: int, last_layer: int, first_step: int, last_step: int
    ) -> MixingWindow:
        """Inclusive ranges; a negative end counts from the end (-1 = the last layer, -10 = steps-10)."""
        layer_end = last_layer if last_layer >= 0 else n_layers + last_layer
        step_end = last_step if last_step >= 0 else n_steps + last_step
        if not (0 <= first_layer <= layer_end < n_layers):
            raise MomoError(f"layers {first_layer}..{last_layer} do not fit a model with {n_layers} layers")
        if not (0 <= first_step <= step_end < n_steps):
            raise MomoError(f"timesteps {first_step}..{last_step} do not fit a {n_steps}-step diffusion")
        return cls(frozenset(range(first_layer, layer_end + 1)), frozenset(range(first_step, step_end + 1)))

    @classmethod
    def of_strength(cls, n_layers: int, n_steps: int, strength: float) -> MixingWindow:
        """One dial over the window (`momo transfer --strength`): 0 mixes nothing (the leader re-denoised), 0.75 is
        the published window, 1 mixes every layer at every timestep.

        Up to 0.75 the mixed timesteps grow from the published upper end (n_steps-10) down to the published lower
        end (10): the last, refining steps mix last, as they weigh most on the follower's poses and on the feet
        (measured on tuning pairs, README "Steering"). Beyond 0.75 the window widens to the first layer and to
        the first and last timesteps, for the most style the model can give at some cost in foot contact."""
        if not (0 <= strength <= 1):  # NaN fails too
            raise MomoError(f"strength {strength} must be between 0 and 1")
        if strength == 0:
            return cls(frozenset(), frozenset())
        margin = round(0.1 * n_steps)  # the published 10 of 100 at either end
        top, bottom = n_steps - margin, margin
        if strength <= PUBLISHED_STRENGTH:
            low = top - round((top - bottom) * strength / PUBLISHED_STRENGTH)
            return cls.from_ranges(n_layers, n_steps, min(1, n_layers - 1), -1, low, top)
        beyond = (strength - PUBLISHED_STRENGTH) / (1 - PUBLISHED_STRENGTH)
        first_layer = 0 if beyond >= 0.5 else min(1, n_layers - 1)
        low, high = bottom - round(bottom * beyond), top + round((n_steps - 1 - top) * beyond)
        return cls.from_ranges(n_layers, n_steps, first_layer, -1, low, high)

    @property
    def last_mixing_timestep(self) -> int | None:
        """The lowest mixing timestep: sampling reaches it last, and no member pass below it affects an output."""
        return min(self.timesteps) if self.timesteps else None
