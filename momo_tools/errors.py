"""Errors a user can act on: each names the file or the setting and the problem in one line.

Every one is a `MomoError`; the command line shows those as one line and lets any other exception (a bug) raise
with its traceback. The library names what is missing or wrong in its own terms (`needs`, `setting`: keyword
arguments such as "distilbert" or "device"); the command line turns those into its options (`cli/common.py`).
"""

from __future__ import annotations

from pathlib import Path


class MomoError(Exception):
    """A problem with what the user gave (a file, a setting, a missing piece), said so that they can act on it."""


class InputError(MomoError):
    """A user's input file cannot be used; `needs` names a setting that would make it usable, if one would."""

    def __init__(self, path: str | Path, problem: str, needs: str | None = None) -> None:
        self.path = Path(path)
        self.problem = problem
        self.needs = needs
        super().__init__(f"{path}: {problem}")


class MissingInput(MomoError):
    """Something the work needs was not given (a text encoder's files, the model); `needs` names the setting."""

    def __init__(self, problem: str, needs: str) -> None:
        self.problem = problem
        self.needs = needs
        super().__init__(problem)


class SettingError(MomoError):
    """A setting has a value that cannot be used: `setting` names it, `value` is what was given."""

    def __init__(self, setting: str, value: object, problem: str) -> None:
        self.setting, self.value, self.problem = setting, value, problem
        super().__init__(f"{setting} {value!r}: {problem}")


class CodecError(MomoError):
    """Joints or features the HumanML3D codec cannot encode or decode (a wrong shape, too few frames, NaN)."""
