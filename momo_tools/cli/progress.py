"""Drawing the library's progress reports (`momo_tools/progress.py`) on stderr: a tqdm bar with rate and ETA on a
terminal, and on anything else (a log file, a pipe, make's output) a plain line now and then, so logs stay
readable."""

from __future__ import annotations

import shutil
import sys
import time
from typing import TextIO

from momo_tools.progress import ProgressState

LINE_EVERY_S = 10.0  # the most often a plain progress line is written; about 20 lines a task, at most 5 min apart
LINES_PER_TASK, LONGEST_GAP_S = 20, 300.0


class ProgressDisplay:
    """Bars or lines for the work in progress, one per task; `command` prefixes the plain lines."""

    def __init__(
        self,
        command: str,
        stream: TextIO | None = None,
        terminal: bool | None = None,
        line_every_s: float = LINE_EVERY_S,
    ) -> None:
        self.command = command
        self.stream = stream or sys.stderr
        self.terminal = self.stream.isatty() if terminal is None else terminal
        self.line_every_s = line_every_s
        self.bars: dict[int, object] = {}
        self.last_line: dict[int, float] = {}

    def show(self, state: ProgressState) -> None:
        if self.terminal:
            self._bar(state)
        else:
            self._line(state)

    def write(self, text: str) -> None:
        """A log line, above the bars when there are any."""
        if self.bars:
            from tqdm import tqdm

            tqdm.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()
        self.bars.clear()

    def _bar(self, state: ProgressState) -> None:
        from tqdm import tqdm

        bar = self.bars.get(state.task)
        if bar is None:
            if state.finished:
                return
            size = shutil.get_terminal_size((100, 24))  # a terminal that reports no size (tqdm would hide the bar)
            bar = self.bars[state.task] = tqdm(
                total=state.total,
                desc=f"momo {self.command}: {state.what}",
                unit=state.unit,
                file=self.stream,
                ncols=size.columns,
                nrows=size.lines,
                leave=True,
            )
        bar.update(state.done - bar.n)
        if state.finished:
            bar.close()
            del self.bars[state.task]

    def _line(self, state: ProgressState) -> None:
        now = time.monotonic()
        first = state.task not in self.last_line
        if state.finished:  # a closing line for work long enough to have had lines
            self.last_line.pop(state.task, None)
            if now - state.started >= self.line_every_s:
                self._write(state, now)
            return
        if first:
            self.last_line[state.task] = state.started  # the start is announced by the work's own log line
        elif now - self.last_line[state.task] >= self._gap(state, now):
            self.last_line[state.task] = now
            self._write(state, now)

    def _gap(self, state: ProgressState, now: float) -> float:
        """Seconds between lines: a twentieth of the work's expected time, from `line_every_s` to 5 minutes."""
        expected = (now - state.started) * state.total / state.done if state.done else 0.0
        return min(max(self.line_every_s, expected / LINES_PER_TASK), max(self.line_every_s, LONGEST_GAP_S))

    def _write(self, state: ProgressState, now: float) -> None:
        elapsed = now - state.started
        rate = state.done / elapsed if elapsed > 0 else 0.0
        share = f" ({100 * state.done / state.total:.0f}%)" if state.total else ""
        text = f"momo {self.command}: {state.what}: {state.done}/{state.total} {state.unit}s{share}"
        if state.finished or state.done >= state.total:
            text += f" in {elapsed:.0f} s"
        elif rate > 0:
            text += f", {rate:.2f} {state.unit}s/s, about {(state.total - state.done) / rate:.0f} s left"
        print(text, file=self.stream, flush=True)
