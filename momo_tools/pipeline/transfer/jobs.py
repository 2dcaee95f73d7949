"""What a transfer is asked to do: jobs of one leader and its followers, each follower writing one output (or, in
a blend, all of them one output together), each job steered its own way (`steering.py`).

A member (leader or follower) is a noise cache (`.h5`), a motion file (inverted through the cache directory), or
`prompt:TEXT` (generated from a seed)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from momo_tools.errors import SettingError
from momo_tools.io.motion_in import LoadOptions
from momo_tools.pipeline.transfer.steering import Steering

PROMPT_PREFIX = "prompt:"
MEMBER_SUFFIXES = (".leader.npy", ".follower.npy")  # `OutputFiles.members`: the leader's and first follower's files


@dataclass(frozen=True)
class MemberSpec:
    """Where a member comes from. `seed` and `draw` only matter for generated members: a generated follower's group
    holds its draws 0 .. followers_per_prompt-1 of the seed."""

    source: str  # a path, or "prompt:TEXT"
    seed: int = 0
    length: int = 120  # frames of a generated member
    draw: int = 0
    prompt: str | None = None  # a motion file's prompt (default: its caption sidecar, else none)
    reading: LoadOptions | None = None  # how to read a motion file (default: the settings' reading options)

    @property
    def is_prompt(self) -> bool:
        return self.source.startswith(PROMPT_PREFIX)

    @property
    def is_motion_file(self) -> bool:
        """A motion file (inverted here), whose features lend `direction path` and the planting their leader's."""
        return not self.is_prompt and not self.source.endswith(".h5")


@dataclass(frozen=True)
class TransferJob:
    leader: MemberSpec
    followers: tuple[MemberSpec, ...]
    outputs: tuple[Path, ...]  # one per follower; a blend's one
    prompt: str | None = None  # the outputs' prompt (default: each follower's)
    nearest_neighbour: bool = False  # the latent nearest-neighbour baseline's attention, for evaluation
    steering: Steering = Steering()

    def __post_init__(self) -> None:
        expected = 1 if self.steering.blends else len(self.followers)
        if len(self.outputs) != expected:
            raise SettingError(
                "out", len(self.outputs), f"a job of {len(self.followers)} follower(s) writes {expected}"
            )
        if self.steering.blends and len(self.steering.weights) != len(self.followers):
            raise SettingError(
                "follower_weight",
                len(self.steering.weights),
                f"weights for {len(self.followers)} followers: give one per follower",
            )
        if self.steering.blends and len(self.followers) < 2:
            raise SettingError("follower_weight", self.steering.weights[0], "a blend weighs two followers or more")

    @property
    def written_for(self) -> tuple[tuple[Path, tuple[MemberSpec, ...]], ...]:
        """Each output with the followers it is made of (a blend's one output: all of them)."""
        if self.steering.blends:
            return ((self.outputs[0], self.followers),)
        return tuple((path, (follower,)) for path, follower in zip(self.outputs, self.followers))


def take_path(path: Path, take: int) -> Path:
    """Where take `take` (1, 2, ...) of an output goes: `walk.npy` -> `walk_take2.npy`."""
    return path.with_name(f"{path.stem}_take{take}{path.suffix}")


def with_takes(job: TransferJob, takes: int, seed: int) -> list[TransferJob]:
    """`takes` jobs of one pair, take k seeded `seed + k - 1` (so `--takes 1 --seed N+k-1` makes take k again),
    each writing its outputs as `take_path`; one take writes the job's own paths with `seed`."""
    if isinstance(takes, bool) or not isinstance(takes, int) or takes < 1:
        raise SettingError("takes", takes, "must be at least 1")
    if takes > 1 and not job.steering.variation:
        raise SettingError("takes", takes, "differ only with a variation above 0 (--variation)")
    if takes == 1:
        return [replace(job, steering=replace(job.steering, take_seed=seed))]
    return [
        replace(
            job,
            outputs=tuple(take_path(path, take) for path in job.outputs),
            steering=replace(job.steering, take_seed=seed + take - 1),
        )
        for take in range(1, takes + 1)
    ]


def share_of(jobs: Sequence[TransferJob], rank: int, world: int) -> list[TransferJob]:
    """Process `rank`'s share of a manifest run by `world` processes (torchrun's RANK, WORLD_SIZE).

    Jobs with the same leader stay together, so their shared passes are not repeated on several processes; each group
    goes to the process with the fewest jobs so far. Every process computes the same split.
    """
    groups: dict[MemberSpec, list[TransferJob]] = {}
    for job in jobs:
        groups.setdefault(job.leader, []).append(job)
    shares: list[list[TransferJob]] = [[] for _ in range(world)]
    for group in groups.values():
        min(shares, key=len).extend(group)
    return shares[rank]


def single_job(
    leader: str,
    followers: Sequence[str],
    out: Path,
    seed: int = 0,
    frames: int = 120,
    leader_prompt: str | None = None,
    follower_prompts: Sequence[str] | None = None,
    prompt: str | None = None,
    leader_reading: LoadOptions | None = None,
    follower_reading: LoadOptions | None = None,
    steering: Steering = Steering(),
) -> TransferJob:
    """The job of one leader and its followers: one follower (or a blend of several) writes `out` (a .npy), several
    write `out/NN_<follower>.npy`. `follower_prompts` has one prompt for all followers or one each; the readings,
    where given, say how the leader's and the followers' files are read."""
    prompts = list(follower_prompts or [])
    if len(prompts) not in (0, 1, len(followers)):
        raise SettingError(
            "follower_prompt",
            len(prompts),
            f"prompts for {len(followers)} followers: give one for all or one per follower",
        )
    given: list[str | None] = prompts * len(followers) if len(prompts) == 1 else prompts or [None] * len(followers)
    specs = tuple(MemberSpec(f, seed, frames, prompt=p, reading=follower_reading) for f, p in zip(followers, given))
    if len(specs) == 1 or steering.blends:
        if out.suffix != ".npy":
            raise SettingError("out", str(out), "one follower (or a blend) writes a .npy")
        outputs: tuple[Path, ...] = (out,)
    else:
        outputs = tuple(out / f"{i:02d}_{_member_name(f)}.npy" for i, f in enumerate(followers))
    leader_spec = MemberSpec(leader, seed, frames, prompt=leader_prompt, reading=leader_reading)
    return TransferJob(leader_spec, specs, outputs, prompt, steering=steering)


def _member_name(text: str) -> str:
    if text.startswith(PROMPT_PREFIX):
        return "prompt"
    return Path(text).name.split(".")[0]
