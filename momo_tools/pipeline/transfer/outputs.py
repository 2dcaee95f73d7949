"""Where a transfer's outputs go: the files each output writes, checked before any work, and the marker that says an
output is being written, locked by the process writing it (so two runs over one folder never both write one
output)."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from momo_tools.errors import InputError
from momo_tools.io.outputs import check_writable, refuse_duplicates, refuse_inputs_as_outputs
from momo_tools.pipeline.transfer.jobs import TransferJob
from momo_tools.pipeline.transfer.record import TransferRecord


def written_paths(path: Path, extras: Sequence[str] = ()) -> list[Path]:
    """Every file one output writes: the features, their JSON sidecar, and the extras asked for (".bvh", ".gif",
    ".html")."""
    return [path, path.with_suffix(".json")] + [path.with_suffix(suffix) for suffix in extras]


def writing_marker(path: Path) -> Path:
    """The file that says momo is writing output `path` (from before its first file until after its sidecar), and
    whose lock says which process: a run killed in between left an output momo may replace."""
    return path.with_name(f".{path.name}.momo-writing")


@contextmanager
def claimed(job: TransferJob, extras: Sequence[str], wait: bool = False) -> Iterator[bool]:
    """Hold the job's outputs for this process while inside: an exclusive lock on each output's marker (which stands
    while the output is written). Yields False, holding nothing, where another live process holds one of them (with
    `wait`, waits for it instead). Leaving, a marker goes where its output is complete (its sidecar is there) or was
    never begun; one whose files are there without their sidecar stays: a write was cut off, and momo may replace
    those files."""
    held: list[tuple[Path, int]] = []
    try:
        for path in sorted(job.outputs):  # one order for every process, so that waiting processes never deadlock
            handle = _lock(writing_marker(path), wait)
            if handle is None:
                break
            held.append((path, handle))
        mine = len(held) == len(job.outputs)
        if not mine:
            _release(held, extras)
            held = []
        yield mine
    finally:
        _release(held, extras)


def _lock(marker: Path, wait: bool) -> int | None:
    """An open handle on `marker` holding its exclusive lock, or None where another process holds it."""
    marker.parent.mkdir(parents=True, exist_ok=True)
    while True:
        handle = os.open(marker, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(handle)
            return None
        try:
            if os.fstat(handle).st_ino == os.stat(marker).st_ino:
                return handle
        except FileNotFoundError:
            pass
        os.close(handle)  # its holder finished and removed it while this process waited: lock a new one


def _release(held: Sequence[tuple[Path, int]], extras: Sequence[str]) -> None:
    for path, handle in held:
        complete = path.with_suffix(".json").exists()
        if complete or not any(written.exists() for written in written_paths(path, extras)):
            writing_marker(path).unlink(missing_ok=True)
        os.close(handle)


def _made_by_momo(path: Path) -> bool:
    """Whether output `path` (and the files beside it) were written by a transfer: its sidecar is a transfer record,
    or a transfer was writing it when it stopped."""
    return writing_marker(path).exists() or TransferRecord.read(path) is not None


def check_outputs(
    jobs: Sequence[TransferJob],
    *,
    extras: Sequence[str] = (),
    extra_inputs: Sequence[Path] = (),
    within: Path | None = None,
    force: bool = False,
) -> None:
    """Before any work: no output is an input (a member file, its cache, the manifest), no two outputs coincide,
    outputs stay inside `within` (a manifest's folder) when it is given, every one can be written, and none replaces a
    file that no transfer wrote (unless `force`)."""
    inputs = list(extra_inputs) + [
        Path(spec.source) for job in jobs for spec in (job.leader,) + job.followers if not spec.is_prompt
    ]
    outputs = [written for job in jobs for path in job.outputs for written in written_paths(path, extras)]
    refuse_inputs_as_outputs(outputs, inputs)
    refuse_duplicates(outputs, "transfer output")
    for path in outputs:
        if within is not None and not path.resolve().is_relative_to(within.resolve()):
            raise InputError(path, f"lies outside the manifest's folder {within}", needs="outputs_anywhere")
        check_writable(path)
    if not force:
        for job in jobs:
            for path in job.outputs:
                theirs = [p for p in written_paths(path, extras) if p.exists()]
                if theirs and not _made_by_momo(path):
                    raise InputError(
                        theirs[0],
                        "exists and no transfer wrote it (no transfer sidecar beside it): not replaced",
                        needs="force",
                    )
