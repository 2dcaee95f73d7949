"""The transfer stages chained: `run_transfer_jobs` for the command line, `run_missing` for the evaluation suites.

An output is a function of its job alone: each job is denoised in its own network pass (unless `batch_rows` packs
jobs), and each motion inverted alone, so the float rounding, and with it every byte written, never depends on which
other jobs share the run. A run cut short, two runs over one folder, or torchrun's ranks each sharing a manifest
then write the files one uninterrupted run writes (on one machine, at one thread count: the CPU's kernels round
differently with more threads)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from momo_tools.errors import InputError
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import TransferJob
from momo_tools.pipeline.transfer.outputs import claimed, writing_marker
from momo_tools.pipeline.transfer.plan import batches, plan_batch
from momo_tools.pipeline.transfer.record import output_is_current
from momo_tools.pipeline.transfer.resolve import Members, ReadMembers, invert_members, read_members
from momo_tools.pipeline.transfer.sample import sample_batch
from momo_tools.pipeline.transfer.settings import TransferSettings
from momo_tools.pipeline.transfer.write import write_output

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JobResult:
    job: TransferJob
    written: tuple[Path, ...]
    error: InputError | None = None
    kept: bool = False  # its outputs were current (same model, method and members): kept, not redone


def run_transfer_jobs(runtime: Runtime, jobs: Sequence[TransferJob], settings: TransferSettings) -> list[JobResult]:
    """Read every member once, keep the jobs whose outputs are current, invert what the others need, and run each
    job that no other process is writing (one job per network pass, or packed to `batch_rows` rows); a job another
    process holds is waited for at the end, and done here only if that process did not finish it. A job whose
    members cannot be used is skipped with its error."""
    read, failures = read_members(runtime, jobs, settings)
    results = [JobResult(job, (), failures[index]) for index, job in enumerate(jobs) if index in failures]
    todo = []
    for job in (job for index, job in enumerate(jobs) if index not in failures):
        if _current(runtime, job, settings, read):
            results.append(JobResult(job, job.outputs, kept=True))
            _tidy(job, settings)
        else:
            todo.append(job)
    if len(todo) < len(jobs) - len(failures):
        log.info("kept %d job(s) whose outputs are current", len(jobs) - len(failures) - len(todo))
    members = invert_members(runtime, read, todo, settings)
    units = (
        [[job] for job in todo]
        if settings.batch_rows is None
        else batches(todo, settings.method, members, settings.batch_rows)
    )
    kind = "job" if settings.batch_rows is None else "batch"
    held_elsewhere: list[TransferJob] = []
    for number, unit in enumerate(units, 1):
        done, busy = _run_claimed(runtime, unit, read, members, settings, f"{kind} {number}/{len(units)}", wait=False)
        results += done
        held_elsewhere += busy
    for job in held_elsewhere:
        log.info("%s: another momo process is writing it; waiting for it", job.outputs[0])
        done, _ = _run_claimed(runtime, [job], read, members, settings, "a job another process held", wait=True)
        results += done
    return results


def _run_claimed(
    runtime: Runtime,
    unit: Sequence[TransferJob],
    read: ReadMembers,
    members: Members,
    settings: TransferSettings,
    label: str,
    wait: bool,
) -> tuple[list[JobResult], list[TransferJob]]:
    """Run the jobs of `unit` that this process claims and that are still not current once claimed; returns their
    results and the jobs another process holds (none with `wait`, which waits for each claim)."""
    mine, results, busy = [], [], []
    with ExitStack() as claims:
        for job in unit:
            if not claims.enter_context(claimed(job, settings.files.extras, wait=wait)):
                busy.append(job)
            elif _current(runtime, job, settings, read):  # another process finished it meanwhile
                results.append(JobResult(job, job.outputs, kept=True))
            else:
                mine.append(job)
        if mine:
            results += _run(runtime, mine, members, settings, label)
    return results, busy


def _run(
    runtime: Runtime, jobs: Sequence[TransferJob], members: Members, settings: TransferSettings, label: str
) -> list[JobResult]:
    planned = plan_batch(jobs, members, settings.method)
    features, attention = sample_batch(runtime, planned, members, settings, label)
    written: dict[TransferJob, list[Path]] = {job: [] for job in jobs}
    for target in planned.targets:
        attended = attention[target.output] if attention is not None else None
        write_output(runtime, planned, features, target, members, settings, attended)
        written[target.job].append(target.path)
    for job in jobs:
        log.info("wrote %s", ", ".join(map(str, written[job])))
    return [JobResult(job, tuple(written[job])) for job in jobs]


def _current(runtime: Runtime, job: TransferJob, settings: TransferSettings, read: ReadMembers) -> bool:
    followers = [read[spec].description for spec in job.followers]
    return output_is_current(runtime, job, settings, read[job.leader].description, followers)


def _tidy(job: TransferJob, settings: TransferSettings) -> None:
    """A kept job's markers, left by a run killed after a sidecar and before its marker went, taken away."""
    if any(writing_marker(path).exists() for path in job.outputs):
        with claimed(job, settings.files.extras):
            pass


def run_missing(
    runtime: Runtime, jobs: Sequence[tuple[TransferJob, Sequence[dict]]], settings: TransferSettings, what: str
) -> None:
    """The evaluation suites' transfers: each job with what its sidecar must say of its leader and follower; only
    the jobs whose output is not current are run, and the first failure is raised."""
    todo = [job for job, expected in jobs if not output_is_current(runtime, job, settings, expected[0], expected[1:])]
    log.info("%s (%d of %d outputs done before)", what, len(jobs) - len(todo), len(jobs))
    if todo:
        failed = [result for result in run_transfer_jobs(runtime, todo, settings) if result.error]
        if failed:
            raise failed[0].error
