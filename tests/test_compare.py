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

DOCS = Path(__file__).resolve().parent / "data" / "reports"  # v1 and v2 at 1,250 steps, as they were in docs/
V1, V2 = DOCS / "default_model_eval_bandai.json", DOCS / "default_model_v2_step1250_eval_bandai.json"
V1_FOREIGN, V2_FOREIGN = (
    DOCS / "default_model_eval_foreign_bandai.json",
    DOCS / "default_model_v2_step1250_eval_foreign_bandai.json",
)


def row(table: str, name: str) -> list[str]:
    line = next(line for line in table.splitlines() if line.startswith(f"| {name} |"))
    return [cell.strip() for cell in line.strip("|").split("|")][1:]


def test_bandai_reports_side_by_side_with_the_better_value_in_bold() -> None:
    table = compare_reports([V1, V2], ["v1", "v2"])
    assert row(table, "inversion, root-relative cm") == ["7.102", "**6.203**", ""], "no per-clip errors to pair"
    assert row(table, "generation floor penetration mm (real 0.0)") == ["**2.220**", "4.550", ""]
    assert row(table, "generation skating (real 0.212)") == ["**0.283**", "**0.283**", ""], "a tie as printed"
    assert row(table, "transfer follower rotation NN") == ["0.652", "**0.733**", "+0.0813 (-0.0185, +0.188)"]
    assert row(table, "transfer skating") == ["0.429", "**0.285**", "-0.144 (-0.224, -0.0693)"]
    assert (
        "v2 against v1: better on 7 (1 beyond the pairs' 95 % interval), worse on 2 (1 beyond it), equal on 1 of "
        "10 ranked figures." in table
    )


def test_foreign_reports_add_the_pairs_of_foreign_clips_and_the_long_leaders() -> None:
    """Only the settings both reports ran (v2's has path+plant alone); the 16 pairs outside Bandai's list are
    summarised from the pairs, as the older reports do not hold them."""
    table = compare_reports([V1_FOREIGN, V2_FOREIGN], ["v1", "v2"])
    assert "| none:" not in table
    assert row(table, "path+plant: the 16 pairs of foreign clips: follower rotation NN")[:2] == ["**0.423**", "0.314"]
    assert row(table, "path+plant: the 39 leaders of 6 s and more: steps within 1 (feet)")[:2] == ["**37**", "**37**"]
    assert row(table, "path+plant: pairs with steps within 1 (feet), of 76") == ["**73**", "72", "-1 (-5, +2)"]
    assert (
        "v2 against v1: better on 3 (1 beyond the pairs' 95 % interval), worse on 7 (3 beyond it), equal on 1 of "
        "11 ranked figures." in table
    )


def test_the_paired_interval_separates_a_systematic_change_from_the_pairs_spread() -> None:
    """The 16 foreign pairs' follower similarity fell by 0.11, but its interval holds 0 (per-pair values of 0 or
    1 swing); BVH jitter rose on most pairs, an interval clear of 0. The foreign figures match their report's own
    summaries where the report has them."""
    table = compare_reports([V1_FOREIGN, V2_FOREIGN], ["v1", "v2"])
    rotation = row(table, "path+plant: the 16 pairs of foreign clips: follower rotation NN")[2]
    low, high = (float(x) for x in rotation.split("(")[1].rstrip(")").split(","))
    assert low < 0 < high
    jitter = row(table, "path+plant: jitter m/s³, BVH")[2]
    assert float(jitter.split("(")[1].split(",")[0]) > 0
    summary = json.loads(V1_FOREIGN.read_text())["summary"]["path+plant"]
    assert row(table, "path+plant: jitter m/s³, BVH")[0] == f"**{summary['jitter_bvh_m_s3']:.1f}**"
    assert row(table, "path+plant: leader contact, labels")[0] == f"{summary['leader_contact']:.3f}"


def test_reports_of_other_suites_or_other_data_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is a foreign report; .* is a bandai report"):
        compare_reports([V1, V2_FOREIGN])
    other = json.loads(V2.read_text())
    other["dataset"]["hash"] = "0" * 64
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "report.json").write_text(json.dumps(other))
    with pytest.raises(InputError, match="other data"):
        compare_reports([V1, tmp_path / "other"])
    del other["transfer"]
    (tmp_path / "other" / "report.json").write_text(
        json.dumps(other | {"dataset": json.loads(V1.read_text())["dataset"]})
    )
    with pytest.raises(InputError, match="an incomplete bandai report \\(no 'transfer'\\)"):
        compare_reports([V1, tmp_path / "other"])
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(InputError, match="broken.json: unreadable"):
        compare_reports([V1, tmp_path / "broken.json"])


def test_the_command_prints_the_table_and_names_a_bad_report_in_one_line(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["eval", "compare", str(V1), str(V2)])
    assert result.exit_code == 0, result.output
    assert (
        result.stdout.startswith("| bandai figure | reports (30c67197) | reports (") and "better on 7" in result.stdout
    )
    (tmp_path / "notes.json").write_text(json.dumps({"suite": "poetry"}))
    result = runner.invoke(app, ["eval", "compare", str(V1), str(tmp_path / "notes.json")])
    assert result.exit_code == 1 and "notes.json: not a momo eval report" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = runner.invoke(app, ["eval", "compare", str(V1)])
    assert result.exit_code == 2 and "at least two reports" in result.stderr
