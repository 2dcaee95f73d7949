"""Every command's outputs on the examples are byte for byte what `tests/data/output_digests.json` records: a
refactoring that changes a number, a sidecar key or a file's layout shows here (see tests/output_digests.py for how
the record is made, and when to make it again)."""

from __future__ import annotations

import json

import pytest

from tests.output_digests import RECORD, run_commands


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, str]]:
    return run_commands(tmp_path_factory.mktemp("outputs"))


@pytest.mark.parametrize("command", list(json.loads(RECORD.read_text())))
def test_outputs_are_byte_identical(outputs: dict[str, dict[str, str]], command: str) -> None:
    recorded = json.loads(RECORD.read_text())[command]
    assert outputs[command]["exit"] == "0", command
    changed = [name for name, value in recorded.items() if outputs[command].get(name) != value]
    assert not changed, f"{command}: {', '.join(changed)} differ from the record"
