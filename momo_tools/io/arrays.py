"""Numeric arrays from `.npy` and `.npz` files, checked before anything is allocated for them.

A `.npy` header states its shape; numpy allocates what the header claims before it reads, so a 4 KB file claiming
10^12 rows asks for terabytes. Here the claim is compared with the bytes the file really holds first, pickled,
string and structured dtypes are refused, and an `.npz` is read member by member against its zip directory.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError

NUMERIC_KINDS = "biuf"  # bool, signed and unsigned integers, floats
MAX_NPZ_BYTES = 2 << 30  # decompressed size of all members an .npz may claim


def _header(handle, path: Path, kinds: str = NUMERIC_KINDS) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, bytes the data needs) from an open `.npy` stream positioned at its start."""
    try:
        version = np.lib.format.read_magic(handle)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = read_header(handle)
    except (ValueError, OSError, SyntaxError, TypeError) as error:
        raise InputError(path, f"not a readable .npy array ({error})") from None
    if dtype.hasobject or dtype.kind not in kinds or dtype.fields is not None:
        raise InputError(path, f"holds {dtype} data; a motion is numbers (float or integer arrays)")
    return tuple(shape), dtype, int(np.prod(shape, dtype=np.int64)) * dtype.itemsize


def load_npy(path: str | Path) -> np.ndarray:
    """A numeric array from a `.npy` file whose header agrees with its size."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            shape, dtype, needed = _header(handle, path)
            available = path.stat().st_size - handle.tell()
            if needed > available:
                raise InputError(
                    path,
                    f"truncated .npy: its header claims shape {shape} ({needed:,} bytes of "
                    f"{dtype}) but it holds {available:,} bytes",
                )
            return np.load(path, allow_pickle=False)
    except InputError:
        raise
    except OSError as error:
        raise InputError(path, f"cannot read: {error.strerror or error}") from None
    except ValueError as error:
        raise InputError(path, f"not a readable .npy array ({error})") from None


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of an `.npz`: numbers or text, never pickled objects,
    each checked against the zip directory's sizes, and the whole bounded by MAX_NPZ_BYTES."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            members = [info for info in archive.infolist() if info.filename.endswith(".npy")]
            if sum(info.file_size for info in members) > MAX_NPZ_BYTES:
                raise InputError(path, f"its arrays unpack to more than {MAX_NPZ_BYTES >> 30} GiB")
            for info in members:
                name = info.filename[: -len(".npy")]
                with archive.open(info) as handle:
                    shape, dtype, needed = _header(handle, Path(f"{path}:{name}"), NUMERIC_KINDS + "US")
                    if needed > info.file_size:
                        raise InputError(
                            path, f"array {name!r} claims shape {shape} but the file holds {info.file_size:,} bytes"
                        )
                    handle.seek(0)
                    arrays[name] = np.lib.format.read_array(handle, allow_pickle=False)
    except InputError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as error:
        raise InputError(path, f"not a readable .npz ({error})") from None
    return arrays
