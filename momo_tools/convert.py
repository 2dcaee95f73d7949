"""`momo convert`: motion files -> HumanML3D features, one file or a HumanML3D-layout folder.

Folder layout (as HumanML3D): `new_joint_vecs/<name>.npy` (T-1, 263) float32, `new_joints/<name>.npy` (T-1, 22, 3)
= recover_from_ric of the features, `texts/<name>.txt` the caption. No Mean/Std: training computes its own.
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.atomic import save_npy, save_text
from momo_tools.io.captions import sidecar_path
from momo_tools.io.motion_in import (
    AMASS_SUFFIX,
    BVH_SUFFIXES,
    JOINTS_SUFFIX,
    LoadOptions,
    load_motion,
    motion_kind,
)
from momo_tools.motion.humanml3d import CodecError, joints_to_features, recover_from_ric
from momo_tools.motion.mirror import mirror_caption, mirror_joints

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


def motion_name(path: Path) -> str:
    """The file name without its motion suffix (`walk.bvh.gz` -> `walk`)."""
    name = path.name
    for suffix in FOLDER_SUFFIXES + (JOINTS_SUFFIX,):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _encode(path: Path, joints: np.ndarray) -> np.ndarray:
    """The codec, with its refusals reported against the source file."""
    try:
        return joints_to_features(joints)
    except CodecError as error:
        raise InputError(path, str(error)) from None


def convert_file(path: str | Path, options: LoadOptions | None = None) -> tuple[np.ndarray, list[str]]:
    """Features (T-1, 263) float32 of one motion file, and notes on what was detected or done."""
    motion = load_motion(path, options)
    return _encode(Path(path), motion.joints), motion.notes


def collect_jobs(inputs: list[Path], text: str | None) -> list[ConvertJob]:
    """Expand folders (motion files below them, sorted) and attach captions (`--text`, else a `.txt` sidecar)."""
    sources: list[Path] = []
    for item in inputs:
        if item.is_dir():
            sources.extend(sorted(p for p in item.rglob("*") if p.is_file() and p.name.lower().endswith(FOLDER_SUFFIXES)))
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
        raise ValueError(f"--shard takes i/n with 0 <= i < n, got {text!r}")
    return shard


def select_shard(jobs: list[ConvertJob], shard: tuple[int, int] | None) -> list[ConvertJob]:
    return jobs if shard is None else jobs[shard[0]::shard[1]]


def _outputs(out: Path, name: str) -> list[Path]:
    return [out / "new_joint_vecs" / f"{name}.npy", out / "new_joints" / f"{name}.npy"]


def _is_fresh(outputs: list[Path], source: Path) -> bool:
    return all(p.is_file() and p.stat().st_mtime >= source.stat().st_mtime for p in outputs)


def _write_motion(out: Path, name: str, features: np.ndarray, caption: str | None) -> None:
    vecs_path, joints_path = _outputs(out, name)
    save_npy(joints_path, recover_from_ric(features).astype(np.float32))
    if caption is not None:
        save_text(out / "texts" / f"{name}.txt", caption + "\n")
    save_npy(vecs_path, features)  # last, so a fresh features file means the set is complete


def convert_job(job: ConvertJob, out: Path, options: LoadOptions, mirror: bool, force: bool) -> ConvertResult:
    """Convert one file into the folder `out`; never raises for bad input (the result says what went wrong)."""
    names = [job.name] + ([f"M{job.name}"] if mirror else [])
    if not force and job.source.exists() and all(_is_fresh(_outputs(out, n), job.source) for n in names):
        return ConvertResult(job, "skipped", "up to date")
    try:
        motion = load_motion(job.source, options)
        _write_motion(out, job.name, _encode(job.source, motion.joints), job.caption)
        if mirror:
            mirrored = _encode(job.source, mirror_joints(motion.joints))
            _write_motion(out, f"M{job.name}", mirrored, mirror_caption(job.caption) if job.caption else None)
    except InputError as error:
        return ConvertResult(job, "failed", str(error))
    return ConvertResult(job, "written", "; ".join(motion.notes))


def convert_to_folder(jobs: list[ConvertJob], out: Path, options: LoadOptions, *, mirror: bool = False,
                      force: bool = False, workers: int = 1, log=None) -> list[ConvertResult]:
    """Convert every job into a HumanML3D-layout folder, in `workers` processes; progress lines go to `log`."""
    log = log or sys.stderr  # looked up per call: a default bound at import would outlive a replaced stderr
    results = []

    def report(result: ConvertResult) -> None:
        results.append(result)
        print(f"[{len(results)}/{len(jobs)}] {result.status} {result.job.name}: {result.message}", file=log, flush=True)

    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(convert_job, job, out, options, mirror, force) for job in jobs]
            for future in futures:
                report(future.result())
    else:
        for job in jobs:
            report(convert_job(job, out, options, mirror, force))
    return results


def check_input_kind(path: Path) -> None:
    """Fail early, naming the file, for an input that is neither a folder nor a supported motion file."""
    if not path.exists():
        raise InputError(path, "no such file or folder")
    if path.is_file():
        motion_kind(path)
