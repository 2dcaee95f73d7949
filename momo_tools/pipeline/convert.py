"""`momo convert`: motion files -> HumanML3D features, one file or a HumanML3D-layout folder.

Folder layout (as HumanML3D): `new_joint_vecs/<name>.npy` (T-1, 263) float32, `new_joints/<name>.npy` (T-1, 22, 3)
= recover_from_ric of the features, `texts/<name>.txt` the caption. No Mean/Std: training computes its own.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError, SettingError
from momo_tools.io.atomic import remove_stale_parts, save_npy, save_text
from momo_tools.io.captions import sidecar_path
from momo_tools.io.motion_in import (
    AMASS_SUFFIX,
    BVH_SUFFIXES,
    LoadOptions,
    convert_file,
    encode_joints,
    load_motion,
    motion_kind,
    motion_name,
    require_file,
)
from momo_tools.io.outputs import (
    check_writable,
    file_sha256,
    is_current,
    output_hashes,
    read_record,
    refuse_inputs_as_outputs,
)
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.mirror import mirror_caption, mirror_joints
from momo_tools.progress import progress

log = logging.getLogger(__name__)

FOLDER_SUFFIXES = BVH_SUFFIXES + (AMASS_SUFFIX,)


@dataclass(frozen=True)
class ConvertJob:
    source: Path
    name: str  # output name without suffix
    caption: str | None


@dataclass(frozen=True)
class ConvertResult:
    job: ConvertJob
    status: str  # "written", "skipped" or "failed"
    message: str
    records: dict = field(default_factory=dict)  # provenance of what was written, by output name


def collect_jobs(inputs: list[Path], text: str | None) -> list[ConvertJob]:
    """Expand folders (motion files below them, sorted) and attach captions (`--text`, else a `.txt` sidecar)."""
    sources: list[Path] = []
    for item in inputs:
        if item.is_dir():
            sources.extend(
                sorted(p for p in item.rglob("*") if p.is_file() and p.name.lower().endswith(FOLDER_SUFFIXES))
            )
        else:
            sources.append(item)
    jobs, seen = [], {}
    for source in sources:
        name = motion_name(source)
        if name in seen:
            raise InputError(source, f"two inputs would write the same output name {name!r} (the other: {seen[name]})")
        seen[name] = source
        caption = text
        sidecar = sidecar_path(source)
        if caption is None and sidecar.is_file():
            caption = sidecar.read_text().strip()
        jobs.append(ConvertJob(source, name, caption))
    return jobs


def parse_shard(text: str) -> tuple[int, int]:
    """'i/n' (0 <= i < n): this process takes every n-th input starting at the i-th."""
    index, sep, count = text.partition("/")
    try:
        shard = (int(index), int(count))
    except ValueError:
        shard = (-1, 0)
    if not sep or not 0 <= shard[0] < shard[1]:
        raise SettingError("shard", text, "takes i/n with 0 <= i < n")
    return shard


def select_shard(jobs: list[ConvertJob], shard: tuple[int, int] | None) -> list[ConvertJob]:
    return jobs if shard is None else jobs[shard[0] :: shard[1]]


MANIFEST = "momo-convert.json"  # a folder's provenance: {"motions": {name: record}}


def _outputs(out: Path, name: str) -> list[Path]:
    return [out / "new_joint_vecs" / f"{name}.npy", out / "new_joints" / f"{name}.npy"]


def conversion_record(
    source: Path,
    options: LoadOptions,
    *,
    mirrored: bool = False,
    caption: str | None = None,
) -> dict:
    """What an output of `source` depends on: the input's content, every reading option, the toolkit version."""
    from momo_tools import __version__

    joint_map = options.joint_map
    return {
        "toolkit_version": __version__,
        "source_sha256": file_sha256(source),
        "options": {
            "joint_map": file_sha256(joint_map) if joint_map and Path(joint_map).is_file() else None,
            "scale": options.scale,
            "up": options.up,
            "fps": options.fps,
            "trim": list(options.trim) if options.trim else None,
            "body_models": str(options.body_models) if options.body_models else None,
        },
        "mirrored": mirrored,
        "caption": caption,
    }


def sidecar_of(out: Path) -> Path:
    """`x.npy` -> `x.json`: the provenance of a single-file conversion."""
    return out.with_suffix(".json")


def convert_single(
    source: Path, out: Path, options: LoadOptions, force: bool = False, text: str | None = None
) -> tuple[bool, list[str], int]:
    """Convert one file to `out` (.npy) unless its provenance sidecar says it is current: (written, notes, rows).

    The caption (`text`, else the source's `.txt` sidecar) goes into `out`'s own caption sidecar (`x.npy` ->
    `x.txt`), where the model commands look for a motion's prompt."""
    source_caption, caption_file = sidecar_path(source), sidecar_path(out)
    caption = text if text is not None else (source_caption.read_text().strip() if source_caption.is_file() else None)
    shared = caption_file.resolve() == source_caption.resolve() and source_caption.is_file()
    if shared and caption != source_caption.read_text().strip():
        raise InputError(
            caption_file,
            "is the input's caption sidecar, and --text would overwrite it: write the output to another folder or name",
        )
    outputs = [out] + ([caption_file] if caption is not None and not shared else [])
    refuse_inputs_as_outputs([out, sidecar_of(out)], [source])
    wanted = conversion_record(source, options, caption=caption)
    if not force and is_current(read_record(sidecar_of(out)), wanted, outputs, out.parent):
        return False, ["up to date"], 0
    check_writable(out)
    features, notes = convert_file(source, options)
    save_npy(out, features)
    if len(outputs) > 1:
        save_text(caption_file, caption + "\n")
    save_text(sidecar_of(out), json.dumps(wanted | {"outputs": output_hashes(outputs, out.parent)}, indent=2) + "\n")
    return True, notes, len(features)


