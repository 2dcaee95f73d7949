"""Where outputs may go, checked before any work starts: never onto an input, never twice, never where they cannot
be written. And the provenance that tells whether an existing output is still current."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from momo_tools.errors import InputError
from momo_tools.io.atomic import remove_stale_parts


def same_path(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file (links and `..` included), whether or not it exists yet."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def refuse_inputs_as_outputs(outputs: Iterable[str | Path], inputs: Iterable[str | Path]) -> None:
    """Raise, naming both paths, when an output would overwrite an input."""
    inputs = [Path(p) for p in inputs]
    for out in outputs:
        for source in inputs:
            if same_path(out, source):
                raise InputError(
                    out, f"is also an input ({source}): writing it would destroy that input; choose another output path"
                )


def refuse_duplicates(outputs: Iterable[str | Path], what: str = "output") -> None:
    """Raise when two outputs are one file (they would overwrite each other)."""
    seen: list[Path] = []
    for out in map(Path, outputs):
        for other in seen:
            if same_path(out, other):
                raise InputError(out, f"two {what}s write this same file (also given as {other})")
        seen.append(out)


def check_writable(path: str | Path) -> None:
    """Raise unless a file could be created at `path` now: not a folder, in a folder that takes new files. The
    temporary parts a killed run left in that folder are removed on the way."""
    path = Path(path)
    if path.is_dir():
        raise InputError(path, "is a folder; the output is a file")
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(path, f"cannot be written: {folder} is a file, not a folder")
    try:
        handle, probe = tempfile.mkstemp(prefix=".momo-probe.", dir=folder)
        os.close(handle)
        os.unlink(probe)
    except OSError as error:
        raise InputError(path, f"cannot be written in {folder}: {error.strerror or error}") from None
    remove_stale_parts(folder)


def file_sha256(*paths: str | Path) -> str:
    """SHA-256 of the files' bytes one after another (one file: its usual checksum), read in blocks."""
    digest = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def output_hashes(outputs: Iterable[str | Path], base: str | Path) -> dict[str, str]:
    """{path relative to `base`: sha256} of written outputs, for the provenance record."""
    return {os.path.relpath(out, base): file_sha256(out) for out in outputs}


def is_current(recorded: dict | None, wanted: dict, outputs: Iterable[str | Path], base: str | Path) -> bool:
    """Whether outputs recorded as made from `wanted` (inputs' hashes, options, toolkit version) still hold exactly
    what was written then (their hashes, recorded under "outputs" by path relative to `base`)."""
    if not recorded or {k: v for k, v in recorded.items() if k != "outputs"} != wanted:
        return False
    hashes = recorded.get("outputs")
    if not isinstance(hashes, dict):
        return False
    for out in map(Path, outputs):
        key = os.path.relpath(out, base)
        if hashes.get(key) is None or not out.is_file() or file_sha256(out) != hashes[key]:
            return False
    return True


def read_record(path: str | Path) -> dict | None:
    """A provenance record (JSON object) or None when it is absent or unreadable (then the outputs are redone)."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
