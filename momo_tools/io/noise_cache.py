"""The HDF5 noise cache: one file per inverted (or generated) motion, with its provenance.

Schema (version 1, see formats/noise_cache.md): dataset `noise` [T, 263] float32 (normalised feature space, the
DDIM x_{S-1}); optional `trajectory` [S, T, 263] (x_t after each inversion step, t = 0 first); optional group
`rotations` with one dataset per bent copy (`noise` [T', 263], attributes `rate_deg_per_s` and `length`).
Attributes: schema_version, length, model_hash, normaliser_hash, text_encoder, prompt, steps, guidance,
source_hash, toolkit_version, created, kind ("inverted" or "generated").
Files are written under a temporary name and renamed, so an interrupted run leaves no file that looks valid.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.atomic import publish, temporary_path

SCHEMA_VERSION = 1
CHECKED = ("model_hash", "normaliser_hash", "text_encoder", "steps")


@dataclass(frozen=True)
class Provenance:
    """What a noise depends on: refusing a cache whose model, normaliser, text encoder or steps differ."""

    model_hash: str
    normaliser_hash: str
    text_encoder: str
    steps: int


@dataclass(frozen=True)
class BentCopy:
    rate_deg_per_s: float
    noise: np.ndarray  # [T', 263]
    length: int


@dataclass(frozen=True)
class NoiseRecord:
    noise: np.ndarray          # [T, 263] float32
    length: int
    prompt: str
    provenance: Provenance
    guidance: float = 1.0
    kind: str = "inverted"
    source_hash: str = ""
    trajectory: np.ndarray | None = None
    rotations: tuple[BentCopy, ...] = field(default=())


def content_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def cache_key(provenance: Provenance, prompt: str, source_hash: str, rotations: tuple[float, ...]) -> str:
    """The file name a cache directory stores this inversion under."""
    text = "\n".join([provenance.model_hash, provenance.normaliser_hash, provenance.text_encoder,
                      str(provenance.steps), prompt, source_hash, ",".join(f"{r:g}" for r in rotations)])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def write_noise_cache(path: str | Path, record: NoiseRecord, toolkit_version: str) -> None:
    import h5py

    path = Path(path)
    tmp = temporary_path(path)
    try:
        with h5py.File(tmp, "w") as h5:
            h5.create_dataset("noise", data=np.asarray(record.noise, dtype=np.float32))
            if record.trajectory is not None:
                h5.create_dataset("trajectory", data=np.asarray(record.trajectory, dtype=np.float32), compression="gzip")
            if record.rotations:
                group = h5.create_group("rotations")
                for index, copy in enumerate(record.rotations):
                    data = group.create_dataset(f"copy{index}", data=np.asarray(copy.noise, dtype=np.float32))
                    data.attrs["rate_deg_per_s"], data.attrs["length"] = copy.rate_deg_per_s, copy.length
            attrs = h5.attrs
            attrs["schema_version"] = SCHEMA_VERSION
            attrs["length"] = record.length
            attrs["prompt"] = record.prompt
            attrs["guidance"] = record.guidance
            attrs["kind"] = record.kind
            attrs["source_hash"] = record.source_hash
            attrs["toolkit_version"] = toolkit_version
            attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            for name in CHECKED:
                attrs[name] = getattr(record.provenance, name)
        publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_noise_cache(path: str | Path, expected: Provenance | None = None) -> NoiseRecord:
    """Read a cache; with `expected`, refuse one made with another model, normaliser, text encoder or step count."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as h5:
            attrs = dict(h5.attrs)
            if attrs.get("schema_version") != SCHEMA_VERSION or "noise" not in h5:
                raise InputError(path, f"not a momo noise cache of schema version {SCHEMA_VERSION}")
            noise = h5["noise"][()]
            trajectory = h5["trajectory"][()] if "trajectory" in h5 else None
            rotations = tuple(
                BentCopy(float(d.attrs["rate_deg_per_s"]), d[()], int(d.attrs["length"]))
                for _, d in sorted(h5["rotations"].items(), key=lambda item: int(item[0][4:]))
            ) if "rotations" in h5 else ()
    except OSError as error:
        raise InputError(path, f"not a readable HDF5 noise cache ({error})") from None
    provenance = Provenance(str(attrs["model_hash"]), str(attrs["normaliser_hash"]), str(attrs["text_encoder"]),
                            int(attrs["steps"]))
    if expected is not None:
        for name in CHECKED:
            have, want = getattr(provenance, name), getattr(expected, name)
            if have != want:
                raise InputError(path, f"made with another {name.replace('_', ' ')} ({str(have)[:16]}, this run uses "
                                       f"{str(want)[:16]}): invert the motion again with this model")
    return NoiseRecord(noise=noise, length=int(attrs["length"]), prompt=str(attrs["prompt"]), provenance=provenance,
                       guidance=float(attrs["guidance"]), kind=str(attrs["kind"]), source_hash=str(attrs["source_hash"]),
                       trajectory=trajectory, rotations=rotations)
