"""`momo eval compare`: the committed reports of the bundled model and of v2 at step 1,250 side by side, with the
figures MODEL_CARD quotes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.errors import InputError
from momo_tools.pipeline.compare import compare_reports

DOCS = Path(__file__).resolve().parents[1] / "docs"
V1, V2 = DOCS / "default_model_eval_bandai.json", DOCS / "default_model_v2_step1250_eval_bandai.json"
V1_FOREIGN, V2_FOREIGN = (DOCS / "default_model_eval_foreign_bandai.json",
                          DOCS / "default_model_v2_step1250_eval_foreign_bandai.json")


def row(table: str, name: str) -> list[str]:
    line = next(line for line in table.splitlines() if line.startswith(f"| {name} |"))
    return [cell.strip() for cell in line.strip("|").split("|")][1:]


def test_bandai_reports_side_by_side_with_the_better_value_in_bold() -> None:
    table = compare_reports([V1, V2], ["v1", "v2"])
    assert row(table, "inversion, root-relative cm") == ["7.102", "**6.203**"]
    assert row(table, "generation floor penetration mm (real 0.0)") == ["**2.220**", "4.550"]
    assert row(table, "transfer follower rotation NN") == ["0.652", "**0.733**"]
    assert row(table, "generation skating (real 0.212)") == ["**0.283**", "**0.283**"], "a tie as printed"
    assert "v2 against v1: better on 7, worse on 2, equal on 1 of 10 ranked figures." in table


def test_foreign_reports_add_the_pairs_of_foreign_clips_and_the_long_leaders() -> None:
    """Only the settings both reports ran (v2's has path+plant alone); the 16 pairs outside Bandai's list are
    summarised from the pairs, as the older reports do not hold them."""
    table = compare_reports([V1_FOREIGN, V2_FOREIGN], ["v1", "v2"])
    assert "| none:" not in table
    assert row(table, "path+plant: the 16 pairs of foreign clips: follower rotation NN") == ["**0.423**", "0.314"]
    assert row(table, "path+plant: the 39 leaders of 6 s and more: steps within 1 (feet)") == ["**37**", "**37**"]
    assert row(table, "path+plant: pairs with steps within 1 (feet), of 76") == ["**73**", "72"]
    assert "v2 against v1: better on 3, worse on 7, equal on 1 of 11 ranked figures." in table


def test_reports_of_other_suites_or_other_data_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is a foreign report; .* is a bandai report"):
        compare_reports([V1, V2_FOREIGN])
    other = json.loads(V2.read_text())
    other["dataset"]["hash"] = "0" * 64
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "report.json").write_text(json.dumps(other))
    with pytest.raises(InputError, match="other data"):
        compare_reports([V1, tmp_path / "other"])
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(InputError, match="broken.json: unreadable"):
        compare_reports([V1, tmp_path / "broken.json"])


def test_the_command_prints_the_table_and_names_a_bad_report_in_one_line(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["eval", "compare", str(V1), str(V2)])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("| bandai figure | docs (30c67197) | docs (") and "better on 7" in result.stdout
    (tmp_path / "notes.json").write_text(json.dumps({"suite": "poetry"}))
    result = runner.invoke(app, ["eval", "compare", str(V1), str(tmp_path / "notes.json")])
    assert result.exit_code == 1 and "notes.json: not a momo eval report" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = runner.invoke(app, ["eval", "compare", str(V1)])
    assert result.exit_code == 2 and "at least two reports" in result.stderr