def _write_motion(out: Path, name: str, features: np.ndarray, caption: str | None) -> list[Path]:
    vecs_path, joints_path = _outputs(out, name)
    save_npy(joints_path, recover_from_ric(features).astype(np.float32))
    written = [joints_path]
    if caption is not None:
        save_text(out / "texts" / f"{name}.txt", caption + "\n")
        written.append(out / "texts" / f"{name}.txt")
    save_npy(vecs_path, features)
    return written + [vecs_path]


def _expected(out: Path, name: str, caption: str | None) -> list[Path]:
    return _outputs(out, name) + ([out / "texts" / f"{name}.txt"] if caption is not None else [])


def convert_job(
    job: ConvertJob, out: Path, options: LoadOptions, mirror: bool, force: bool, recorded: dict
) -> ConvertResult:
    """Convert one file into the folder `out`; never raises for bad input (the result says what went wrong).

    `recorded` holds the folder manifest's records of this job's names; the job is skipped only when each matches
    what this run would make (input content, options, toolkit version) and the outputs still hold what was written.
    """
    try:
        wanted = {job.name: conversion_record(job.source, options, caption=job.caption)}
    except OSError as error:
        return ConvertResult(job, "failed", f"{job.source}: cannot read: {error.strerror or error}")
    if mirror:  # the same input and options: its record differs only in what is mirrored
        wanted[f"M{job.name}"] = wanted[job.name] | {
            "mirrored": True,
            "caption": mirror_caption(job.caption) if job.caption else None,
        }
    if not force and all(
        is_current(recorded.get(name), record, _expected(out, name, record["caption"]), out)
        for name, record in wanted.items()
    ):
        return ConvertResult(job, "skipped", "up to date")
    try:
        motion = load_motion(job.source, options)
        records = {}
        for name, record in wanted.items():
            joints = mirror_joints(motion.joints) if record["mirrored"] else motion.joints
            written = _write_motion(out, name, encode_joints(job.source, joints), record["caption"])
            records[name] = record | {"outputs": output_hashes(written, out)}
    except InputError as error:
        return ConvertResult(job, "failed", str(error))
    except OSError as error:
        for name in wanted:  # nothing half-written: a set of outputs is whole or absent
            for path in _expected(out, name, wanted[name]["caption"]):
                path.unlink(missing_ok=True)
        return ConvertResult(job, "failed", f"{error.filename or out}: cannot write: {error.strerror or error}")
    return ConvertResult(job, "written", "; ".join(motion.notes), records)


def _read_manifest(out: Path) -> dict:
    manifest = read_record(out / MANIFEST) or {}
    motions = manifest.get("motions")
    return motions if isinstance(motions, dict) else {}


def _stop_with_parent(parent: int) -> None:
    """Worker initialiser: exit as soon as the parent process is gone (killed), so no orphan keeps writing."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def convert_to_folder(
    jobs: list[ConvertJob],
    out: Path,
    options: LoadOptions,
    *,
    mirror: bool = False,
    force: bool = False,
    workers: int = 1,
) -> list[ConvertResult]:
    """Convert every job into a HumanML3D-layout folder, in `workers` processes; a progress line per job."""
    if out.exists() and not out.is_dir():
        raise InputError(out, "is a file: a folder output (HumanML3D layout) needs a folder, a single input a .npy")
    check_writable(out / MANIFEST)
    out.mkdir(parents=True, exist_ok=True)
    for folder in (out / "new_joint_vecs", out / "new_joints", out / "texts"):  # `out` itself: check_writable
        remove_stale_parts(folder)
    manifest = _read_manifest(out)
    results: list[ConvertResult] = []
    saved = time.monotonic()

    def save_manifest() -> None:
        save_text(out / MANIFEST, json.dumps({"motions": dict(sorted(manifest.items()))}, indent=1) + "\n")

    def report(result: ConvertResult) -> None:
        nonlocal saved
        results.append(result)
        manifest.update(result.records)
        if result.records and time.monotonic() - saved > 2.0:
            save_manifest()
            saved = time.monotonic()
        log.info("[%d/%d] %s %s: %s", len(results), len(jobs), result.status, result.job.name, result.message)

    def recorded(job: ConvertJob) -> dict:
        return {name: manifest[name] for name in (job.name, f"M{job.name}") if name in manifest}

    with progress(f"converting {len(jobs)} file(s)", len(jobs), "file") as advance:
        try:
            if workers > 1 and len(jobs) > 1:
                with ProcessPoolExecutor(
                    max_workers=workers, initializer=_stop_with_parent, initargs=(os.getpid(),)
                ) as pool:
                    futures = [
                        pool.submit(convert_job, job, out, options, mirror, force, recorded(job)) for job in jobs
                    ]
                    for future in futures:
                        report(future.result())
                        advance()
            else:
                for job in jobs:
                    report(convert_job(job, out, options, mirror, force, recorded(job)))
                    advance()
        finally:
            save_manifest()
    return results


def check_input_kind(path: Path) -> None:
    """Fail early, naming the file, for an input that is neither a folder nor a supported motion file."""
    if not path.exists():
        raise InputError(path, "no such file or folder")
    if not path.is_dir():
        require_file(path)  # a device or a pipe would be read forever
        motion_kind(path)
