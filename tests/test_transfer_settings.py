"""A transfer's settings are refused when they are made: every field of `TransferMethod`, `OutputFiles` and
`TransferSettings` checks its value, and `momo transfer` refuses a bad one before any model loads."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.errors import SettingError
from momo_tools.pipeline.transfer.settings import OutputFiles, TransferMethod, TransferSettings
from tests.conftest import REPO

BAD_METHOD = [
    ("guidance", math.nan),
    ("guidance", math.inf),
    ("guidance", "2.5"),
    ("guidance", True),
    ("window", "1:-1"),
    ("direction", "sideways"),
    ("direction", "Path"),
    ("bend_rates", [0.0, 45.0]),
    ("bend_rates", (0.0, math.nan)),
    ("bend_rates", (0.0, "45")),
    ("followers_per_prompt", 0),
    ("followers_per_prompt", 1.5),
    ("followers_per_prompt", True),
    ("plant", "yes"),
    ("plant", 1),
    ("lock_by", "leaders"),
    ("transfer_steps", 1),
    ("transfer_steps", 50.0),
    ("transfer_steps", True),
    ("lock_by", None),
    ("smooth", -1.0),
    ("smooth", math.nan),
    ("smooth", math.inf),
]
SETTING_NAMES = {"bend_rates": "rates"}  # the setting an error names: the command line's option


@pytest.mark.parametrize(("field", "value"), BAD_METHOD)
def test_a_bad_method_value_is_refused_naming_its_setting(field: str, value: object) -> None:
    with pytest.raises(SettingError) as refused:
        TransferMethod(**{field: value})
    assert refused.value.setting == SETTING_NAMES.get(field, field)


def test_every_method_field_has_a_refused_value() -> None:
    assert {f.name for f in fields(TransferMethod)} == {field for field, _ in BAD_METHOD}


@pytest.mark.parametrize("field", [f.name for f in fields(OutputFiles)])
def test_an_output_file_flag_must_be_a_bool(field: str) -> None:
    with pytest.raises(SettingError) as refused:
        OutputFiles(**{field: "yes"})
    assert refused.value.setting == field


@pytest.mark.parametrize("rows", [1, 0, "64", True])
def test_a_batch_holds_a_member_and_an_output(rows: object) -> None:
    with pytest.raises(SettingError) as refused:
        TransferSettings(batch_rows=rows)  # type: ignore[arg-type]
    assert refused.value.setting == "batch"


def test_the_defaults_are_the_commands() -> None:
    method = TransferMethod()
    assert (method.direction, method.lock_by, method.plant, method.smooth, method.guidance) == (
        "path",
        "leader",
        True,
        0.75,
        2.5,
    )


@pytest.mark.parametrize(
    ("option", "value", "named"),
    [
        ("--direction", "sideways", "--direction"),
        ("--lock-by", "leaders", "--lock-by"),
        ("--smooth", "-1", "--smooth"),
        ("--guidance", "nan", "--guidance"),
        ("--followers-per-prompt", "0", "--followers-per-prompt"),
        ("--batch", "1", "--batch"),
        ("--rates", "fast", "--rates"),
        ("--length", "0", "--length"),
        ("--layers", "5:2", "--layers"),
    ],
)
def test_momo_transfer_refuses_a_bad_setting_before_any_model_loads(
    tmp_path, monkeypatch, option, value, named
) -> None:
    def no_model(*args, **kwargs):
        raise AssertionError("the model was opened")

    monkeypatch.setattr("momo_tools.cli.options.open_runtime_from", no_model)
    walk = str(REPO / "examples" / "cmu" / "walk.bvh")
    extra = ["--rotations"] if option == "--rates" else []
    result = CliRunner().invoke(
        app, ["transfer", "--leader", walk, "--follower", walk, "-o", str(tmp_path / "out.npy"), option, value, *extra]
    )
    assert result.exit_code in (1, 2), result.output
    assert named in result.output and "the model was opened" not in str(result.exception or "")
    assert not list(tmp_path.iterdir())
