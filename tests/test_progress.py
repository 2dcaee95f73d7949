"""How the command line draws progress: plain lines with rate and time left in a log, a bar on a terminal."""

from __future__ import annotations

import io
import time

from momo_tools.cli.progress import ProgressDisplay
from momo_tools.progress import ProgressState


def test_plain_lines_say_how_far_how_fast_and_how_long() -> None:
    stream = io.StringIO()
    display = ProgressDisplay("invert", stream, terminal=False, line_every_s=0.0)
    started = time.monotonic() - 40.0  # 40 s into the work
    display.show(ProgressState(1, "inverting 3 motion(s)", 0, 100, "step", started))
    display.show(ProgressState(1, "inverting 3 motion(s)", 40, 100, "step", started))
    display.show(ProgressState(1, "inverting 3 motion(s)", 100, 100, "step", started, finished=True))
    lines = stream.getvalue().splitlines()
    assert lines[0] == "momo invert: inverting 3 motion(s): 40/100 steps (40%), 1.00 steps/s, about 60 s left"
    assert lines[1] == "momo invert: inverting 3 motion(s): 100/100 steps (100%) in 40 s"
    assert len(lines) == 2, "the start is not a line of its own"


def test_short_work_writes_no_lines_and_lines_are_spaced() -> None:
    stream = io.StringIO()
    display = ProgressDisplay("transfer", stream, terminal=False)  # lines at least 10 s apart
    started = time.monotonic()
    for done in range(101):
        display.show(ProgressState(7, "transferring", done, 100, "step", started))
    display.show(ProgressState(7, "transferring", 100, 100, "step", started, finished=True))
    assert stream.getvalue() == ""


def test_a_terminal_gets_a_bar_and_log_lines_above_it() -> None:
    stream = io.StringIO()
    display = ProgressDisplay("train", stream, terminal=True)
    started = time.monotonic()
    display.show(ProgressState(3, "training", 0, 50, "step", started))
    display.show(ProgressState(3, "training", 25, 50, "step", started))
    display.write("momo train: step 25 loss 0.5")
    display.show(ProgressState(3, "training", 50, 50, "step", started, finished=True))
    text = stream.getvalue()
    assert "momo train: training:" in text and "25/50" in text and "50/50" in text and "step/s" in text
    assert "momo train: step 25 loss 0.5\n" in text
    assert display.bars == {}
