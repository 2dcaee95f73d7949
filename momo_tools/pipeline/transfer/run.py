"""The transfer stages chained: `run_transfer_jobs` for the command line, `run_missing` for the evaluation suites."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from momo_tools.errors import InputError
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import TransferJob
from momo_tools.pipeline.transfer.plan import batches, plan_batch
from momo_tools.pipeline.transfer.record import output_is_current
from momo_tools.pipeline.transfer.resolve import resolve_members
from momo_tools.pipeline.transfer.sample import sample_batch
from momo_tools.pipeline.transfer.settings import TransferSettings
from momo_tools.pipeline.transfer.write import write_output

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JobResult:
    job: TransferJob
    written: tuple[Path, ...]
    error: InputError | None = None


def run_transfer_jobs(runtime: Runtime, jobs: Sequence[TransferJob], settings: TransferSettings) -> list[JobResult]:
    """Resolve every member once, then run the jobs in batches of at most `batch_rows` rows; a job whose members
    cannot be used is skipped with its error."""
    members, failures = resolve_members(runtime, jobs, settings)
    results = [JobResult(job, (), failures[index]) for index, job in enumerate(jobs) if index in failures]
    runnable = [job for index, job in enumerate(jobs) if index not in failures]
    cut = batches(runnable, settings.method, members, settings.batch_rows)
    for number, jobs_of_batch in enumerate(cut, 1):
        planned = plan_batch(jobs_of_batch, members, settings.method)
        features = sample_batch(runtime, planned, members, settings, f"batch {number}/{len(cut)}")
        written: dict[TransferJob, list[Path]] = {job: [] for job in jobs_of_batch}
        for target in planned.targets:
            write_output(runtime, planned, features, target, members, settings)
            written[target.job].append(target.path)
        for job in jobs_of_batch:
            results.append(JobResult(job, tuple(written[job])))
            log.info("wrote %s", ", ".join(map(str, written[job])))
    return results


def run_missing(
    runtime: Runtime, jobs: Sequence[tuple[TransferJob, Sequence[dict]]], settings: TransferSettings, what: str
) -> None:
    """The evaluation suites' transfers: each job with what its sidecar must say of its leader and follower; only
    the jobs whose output is not current are run, and the first failure is raised."""
    todo = [job for job, expected in jobs if not output_is_current(runtime, job, settings, expected)]
    log.info("%s (%d of %d outputs done before)", what, len(jobs) - len(todo), len(jobs))
    if todo:
        failed = [result for result in run_transfer_jobs(runtime, todo, settings) if result.error]
        if failed:
            raise failed[0].error
