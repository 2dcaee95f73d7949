"""The `momo` console entry point (`cli/main.py:run`) ends the process as soon as its output is flushed: what it
prints and its exit status must be the app's, whether the command succeeds, fails or is misused."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from momo_tools import __version__
from momo_tools.cli.main import app

FIXTURE = Path(__file__).parent / "data" / "humanml3d" / "new_joint_vecs" / "012314.npy"


def _momo(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "momo_tools.cli.main", *args], capture_output=True, text=True, timeout=300
    )


def test_a_command_prints_everything_and_exits_0() -> None:
    assert _momo("--version").stdout == f"momo {__version__}\n"
    done = _momo("info", str(FIXTURE))
    expected = CliRunner().invoke(app, ["info", str(FIXTURE)])
    assert done.returncode == 0 and expected.exit_code == 0
    assert done.stdout == expected.stdout and len(done.stdout.splitlines()) > 3, "piped output flushed whole"


def test_a_usage_error_and_a_failure_keep_their_exit_status(tmp_path: Path) -> None:
    misused = _momo("transfer", "--leader", str(FIXTURE), "--follower", str(FIXTURE), "-o", "x.npy", "--steps", "a")
    assert misused.returncode == 2 and "--steps" in misused.stderr
    missing = tmp_path / "missing.bvh"
    failed = _momo("convert", str(missing), "-o", str(tmp_path / "out.npy"))
    assert failed.returncode == 1 and str(missing) in failed.stderr and len(failed.stderr.splitlines()) == 1
