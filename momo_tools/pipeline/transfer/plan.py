"""Stage 2, plan: the jobs cut into batches that fit one network pass, and each batch laid out as member rows and
outputs (`TransferBatch`), with where each output goes.

Identical members across the jobs of a batch become one row. Each follower of a job gives one output; its group holds
the follower itself plus its bent copies (inverted members) or its other draws (`followers_per_prompt`, generated
members)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.resolve import Members
from momo_tools.pipeline.transfer.settings import TransferMethod
from momo_tools.transfer.momo import TransferBatch

Row = tuple[MemberSpec, int]  # a member, and which of its bent copies (-1: the member itself)


@dataclass(frozen=True)
class OutputTarget:
    """Where output `output` of a batch goes: its job, the followers it was made of (one, or a blend's), the file."""

    job: TransferJob
    followers: tuple[MemberSpec, ...]
    path: Path
    output: int

    @property
    def follower(self) -> MemberSpec:
        """The (first) follower: the one an output shows and whose file lends the member files."""
        return self.followers[0]


@dataclass(frozen=True)
class PlannedBatch:
    batch: TransferBatch
    targets: list[OutputTarget]


def follower_group(spec: MemberSpec, method: TransferMethod, members: Members) -> list[Row]:
    """The rows an output follows for follower `spec`."""
    if spec.is_prompt:
        return [(replace(spec, draw=k), -1) for k in range(method.followers_per_prompt)]
    return [(spec, -1)] + [(spec, k) for k in range(len(members[spec].bent))]


def batches(
    jobs: Sequence[TransferJob],
    method: TransferMethod,
    members: Members,
    batch_rows: int,
) -> list[list[TransferJob]]:
    """Greedy batches whose distinct member rows plus outputs fit `batch_rows`, each of jobs steered alike (a
    batch has one mixing window and one variation; the takes' seeds may differ)."""
    found: list[list[TransferJob]] = []
    current: list[TransferJob] = []
    rows: set[Row] = set()
    outputs = 0
    for job in jobs:
        needed = {(job.leader, -1)} | {row for f in job.followers for row in follower_group(f, method, members)}
        if current and (
            len(rows | needed) + outputs + len(job.outputs) > batch_rows or not _steered_alike(job, current[0])
        ):
            found.append(current)
            current, rows, outputs = [], set(), 0
        current.append(job)
        rows |= needed
        outputs += len(job.outputs)
    if current:
        found.append(current)
    return found


def _steered_alike(job: TransferJob, other: TransferJob) -> bool:
    return replace(job.steering, take_seed=0, weights=()) == replace(other.steering, take_seed=0, weights=())


def plan_batch(jobs: Sequence[TransferJob], members: Members, method: TransferMethod) -> PlannedBatch:
    """The batch of the jobs' members (each distinct member row once) and outputs, and where each output goes."""
    batch = TransferBatch(method.guidance)
    row_of: dict[Row, int] = {}

    def row(spec: MemberSpec, bent: int) -> int:
        if (spec, bent) not in row_of:
            member = members[spec].member
            if bent >= 0:
                noise = members[spec].bent[bent]
                member = replace(member, length=len(noise), noise=noise)
            row_of[spec, bent] = batch.add_member(member)
        return row_of[spec, bent]

    targets = []
    for job in jobs:
        leader = row(job.leader, -1)
        groups, weights = [], []
        for _, followers in job.written_for:
            shares = job.steering.shares() if job.steering.blends else (1.0,)
            grouped = [
                (row(spec, bent), share)
                for follower, share in zip(followers, shares)
                for spec, bent in follower_group(follower, method, members)
            ]
            groups.append([r for r, _ in grouped])
            weights.append(tuple(w for _, w in grouped) if job.steering.blends else ())
        indices = batch.add_transfer(leader, groups, [job.prompt] * len(groups), job.nearest_neighbour, weights)
        targets += [
            OutputTarget(job, followers, path, index) for (path, followers), index in zip(job.written_for, indices)
        ]
    return PlannedBatch(batch, targets)
