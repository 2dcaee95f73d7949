"""A transfer's settings, checked when they are made: the method (what an output is) and the files written.

Every field is validated at construction, so a typo in `lock_by` or a bad `direction` is refused before any model
loads, in one place for the command line, manifests and the evaluation suites alike."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

from momo_tools.errors import SettingError
from momo_tools.io.motion_in import LoadOptions
from momo_tools.transfer.mixing_window import MixingWindow

Direction = Literal["path", "copy", "none"]  # the leader's root channels onto the output (transfer/direction.py)
LockBy = Literal["leader", "own"]  # whose contacts plant the feet: the leader's, or the output's own


def _choice(setting: str, value: object, kind: object) -> None:
    choices = get_args(kind)
    if value not in choices:
        raise SettingError(setting, value, f"must be {', '.join(choices[:-1])} or {choices[-1]}")


def _number(setting: str, value: object, least: float | None = None, problem: str = "must be a number") -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or (least is not None and value < least)
    ):
        raise SettingError(setting, value, problem)


@dataclass(frozen=True)
class TransferMethod:
    """What an output is made of and how: everything its sidecar records, and whether a kept output still holds."""

    guidance: float = 2.5  # classifier-free guidance of generated members (inverted ones and their outputs use 1)
    window: MixingWindow | None = None  # None: the model's published default
    direction: Direction = "path"
    bend_rates: tuple[float, ...] = ()  # turning rates (deg/s, 0 first) of the bent copies a follower lends
    followers_per_prompt: int = 1  # seeds of a generated follower, each one more member of its group
    plant: bool = True  # feet planted in the output's x0 while denoising (motion/planting.py), by `lock_by`'s contacts
    lock_by: LockBy = "leader"
    smooth: float = 0.75  # a Gaussian of this many frames over the output's body (motion/smoothing.py), feet replanted
    transfer_steps: int | None = None  # DDIM steps of the transfer itself, of the trained ones (None: the runtime's);
    # the members are inverted at the runtime's steps all the same

    def __post_init__(self) -> None:
        _number("guidance", self.guidance)
        if self.window is not None and not isinstance(self.window, MixingWindow):
            raise SettingError("window", self.window, "must be a MixingWindow")
        _choice("direction", self.direction, Direction)
        if not isinstance(self.bend_rates, tuple):
            raise SettingError("rates", self.bend_rates, "must be a tuple of turning rates")
        for rate in self.bend_rates:
            _number("rates", rate, problem="must be turning rates in degrees per second")
        if (
            isinstance(self.followers_per_prompt, bool)
            or not isinstance(self.followers_per_prompt, int)
            or self.followers_per_prompt < 1
        ):
            raise SettingError("followers_per_prompt", self.followers_per_prompt, "must be at least 1")
        if not isinstance(self.plant, bool):
            raise SettingError("plant", self.plant, "must be true or false")
        _choice("lock_by", self.lock_by, LockBy)
        _number("smooth", self.smooth, 0, "must be 0 (none) or more frames")
        if self.transfer_steps is not None and (
            isinstance(self.transfer_steps, bool) or not isinstance(self.transfer_steps, int) or self.transfer_steps < 2
        ):
            raise SettingError("transfer_steps", self.transfer_steps, "must be a whole number of steps, 2 or more")


ATTENTION_SUFFIX = ".attention.npz"


@dataclass(frozen=True)
class OutputFiles:
    """What each output writes besides its features and sidecar."""

    bvh: bool = False  # <out>.bvh (momo export)
    foot_lock: bool = True  # the BVH's feet held where planted
    gif: bool = False  # <out>.gif: leader | follower | output (momo render)
    html: bool = False  # <out>.html: leader | follower | output in 3-D (momo view)
    members: bool = False  # <out>.leader.npy, <out>.follower.npy: the members as denoised here
    attention: bool = False  # <out>.attention.npz: the follower frames each output frame attended (momo view shows it)

    def __post_init__(self) -> None:
        for name in ("bvh", "foot_lock", "gif", "html", "members", "attention"):
            if not isinstance(getattr(self, name), bool):
                raise SettingError(name, getattr(self, name), "must be true or false")

    @property
    def extras(self) -> tuple[str, ...]:
        """The suffixes of the extra files asked for, besides the features and sidecar."""
        return tuple(
            suffix
            for suffix, wanted in (
                (".bvh", self.bvh),
                (".gif", self.gif),
                (".html", self.html),
                (ATTENTION_SUFFIX, self.attention),
            )
            if wanted
        )


@dataclass(frozen=True)
class TransferSettings:
    """A run of transfers: the method, the files, how motion files are read, where inversions are cached, and
    whether jobs share network passes (packed, faster on a GPU, but an output's float rounding then depends on the
    jobs beside it)."""

    method: TransferMethod = field(default_factory=TransferMethod)
    files: OutputFiles = field(default_factory=OutputFiles)
    reading: LoadOptions = field(default_factory=LoadOptions)  # how motion files are read (momo convert's options)
    cache_dir: Path | None = None  # None: inversions are neither read from nor written to a cache
    batch_rows: int | None = None  # None: each job alone; else jobs packed into passes of at most this many rows

    def __post_init__(self) -> None:
        rows = self.batch_rows
        if rows is not None and (isinstance(rows, bool) or not isinstance(rows, int) or rows < 2):
            raise SettingError("batch", rows, "must be at least 2 (a member and an output)")
