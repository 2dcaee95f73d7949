"""Progress of long work, reported by the library and drawn by whoever listens.

The library only says how far it is: `with progress("inverting 3 motions", 100, "step") as advance: ... advance()`.
Each report is a log record of the `momo_tools.progress` logger carrying a `progress` attribute (a `ProgressState`),
so nothing is drawn unless a handler is attached: the command line draws a bar on a terminal and plain periodic
lines otherwise (`cli/progress.py`); a script or a test can attach its own.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

log = logging.getLogger(__name__)
_tasks = itertools.count(1)


@dataclass(frozen=True)
class ProgressState:
    task: int  # tells one piece of work from another (a batch inside an evaluation, say)
    what: str
    done: int
    total: int
    unit: str
    started: float  # time.monotonic() when the work began
    finished: bool = False


@contextmanager
def progress(what: str, total: int, unit: str = "step") -> Iterator[Callable[[int], None]]:
    """Report `total` units of work as they are done: the body calls `advance(n=1)`; leaving the block reports the
    work finished (also when it fails, so no bar is left hanging)."""
    state = ProgressState(next(_tasks), what, 0, max(int(total), 0), unit, time.monotonic())
    _report(state)

    def advance(count: int = 1) -> None:
        nonlocal state
        state = replace(state, done=min(state.done + count, state.total))
        _report(state)

    try:
        yield advance
    finally:
        _report(replace(state, finished=True))


def _report(state: ProgressState) -> None:
    if log.isEnabledFor(logging.INFO):
        log.info("%s", state.what, extra={"progress": state})
