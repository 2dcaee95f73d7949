"""`momo eval mtb` end to end on a HumanML3D-layout folder made here (real motions, captions and token lines), with a
small published-layout model and the reference T2M evaluator (random weights, published layout)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import PROMPTS
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.io.humanml3d_folder import read_item
from momo_tools.io.motion_in import convert_file

DATA = Path(__file__).resolve().parent / "data"
TOKENS = {"a person walks forward slowly": "a/DET person/NOUN walk/VERB forward/ADV slowly/ADV",
          "a person walks like a chicken flapping arms": "a/DET person/NOUN walk/VERB like/ADP a/DET chicken/NOUN "
                                                         "flap/VERB arm/NOUN",
          "a person jumps up and down": "a/DET person/NOUN jump/VERB up/ADV and/CCONJ down/ADV"}


@pytest.fixture(scope="module")
def humanml3d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight test motions of 53 to 199 rows from eight different real clips, each with one whole-motion caption line
    (and a sub-clip line, which the corrected evaluation does not read)."""
    folder = tmp_path_factory.mktemp("humanml3d")
    (folder / "new_joint_vecs").mkdir()
    (folder / "texts").mkdir()
    sources = sorted((DATA / "bandai").glob("*.bvh.gz")) + [DATA / "zoo" / f"{name}.bvh.gz" for name in (
        "cmu_daz_02_01", "cmu_daz_16_01", "cmu_max_131_03", "m21_kick", "m21_walk")]
    names = []
    for index, source in enumerate(sources):
        clip = convert_file(source)[0][:199]
        name = f"{index + 1:06d}"
        np.save(folder / "new_joint_vecs" / f"{name}.npy", clip)
        prompt = PROMPTS[index % len(PROMPTS)]
        (folder / "texts" / f"{name}.txt").write_text(f"{prompt}#{TOKENS[prompt]}#0.0#0.0\n"
                                                      f"a sub-clip caption#a/DET#1.0#2.5\n")
        names.append(name)
    (folder / "test.txt").write_text("\n".join(names) + "\n")
    (folder / "pairs.json").write_text(json.dumps([[names[i], names[(i + 3) % 8]] for i in range(8)]
                                                  + [["000001", "999999"]]))
    return folder


@pytest.fixture(scope="module")
def evaluator(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("evaluator")
    (folder / "finest.tar").symlink_to(shared / "reference" / "t2m_evaluator_tiny" / "finest.tar")
    for name in ("mean", "std"):
        shutil.copy(shared / "reference" / "t2m_evaluator_stats" / f"t2m_{name}.npy", folder / f"t2m_{name}.npy")
    return folder


def run_mtb(small_published: Path, humanml3d: Path, out: Path, *extra: str, evaluator: Path | None = None,
            glove: Path | None = None):
    command = ["eval", "mtb", "--humanml3d", str(humanml3d), "--pairs", str(humanml3d / "pairs.json"), "-o", str(out),
               "--model", str(small_published / "model000000000.pt"),
               "--text-features", str(small_published / "features.npz"), "--device", "cpu", "--no-cache", *extra]
    if evaluator is not None:
        command += ["--evaluator", str(evaluator), "--glove", str(glove), "--batch", "4"]
    return CliRunner().invoke(app, command)


def test_only_whole_motion_captions_are_read(humanml3d: Path) -> None:
    item = read_item(humanml3d, "000002")
    assert [c.text for c in item.captions] == [PROMPTS[1]]
    assert item.captions[0].tokens[:3] == ("a/DET", "person/NOUN", "walk/VERB")


def test_mtb_inversion_end_to_end(small_published: Path, humanml3d: Path, evaluator: Path, shared: Path,
                                  tmp_path: Path) -> None:
    result = run_mtb(small_published, humanml3d, tmp_path / "report", evaluator=evaluator,
                     glove=shared / "reference" / "t2m_evaluator_tiny")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert (report["data"]["pairs"], report["data"]["scored"], report["data"]["test_motions"]) == (9, 8, 8)
    assert report["evaluation"].startswith("corrected")
    assert list(report["methods"]) == ["momo", "nearest neighbour", "softmax", "latent nearest neighbour",
                                       "ground truth"]
    momo, baseline, softmax, latent, truth = report["methods"].values()
    assert baseline["follower_rotation"] == 1.0, "the baseline's frames are the follower's"
    assert latent != momo, "hard attention is not MoMo's mixture"
    for row in (momo, baseline, softmax, latent):
        assert row["pairs"] == 8 and 0 <= row["leader_contact"] <= 1 and 0 <= row["follower_location"] <= 1
    for row in (momo, baseline, softmax, latent, truth):
        assert np.isfinite(row["fid"]) and row["fid"] >= 0 and row["matching_score"] > 0
        assert 0 <= row["r_precision_top1"] <= row["r_precision_top2"] <= row["r_precision_top3"] <= 1
        assert row["diversity"] > 0
    table = (tmp_path / "report" / "report.md").read_text()
    assert "| momo |" in table and "FID" in table and "8 of 9 pairs" in table


def test_mtb_is_reproducible_and_the_quirks_are_explicit(small_published: Path, humanml3d: Path,
                                                         tmp_path: Path) -> None:
    """Same seed, same figures; another seed draws other crops; --published-quirks says so and changes what the
    similarities see (padding frames count)."""
    runs = {}
    for name, extra in (("a", ()), ("b", ()), ("seed", ("--seed", "3")), ("quirks", ("--published-quirks",))):
        result = run_mtb(small_published, humanml3d, tmp_path / name, "--limit", "4", *extra)
        assert result.exit_code == 0, result.output
        runs[name] = json.loads((tmp_path / name / "report.json").read_text())
    assert runs["a"]["methods"] == runs["b"]["methods"]
    assert runs["seed"]["methods"] != runs["a"]["methods"]
    assert runs["quirks"]["evaluation"].startswith("published") and runs["quirks"]["data"]["scored"] == 4
    assert runs["quirks"]["methods"]["momo"]["leader_contact"] == runs["a"]["methods"]["momo"]["leader_contact"]
    assert runs["quirks"]["methods"]["momo"]["follower_rotation"] != runs["a"]["methods"]["momo"]["follower_rotation"]


def test_mtb_gen_mode_judges_against_the_generated_members(small_published: Path, humanml3d: Path,
                                                           tmp_path: Path) -> None:
    result = run_mtb(small_published, humanml3d, tmp_path / "gen", "--mode", "gen", "--limit", "2")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "gen" / "report.json").read_text())
    assert report["settings"]["mode"] == "gen" and report["methods"]["momo"]["pairs"] == 2
    assert report["methods"]["nearest neighbour"]["follower_rotation"] == 1.0


def test_a_folder_without_the_pairs_is_one_line(small_published: Path, tmp_path: Path) -> None:
    (tmp_path / "empty" / "new_joint_vecs").mkdir(parents=True)
    (tmp_path / "empty" / "test.txt").write_text("000001\n")
    result = CliRunner().invoke(app, ["eval", "mtb", "--humanml3d", str(tmp_path / "empty"), "-o", str(tmp_path / "r"),
                                      "--model", str(small_published / "model000000000.pt"),
                                      "--text-features", str(small_published / "features.npz"), "--device", "cpu"])
    assert result.exit_code == 1 and "holds none of the benchmark's pairs" in result.stderr
    assert result.stderr.count("\n") == 1 and not (tmp_path / "r").exists()
