"""What a transfer is asked to do: jobs of one leader and its followers, each follower writing one output.

A member (leader or follower) is a noise cache (`.h5`), a motion file (inverted through the cache directory), or
`prompt:TEXT` (generated from a seed)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from momo_tools.errors import SettingError
from momo_tools.io.motion_in import LoadOptions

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
    outputs: tuple[Path, ...]  # one per follower
    prompt: str | None = None  # the outputs' prompt (default: each follower's)
    nearest_neighbour: bool = False  # the latent nearest-neighbour baseline's attention, for evaluation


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
) -> TransferJob:
    """The job of one leader and its followers: one follower writes `out` (a .npy), several write
    `out/NN_<follower>.npy`. `follower_prompts` has one prompt for all followers or one each; the readings, where
    given, say how the leader's and the followers' files are read."""
    prompts = list(follower_prompts or [])
    if len(prompts) not in (0, 1, len(followers)):
        raise SettingError(
            "follower_prompt",
            len(prompts),
            f"prompts for {len(followers)} followers: give one for all or one per follower",
        )
    given: list[str | None] = prompts * len(followers) if len(prompts) == 1 else prompts or [None] * len(followers)
    specs = tuple(MemberSpec(f, seed, frames, prompt=p, reading=follower_reading) for f, p in zip(followers, given))
    if len(specs) == 1:
        if out.suffix != ".npy":
            raise SettingError("out", str(out), "one follower writes a .npy")
        outputs: tuple[Path, ...] = (out,)
    else:
        outputs = tuple(out / f"{i:02d}_{_member_name(f)}.npy" for i, f in enumerate(followers))
    return TransferJob(
        MemberSpec(leader, seed, frames, prompt=leader_prompt, reading=leader_reading), specs, outputs, prompt
    )


def _member_name(text: str) -> str:
    if text.startswith(PROMPT_PREFIX):
        return "prompt"
    return Path(text).name.split(".")[0]
