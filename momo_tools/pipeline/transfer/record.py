"""An output's sidecar (`<out>.json`): what made the output, written last, and read back to decide whether a kept
output still holds for a run's settings. Its format is defined here alone."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from momo_tools import __version__
from momo_tools.io.atomic import save_text
from momo_tools.motion.features import FPS
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MEMBER_SUFFIXES, MemberSpec, TransferJob
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

NEAREST_NEIGHBOUR = "hard (latent nearest neighbour)"  # the sidecar's `attention` of the latent baseline's outputs


@dataclass(frozen=True)
class TransferRecord:
    """The sidecar's fields, in the order they are written."""

    toolkit_version: str
    model: dict
    leader: dict  # the members' descriptions (source, kind, prompt, hash or seed)
    follower: dict
    prompt: str
    guidance: float
    window: dict  # {"layers": [...], "steps": [...]}: the mixing window's layers and timesteps (and the transfer's
    # own DDIM steps, where they are not the model's: "sampling_steps")
    direction: str
    planted: str | bool  # what planting did (False: not planted)
    root_from: str | None
    rotations: list[float]  # the bent copies' turning rates
    smooth: float
    followers_per_prompt: int
    attention: str
    steering: dict  # Steering.record(): strength, variation, the take's seed
    blend: list[dict] | None  # a blend's followers: their descriptions and weights (None: no blend)
    frames: int
    fps: int
    foot_lock: dict  # how the BVH's feet are locked (pipeline/export.py:foot_lock_record)

    def write(self, path: Path) -> None:
        """Written last, so that a sidecar says its output is complete."""
        save_text(path.with_suffix(".json"), json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def read(cls, path: Path) -> TransferRecord | None:
        """The sidecar of output `path`, or None where it is missing, unreadable or of another format."""
        try:
            values = json.loads(path.with_suffix(".json").read_text())
            return cls(**values) if set(values) == {f.name for f in fields(cls)} else None
        except (OSError, ValueError, TypeError):
            return None


def method_fields(runtime: Runtime, job: TransferJob, method: TransferMethod) -> dict:
    """The sidecar fields that the method and the job alone decide: an output is only kept where they agree."""
    window = job.steering.window_of(runtime.model, method.window)
    return {
        "window": {"layers": sorted(window.layers), "steps": sorted(window.timesteps)}
        | ({} if method.transfer_steps is None else {"sampling_steps": method.transfer_steps}),
        "direction": method.direction,
        "planted": planting_record(method, job.leader),
        "rotations": list(method.bend_rates),
        "smooth": method.smooth,
        "attention": NEAREST_NEIGHBOUR if job.nearest_neighbour else "mixed",
        "steering": job.steering.record(),
    }


def planting_record(method: TransferMethod, leader: MemberSpec) -> str | bool:
    """What `plant` did to an output (False: not planted): a resumed run redoes an output planted otherwise, e.g.
    before swings were retimed."""
    if not method.plant:
        return False
    if method.lock_by == "leader":
        whose = "the leader's" if leader.is_motion_file else "the denoised leader's"
        return f"stances held by {whose} contacts, swings at its pace"
    return "stances held by the output's own contacts"


def root_source(method: TransferMethod, leader_has_file: bool) -> str | None:
    """Whose root channels `direction` copies: `copy` the denoised leader's yaw rate, as the published code does;
    `path` the leader's own root motion from its file when it is one (a long leader's re-denoising can drift by
    metres), else the denoised leader's."""
    if method.direction == "none":
        return None
    return "leader motion" if method.direction == "path" and leader_has_file else "denoised leader"


def output_is_current(
    runtime: Runtime, job: TransferJob, settings: TransferSettings, leader: dict, followers: Sequence[dict]
) -> bool:
    """Whether every output of the job is there with the files asked for, and its sidecar says this model made it
    with this method and prompt from a leader and follower whose descriptions hold `leader` and `followers[i]`
    (full descriptions, or a suite's `{"source_hash": ...}`): such an output is kept instead of redone. A sidecar is
    removed before an output is written again and written last, so one that is there speaks for complete files."""
    generated = job.leader.is_prompt and job.followers[0].is_prompt  # guidance only matters then
    method = settings.method
    expected = method_fields(runtime, job, method) | {"followers_per_prompt": method.followers_per_prompt}
    lock = {"on": settings.files.foot_lock, "by": method.lock_by}
    blend = _blend(job, followers)
    for path, follower in zip(job.outputs, followers[:1] if blend else followers, strict=True):
        record = TransferRecord.read(path)
        if record is None or not _files_complete(path, settings):
            return False
        if not (
            runtime.made(record.model)
            and expected.items() <= asdict(record).items()
            and record.prompt == (job.prompt or record.follower.get("prompt"))
            and lock.items() <= record.foot_lock.items()
            and (not generated or record.guidance == method.guidance)
            and leader.items() <= record.leader.items()
            and follower.items() <= record.follower.items()
            and _blend_holds(blend, record.blend)
        ):
            return False
    return True


def _blend(job: TransferJob, followers: Sequence[dict]) -> list[dict] | None:
    """A blend's record: each follower's description (as given) and weight; None for a job that blends nothing."""
    if not job.steering.blends:
        return None
    return [{"weight": share} | follower for follower, share in zip(followers, job.steering.shares(), strict=True)]


def _blend_holds(expected: list[dict] | None, recorded: list[dict] | None) -> bool:
    """Whether a sidecar's blend holds the expected one's followers (each description at least) and weights."""
    if expected is None or recorded is None:
        return expected is recorded
    return len(expected) == len(recorded) and all(e.items() <= r.items() for e, r in zip(expected, recorded))


def _files_complete(path: Path, settings: TransferSettings) -> bool:
    """The output's features (and member files) whole and readable, and the extra files asked for there."""
    arrays = [path] + ([path.with_suffix(s) for s in MEMBER_SUFFIXES] if settings.files.members else [])
    try:
        for written in arrays:
            np.load(written, mmap_mode="r")  # whole and readable, without reading it
    except (OSError, ValueError):
        return False
    return all(path.with_suffix(suffix).is_file() for suffix in settings.files.extras)


def transfer_record(
    runtime: Runtime,
    job: TransferJob,
    leader: dict,
    followers: Sequence[dict],
    method: TransferMethod,
    prompt: str,
    guidance: float,
    leader_has_file: bool,
    frames: int,
    foot_lock: dict,
) -> TransferRecord:
    """The record of one output of `job`, made for the followers described by `followers` (one, or a blend's)."""
    return TransferRecord(
        toolkit_version=__version__,
        model=runtime.model_description,
        leader=leader,
        follower=followers[0],
        prompt=prompt,
        guidance=guidance,
        **method_fields(runtime, job, method),
        blend=_blend(job, followers),
        root_from=root_source(method, leader_has_file),
        followers_per_prompt=method.followers_per_prompt,
        frames=frames,
        fps=FPS,
        foot_lock=foot_lock,
    )
