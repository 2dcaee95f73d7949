"""The tensors of a TorchScript archive (OpenAI's `ViT-B-32.pt`), read as data: no TorchScript code runs.

`torch.jit.load` executes the archive's code and its pickles admit any global, so an untrusted file could run
anything. The archive is a zip holding `data.pkl` (the module tree, pickled) and `data/<key>` (raw storages). Here
`data.pkl` is read with an unpickler that admits only the tensor rebuild functions, storage types and plain
containers, and stands in an inert record for every scripted module class; the tensors are then collected by their
attribute paths, as `state_dict()` names them.
"""

from __future__ import annotations

import pickle
import zipfile
from collections import OrderedDict
from pathlib import Path

import torch

from momo_tools.errors import InputError


class _Module:
    """An inert stand-in for a scripted module: it only keeps the attributes the pickle gives it."""

    def __init__(self, *args) -> None:
        self.attributes: dict = {}

    def __setstate__(self, state) -> None:
        if isinstance(state, dict):
            self.attributes = state


def _rebuild_tensor(
    storage: torch.Tensor, offset: int, size, stride, requires_grad=False, hooks=None, metadata=None
) -> torch.Tensor:
    return storage.as_strided(tuple(size), tuple(stride), offset)


def _rebuild_parameter(data: torch.Tensor, requires_grad=False, hooks=None, *rest) -> torch.Tensor:
    return data


def _identity(value, *rest):
    return value


_FUNCTIONS = {
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
    ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
    ("collections", "OrderedDict"): OrderedDict,
    ("torch.jit._pickle", "restore_type_tag"): _identity,
    ("torch.jit._pickle", "build_intlist"): _identity,
    ("torch.jit._pickle", "build_doublelist"): _identity,
    ("torch.jit._pickle", "build_boollist"): _identity,
    ("torch.jit._pickle", "build_tensorlist"): _identity,
}
_STORAGES = {
    f"{name}Storage": dtype
    for name, dtype in (
        ("Float", torch.float32),
        ("Half", torch.float16),
        ("Double", torch.float64),
        ("BFloat16", torch.bfloat16),
        ("Long", torch.int64),
        ("Int", torch.int32),
        ("Short", torch.int16),
        ("Char", torch.int8),
        ("Byte", torch.uint8),
        ("Bool", torch.bool),
    )
}


class _Storage:
    def __init__(self, dtype: torch.dtype) -> None:
        self.dtype = dtype


class _DataUnpickler(pickle.Unpickler):
    def __init__(self, handle, archive: zipfile.ZipFile, prefix: str, path: Path) -> None:
        super().__init__(handle)
        self.archive, self.prefix, self.path = archive, prefix, path

    def find_class(self, module: str, name: str):
        if module.startswith("__torch__"):
            return _Module
        if (module, name) in _FUNCTIONS:
            return _FUNCTIONS[(module, name)]
        if module == "torch" and name in _STORAGES:
            return _Storage(_STORAGES[name])
        raise InputError(
            self.path, f"holds a pickled {module}.{name}, which a weights file never needs: refused (it could run code)"
        )

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) >= 3 and pid[0] == "storage" and isinstance(pid[1], _Storage)):
            raise InputError(self.path, f"unexpected storage reference {pid!r:.60}")
        data = self.archive.read(f"{self.prefix}data/{pid[2]}")
        return torch.frombuffer(bytearray(data), dtype=pid[1].dtype) if data else torch.empty(0, dtype=pid[1].dtype)


def _collect(node, prefix: str, out: dict[str, torch.Tensor]) -> None:
    if isinstance(node, _Module):
        for name, value in node.attributes.items():
            _collect(value, f"{prefix}{name}.", out)
    elif isinstance(node, torch.Tensor):
        out[prefix[:-1]] = node


def is_torchscript(path: str | Path) -> bool:
    try:
        with zipfile.ZipFile(path) as archive:
            return any(name.endswith("/data.pkl") for name in archive.namelist()) and any(
                "/code/" in name for name in archive.namelist()
            )
    except (zipfile.BadZipFile, OSError):
        return False


def read_torchscript_tensors(path: str | Path) -> dict[str, torch.Tensor]:
    """{attribute path: tensor} of every parameter and buffer in a TorchScript archive, without running it."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = [name for name in archive.namelist() if name.endswith("/data.pkl") and name.count("/") == 1]
            if not names:
                raise InputError(path, "not a TorchScript archive (no data.pkl)")
            prefix = names[0][: -len("data.pkl")]
            with archive.open(names[0]) as handle:
                root = _DataUnpickler(handle, archive, prefix, path).load()
    except (zipfile.BadZipFile, pickle.UnpicklingError, EOFError, KeyError, ValueError, TypeError) as error:
        if isinstance(error, InputError):
            raise
        raise InputError(path, f"not a readable TorchScript archive ({type(error).__name__}: {error})") from None
    tensors: dict[str, torch.Tensor] = {}
    _collect(root, "", tensors)
    return {name: tensor.clone() for name, tensor in tensors.items()}
