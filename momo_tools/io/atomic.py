"""Writing files so that an interrupted run never leaves one that looks valid: write a temporary name, rename.

Temporary files are named `.<name>.<pid>.<random>.part<suffix>` beside the target (temporary folders
`.<name>.<pid>.<random>.part`, a replaced folder moved aside `.<name>.<pid>.<random>.old`), so a later run can tell
the parts a killed process left behind (its pid is gone) from those of a process still writing, and remove them. The
renamed file gets the mode a plain `open()` would give it (0666 less the umask), not mkstemp's 0600.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np

from momo_tools.errors import MomoError

_PART = re.compile(r"^\..+\.(\d+)\.[^.]+\.part(\.[A-Za-z0-9]+)?$")
_FOLDER_PART = re.compile(r"^\..+\.(\d+)\.[^.]+\.(part|old)$")
_umask_lock = threading.Lock()


def _umask() -> int:
    with _umask_lock:  # the umask can only be read by setting it
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def _plain_mode() -> int:
    """The mode `open(path, 'w')` gives a new file: 0666 less the process umask."""
    return 0o666 & ~_umask()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_parts(folder: str | Path) -> list[Path]:
    """Delete the temporary files and folders in `folder` whose writing process no longer exists; returns what was
    removed."""
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        is_folder = entry.is_dir(follow_symlinks=False)
        match = (_FOLDER_PART if is_folder else _PART).match(entry.name)
        if not match or not (is_folder or entry.is_file(follow_symlinks=False)) or _pid_alive(int(match.group(1))):
            continue
        try:
            if is_folder:
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def _temporary_path(path: str | Path, suffix: str = "") -> Path:
    """A new empty temporary file beside `path` (created, so no other writer can take the name)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=f".part{suffix}", dir=path.parent)
    os.close(handle)
    return Path(tmp)


def _publish(tmp: Path, path: str | Path) -> None:
    """Give `tmp` the plain mode and rename it onto `path`."""
    os.chmod(tmp, _plain_mode())
    os.replace(tmp, path)


def write_failure(path: str | Path, error: OSError) -> OSError:
    """The error of a failed write, naming the output (not its temporary file), e.g. when the disk is full."""
    reason = error.strerror or (f"short write, the disk may be full ({error})" if str(error) else "write failed")
    return OSError(error.errno, reason, str(path))


def write_atomically(path: str | Path, write: Callable[[Path], object], suffix: str = "") -> None:
    """Call `write(tmp)` on a temporary file beside `path`, then rename it onto `path`."""
    try:
        tmp = _temporary_path(path, suffix)
    except OSError as error:
        raise write_failure(path, error) from None
    try:
        write(tmp)
        _publish(tmp, path)
    except OSError as error:
        tmp.unlink(missing_ok=True)
        raise write_failure(path, error) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_folder_atomically(folder: str | Path, write: Callable[[Path], None]) -> None:
    """Call `write(tmp)` on a new temporary folder beside `folder`, then put it in `folder`'s place: a reader sees
    the old folder or the new one, never a half-written one (an old folder is moved aside, then removed)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_parts(folder.parent)  # a killed write's temporary folder
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.{os.getpid()}.", suffix=".part", dir=folder.parent))
    try:
        write(tmp)
        os.chmod(tmp, 0o777 & ~_umask())  # what mkdir gives, not mkdtemp's 0700
        old = None
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.{os.getpid()}.", suffix=".old", dir=folder.parent))
            os.replace(folder, old)
        os.replace(tmp, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as error:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_failure(folder, error) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def save_npy(path: str | Path, array: np.ndarray) -> None:
    if not np.all(np.isfinite(array)):
        raise MomoError(f"{path}: refusing to write an array that holds NaN or inf")

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            np.save(handle, array)

    write_atomically(path, write)


def save_text(path: str | Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text))
