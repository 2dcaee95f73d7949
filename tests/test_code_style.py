"""The code holds the project's own rules: ruff's lint and format check over the package, tests and benchmarks, and
mypy over the math layers (motion, model, diffusion, transfer), as configured in pyproject.toml."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO

CHECKS = {
    "ruff lint": [sys.executable, "-m", "ruff", "check", "momo_tools", "tests", "benchmarks"],
    "ruff format": [sys.executable, "-m", "ruff", "format", "--check", "momo_tools", "tests", "benchmarks"],
    "mypy": [sys.executable, "-m", "mypy"],
}


@pytest.mark.parametrize(
    "check", [pytest.param(name, marks=pytest.mark.slow) if name == "mypy" else name for name in CHECKS]
)
def test_the_code_passes(check: str) -> None:
    result = subprocess.run(CHECKS[check], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"{check}:\n{result.stdout[-4000:]}{result.stderr[-2000:]}"
