"""Where a transfer's outputs go: the files each output writes, checked before any work, and the marker that says an
output is being written."""

from __future__ import annotations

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
    """The file that says momo is writing output `path` (from its first file until its sidecar): a run killed in
    between left an output momo may replace."""
    return path.with_name(f".{path.name}.momo-writing")


@contextmanager
def marked_while_writing(path: Path, extras: Sequence[str]) -> Iterator[None]:
    """Output `path`'s files are written inside: the marker stands until they are all written, or, where writing
    failed before any of them was, is taken away again (nothing is left behind)."""
    marker = writing_marker(path)
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.touch()
    try:
        yield
    except BaseException:
        if not any(written.exists() for written in written_paths(path, extras)):
            marker.unlink(missing_ok=True)
        raise
    marker.unlink(missing_ok=True)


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
