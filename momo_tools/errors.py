"""Errors a user can act on: each names the file or the setting and the problem in one line.

The library names what is missing or wrong in its own terms (`needs`, `setting`: keyword arguments such as
"distilbert" or "device"); the command line turns those into its options (`cli/common.py`).
"""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """A user's input file cannot be used; `needs` names a setting that would make it usable, if one would."""

    def __init__(self, path: str | Path, problem: str, needs: str | None = None) -> None:
        self.path = Path(path)
        self.problem = problem
        self.needs = needs
        super().__init__(f"{path}: {problem}")


class MissingInput(ValueError):
    """Something the work needs was not given (a text encoder's files, the model); `needs` names the setting."""

    def __init__(self, problem: str, needs: str) -> None:
        self.problem = problem
        self.needs = needs
        super().__init__(problem)


class SettingError(ValueError):
    """A setting has a value that cannot be used: `setting` names it, `value` is what was given."""

    def __init__(self, setting: str, value: object, problem: str) -> None:
        self.setting, self.value, self.problem = setting, value, problem
        super().__init__(f"{setting} {value!r}: {problem}")
