"""The HDF5 noise cache: one file per inverted (or generated) motion, with its provenance.

Schema (version 1, see formats/noise_cache.md): dataset `noise` [T, 263] float32 (normalised feature space, the
DDIM x_{S-1}); optional `trajectory` [S, T, 263] (x_t after each inversion step, t = 0 first); optional group
`rotations` with one dataset per bent copy (`noise` [T', 263], attributes `rate_deg_per_s` and `length`).
Attributes: schema_version, length, model_hash, normaliser_hash, text_encoder, prompt, steps, guidance,
source_hash, toolkit_version, created, kind ("inverted" or "generated"), arrays_sha256 (the SHA-256 of the
noise, the bent copies' noise and the trajectory as float32 bytes, in that order: a flipped byte is caught on
reading; files without it were written before it was), dtype (the network's precision; files
without it were written before it was recorded, in float32, the only default there has been), numerics (the
version of the network's and sampler's arithmetic that made it; files without it: 1).
Files are written under a temporary name and renamed, so an interrupted run leaves no file that looks valid.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError, MomoError
from momo_tools.io.atomic import write_atomically

SCHEMA_VERSION = 1
CHECKED = ("model_hash", "normaliser_hash", "text_encoder", "steps")


@dataclass(frozen=True)
class Provenance:
    """What a noise depends on: refusing a cache whose model, normaliser, text encoder or steps differ. `dtype`, the
    network's precision, only perturbs a noise, so a noise of another precision is not refused, but the cache keeps
    one entry per precision: a float32 run never reuses a bf16 inversion. `numerics`, the version of momo's arithmetic
    (bumped when a change to the code changes what the same weights compute), keys the cache the same way."""

    model_hash: str
    normaliser_hash: str
    text_encoder: str
    steps: int
    dtype: str = "float32"
    numerics: int = 1


@dataclass(frozen=True)
class BentCopy:
    rate_deg_per_s: float
    noise: np.ndarray  # [T', 263]
    length: int


@dataclass(frozen=True)
class NoiseRecord:
    noise: np.ndarray  # [T, 263] float32
    length: int
    prompt: str
    provenance: Provenance
    guidance: float = 1.0
    kind: str = "inverted"
    source_hash: str = ""
    trajectory: np.ndarray | None = None
    bent_copies: tuple[BentCopy, ...] = field(default=())  # the file's group `rotations`


def content_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def cache_key(
    provenance: Provenance, prompt: str, source_hash: str, rotations: tuple[float, ...], window: int | None = None
) -> str:
    """The file name a cache directory stores this inversion under. `window`: the frames of the overlapping windows a
    motion longer than the model's training crops is inverted in (None for a motion inverted whole)."""
    parts = (
        [
            provenance.model_hash,
            provenance.normaliser_hash,
            provenance.text_encoder,
            str(provenance.steps),
            prompt,
            source_hash,
            ",".join(f"{r:g}" for r in rotations),
        ]
        + ([f"windows of {window}"] if window else [])
        + ([f"dtype {provenance.dtype}"] if provenance.dtype != "float32" else [])
        + ([f"numerics {provenance.numerics}"] if provenance.numerics != 1 else [])
    )  # older keys as they always were
    text = "\n".join(parts)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def write_noise_cache(path: str | Path, record: NoiseRecord, toolkit_version: str) -> None:
    """Write a cache: the HDF5 file is built in memory, then written under a temporary name and renamed, so a full
    disk is one clean error (HDF5's own writer can crash on one) and never leaves a file that looks valid."""
    import h5py

    arrays = (
        [record.noise]
        + [copy.noise for copy in record.bent_copies]
        + ([record.trajectory] if record.trajectory is not None else [])
    )
    if not all(np.isfinite(array).all() for array in arrays):
        raise MomoError(f"{path}: refusing to write a noise cache that holds NaN or inf")
    image = io.BytesIO()
    with h5py.File(image, "w") as h5:
        h5.create_dataset("noise", data=np.asarray(record.noise, dtype=np.float32))
        if record.trajectory is not None:
            h5.create_dataset("trajectory", data=np.asarray(record.trajectory, dtype=np.float32), compression="gzip")
        if record.bent_copies:
            group = h5.create_group("rotations")
            for index, copy in enumerate(record.bent_copies):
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
        attrs["arrays_sha256"] = arrays_digest(
            record.noise, [copy.noise for copy in record.bent_copies], record.trajectory
        )
        for name in CHECKED + ("dtype", "numerics"):
            attrs[name] = getattr(record.provenance, name)
    write_atomically(path, lambda tmp: tmp.write_bytes(image.getvalue()))


KINDS = ("inverted", "generated")
MIN_LENGTH = 2


def arrays_digest(noise: np.ndarray, copies: list[np.ndarray], trajectory: np.ndarray | None) -> str:
    """The SHA-256 of a cache's arrays as it stores them (float32, C order): noise, bent copies, trajectory."""
    sha = hashlib.sha256()
    for array in [noise, *copies] + ([trajectory] if trajectory is not None else []):
        sha.update(np.ascontiguousarray(array, dtype=np.float32).tobytes())
    return sha.hexdigest()


def _attribute(attrs: dict, name: str, path: Path):
    if name not in attrs:
        raise InputError(path, f"not a complete noise cache: no {name!r} attribute")
    value = attrs[name]
    return value.item() if isinstance(value, np.ndarray) and value.size == 1 else value


