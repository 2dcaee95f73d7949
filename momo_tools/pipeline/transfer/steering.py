"""How one job's outputs are steered: how much of the followers' style (`strength`), one take of several
(`variation` and `take_seed`: each take leaves out its own random share of the followers' frames,
`model/attention.py:KeyDropout`), how the followers of a blend are weighed (`weights`), and which body parts take
the followers' style (`parts`: the rest, the root included, stays the leader's, `motion/body_parts.py`), and which
blocks mix beyond self-attention (`mix`: the followers' cross-attention or feed-forward results routed to the outputs
along the mixed attention, `model/attention.py:BlockMixing`).

Steering belongs to a job, not to a run: a manifest line may give its own, and a job's sidecar records it, so a kept
output is one made with the same steering. The defaults steer nothing: the published window, deterministic DDIM,
one output per follower."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from momo_tools.errors import SettingError
from momo_tools.model.motion_model import MotionModel
from momo_tools.motion.body_parts import part_joints
from momo_tools.transfer.mixing_window import BLOCKS, MixingWindow

MOST_VARIATION = 0.9
# With --parts, the leader's channels outside the parts are held at the last tenth of the timesteps only, and the
# window is strength 1's unless one is given: measured on tuning pairs (README "Steer the transfer"), holding them at
# every step cost the parts a third of their follower pull, and the feet and root the leader holds make strength 1's
# cost in contact moot.
PARTS_HELD_SHARE = 0.1
PARTS_STRENGTH = 1.0
TAKE_VARIATION = 0.5  # the variation of several takes when none is given (measured: README "Steering")


def _fraction(setting: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:  # NaN fails too
        raise SettingError(setting, value, "must be a number from 0 to 1")


@dataclass(frozen=True)
class Steering:
    strength: float | None = None  # 0..1 over the mixing window (`MixingWindow.of_strength`); None: the run's window
    variation: float = 0.0  # the share of follower frames a take leaves out (0: none, one answer per pair)
    take_seed: int = 0  # the seed of a take's fresh noise (only used with variation)
    weights: tuple[float, ...] = ()  # a blend: one weight per follower, all followers mixed into one output
    parts: tuple[str, ...] = ()  # the body parts that take the followers' style (): the whole body
    mix: tuple[str, ...] = ()  # blocks mixed beyond self-attention, in `BLOCKS` order (): self-attention alone

    def __post_init__(self) -> None:
        if self.strength is not None:
            _fraction("strength", self.strength)
        _fraction("variation", self.variation)
        if self.variation > MOST_VARIATION:
            raise SettingError("variation", self.variation, f"must be at most {MOST_VARIATION} (a take needs keys)")
        if isinstance(self.take_seed, bool) or not isinstance(self.take_seed, int) or self.take_seed < 0:
            raise SettingError("seed", self.take_seed, "must be a whole number, 0 or more")
        if not isinstance(self.weights, tuple):
            raise SettingError("follower_weight", self.weights, "must be a tuple of weights")
        for weight in self.weights:
            if (
                isinstance(weight, bool)
                or not isinstance(weight, (int, float))
                or not math.isfinite(weight)
                or weight <= 0
            ):
                raise SettingError("follower_weight", weight, "must be a positive number")
        if not isinstance(self.parts, tuple):
            raise SettingError("parts", self.parts, "must be a tuple of body part names")
        part_joints(self.parts)  # names checked
        if not isinstance(self.mix, tuple) or any(block not in BLOCKS for block in self.mix):
            raise SettingError("mix", self.mix, f"must name blocks among {', '.join(BLOCKS)}")
        if list(self.mix) != sorted(set(self.mix), key=BLOCKS.index):
            raise SettingError("mix", self.mix, f"must name each block once, in the order {', '.join(BLOCKS)}")

    @property
    def blends(self) -> bool:
        """Whether the job's followers make one output together."""
        return bool(self.weights)

    def shares(self) -> tuple[float, ...]:
        """The blend's weights normalised to sum to 1."""
        total = sum(self.weights)
        return tuple(weight / total for weight in self.weights)

    def window_of(self, model: MotionModel, run_window: MixingWindow | None) -> MixingWindow:
        """The mixing window of this job's outputs: its strength's, else the run's, else `PARTS_STRENGTH`'s for parts
        (else the published one), mixing the blocks of `mix` too."""
        strength = self.strength
        if strength is None and run_window is None and self.parts:
            strength = PARTS_STRENGTH
        if strength is None:
            window = run_window or MixingWindow.of_model(model)
        else:
            layers, steps = len(model.denoiser.layers), model.schedule.trained_step_count
            window = MixingWindow.of_strength(layers, steps, strength)
        return replace(window, blocks=frozenset(self.mix)) if self.mix else window

    def record(self) -> dict:
        """The sidecar's `steering`: what a kept output must have been made with (a blend's weights go with its
        followers' descriptions, in the sidecar's `blend`; `parts` and `mix` only where given, so a default output's
        record is what it was before they existed)."""
        record = {
            "strength": self.strength,
            "variation": self.variation,
            "take_seed": self.take_seed if self.variation else None,
        }
        parts = {"parts": list(self.parts), "parts_held_share": PARTS_HELD_SHARE} if self.parts else {}
        return record | parts | ({"mix": list(self.mix)} if self.mix else {})


def parts_held_below(model: MotionModel) -> int:
    """The timestep below which the leader's channels outside the parts are held (`PARTS_HELD_SHARE` of `model`'s
    trained steps)."""
    return round(PARTS_HELD_SHARE * model.schedule.trained_step_count)