def _whole(value, name: str, path: Path, least: int) -> int:
    """An attribute that must be a whole number >= `least` (refusing 100.7, '5', NaN)."""
    if (
        isinstance(value, (bool, np.bool_))
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not np.isfinite(value)
        or float(value) != int(value)
        or int(value) < least
    ):
        raise InputError(path, f"attribute {name} is {value!r}: expected a whole number of at least {least}")
    return int(value)


def _text_attribute(value, name: str, path: Path) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if not isinstance(value, str):
        raise InputError(path, f"attribute {name} is {value!r}: expected text")
    return value


def _noise_array(dataset, name: str, path: Path, rows: int | None = None) -> np.ndarray:
    """A [T, F] finite float array from a dataset (and T == `rows` when given)."""
    import h5py

    if not isinstance(dataset, h5py.Dataset):
        raise InputError(path, f"{name} is not a dataset")
    if dataset.ndim != 2 or dataset.dtype.kind != "f":
        raise InputError(
            path, f"{name} has shape {dataset.shape} of {dataset.dtype}: expected a float [frames, features] array"
        )
    if rows is not None and dataset.shape[0] != rows:
        raise InputError(path, f"{name} holds {dataset.shape[0]} frames but the cache's length is {rows}")
    array = dataset[()]
    if not np.isfinite(array).all():
        raise InputError(path, f"{name} holds NaN or inf")
    return array


def read_noise_cache(path: str | Path, expected: Provenance | None = None, features: int | None = None) -> NoiseRecord:
    """Read a cache, checked whole (attributes, shapes, finite values); with `expected`, refuse one made with another
    model, normaliser, text encoder or step count. Any problem is an `InputError` naming the file."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as h5:
            attrs = dict(h5.attrs)
            if _attribute(attrs, "schema_version", path) != SCHEMA_VERSION or "noise" not in h5:
                raise InputError(path, f"not a momo noise cache of schema version {SCHEMA_VERSION}")
            length = _whole(_attribute(attrs, "length", path), "length", path, MIN_LENGTH)
            noise = _noise_array(h5["noise"], "noise", path, length)
            trajectory = None
            if "trajectory" in h5:
                data = h5["trajectory"]
                if not isinstance(data, h5py.Dataset) or data.ndim != 3 or data.shape[1:] != noise.shape:
                    raise InputError(path, f"trajectory does not match the noise's shape {noise.shape}")
                trajectory = data[()]
            bent_copies: tuple[BentCopy, ...] = ()
            if "rotations" in h5:
                copies = []
                for name, data in sorted(h5["rotations"].items(), key=lambda item: item[0]):
                    copy_length = _whole(
                        _attribute(dict(data.attrs), "length", path), f"{name} length", path, MIN_LENGTH
                    )
                    rate = _attribute(dict(data.attrs), "rate_deg_per_s", path)
                    if not isinstance(rate, (int, float, np.integer, np.floating)) or not np.isfinite(rate):
                        raise InputError(path, f"bent copy {name}: rate {rate!r} is not a number")
                    copies.append(
                        (
                            name,
                            BentCopy(
                                float(rate), _noise_array(data, f"bent copy {name}", path, copy_length), copy_length
                            ),
                        )
                    )
                bent_copies = tuple(copy for _, copy in sorted(copies, key=lambda item: _copy_index(item[0], path)))
            values = {
                name: _attribute(attrs, name, path)
                for name in ("model_hash", "normaliser_hash", "text_encoder", "prompt", "kind", "source_hash")
            }
            values["dtype"] = _attribute(attrs, "dtype", path) if "dtype" in attrs else "float32"
            steps = _whole(_attribute(attrs, "steps", path), "steps", path, 1)
            numerics = _whole(_attribute(attrs, "numerics", path), "numerics", path, 1) if "numerics" in attrs else 1
            guidance = _attribute(attrs, "guidance", path)
    except OSError as error:
        raise InputError(path, f"not a readable HDF5 noise cache ({error})") from None
    if "arrays_sha256" in attrs:
        stored = _text_attribute(attrs["arrays_sha256"], "arrays_sha256", path)
        if stored != arrays_digest(noise, [copy.noise for copy in bent_copies], trajectory):
            raise InputError(path, "damaged: its arrays do not match the checksum stored with them")
    text = {name: _text_attribute(value, name, path) for name, value in values.items()}
    if text["kind"] not in KINDS:
        raise InputError(path, f"kind {text['kind']!r}: expected {' or '.join(KINDS)}")
    if not isinstance(guidance, (int, float, np.integer, np.floating)) or not np.isfinite(guidance):
        raise InputError(path, f"guidance {guidance!r} is not a number")
    if features is not None and any(
        array.shape[1] != features for array in [noise] + [copy.noise for copy in bent_copies]
    ):
        raise InputError(path, f"noise of width {noise.shape[1]}: the model takes {features} features")
    provenance = Provenance(
        text["model_hash"], text["normaliser_hash"], text["text_encoder"], steps, text["dtype"], numerics
    )
    if expected is not None:
        for name in CHECKED:
            have, want = getattr(provenance, name), getattr(expected, name)
            if have != want:
                raise InputError(
                    path,
                    f"made with another {name.replace('_', ' ')} ({str(have)[:16]}, this run uses "
                    f"{str(want)[:16]}): invert the motion again with this model",
                )
    return NoiseRecord(
        noise=noise,
        length=length,
        prompt=text["prompt"],
        provenance=provenance,
        guidance=float(guidance),
        kind=text["kind"],
        source_hash=text["source_hash"],
        trajectory=trajectory,
        bent_copies=bent_copies,
    )


def _copy_index(name: str, path: Path) -> int:
    if not (name.startswith("copy") and name[4:].isdigit()):
        raise InputError(path, f"unexpected entry rotations/{name}")
    return int(name[4:])
