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
from momo_tools.io.humanml3d_folder import containing, read_item, read_published_items
from momo_tools.io.motion_in import convert_file
from momo_tools.pipeline.compare import compare_reports

pytestmark = pytest.mark.slow  # the MTB suite end to end, on a small model

DATA = Path(__file__).resolve().parent / "data"
TOKENS = {
    "a person walks forward slowly": "a/DET person/NOUN walk/VERB forward/ADV slowly/ADV",
    "a person walks like a chicken flapping arms": "a/DET person/NOUN walk/VERB like/ADP a/DET chicken/NOUN "
    "flap/VERB arm/NOUN",
    "a person jumps up and down": "a/DET person/NOUN jump/VERB up/ADV and/CCONJ down/ADV",
}


@pytest.fixture(scope="module")
def humanml3d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight test motions of 53 to 199 rows from eight different real clips, each with one whole-motion caption line
    (and a sub-clip line, which the corrected evaluation does not read)."""
    folder = tmp_path_factory.mktemp("humanml3d")
    (folder / "new_joint_vecs").mkdir()
    (folder / "texts").mkdir()
    sources = sorted((DATA / "bandai").glob("*.bvh.gz")) + [
        DATA / "zoo" / f"{name}.bvh.gz"
        for name in ("cmu_daz_02_01", "cmu_daz_16_01", "cmu_max_131_03", "m21_kick", "m21_walk")
    ]
    names = []
    for index, source in enumerate(sources):
        clip = convert_file(source)[0][:199]
        name = f"{index + 1:06d}"
        np.save(folder / "new_joint_vecs" / f"{name}.npy", clip)
        prompt = PROMPTS[index % len(PROMPTS)]
        (folder / "texts" / f"{name}.txt").write_text(
            f"{prompt}#{TOKENS[prompt]}#0.0#0.0\na sub-clip caption#a/DET#1.0#2.5\n"
        )
        names.append(name)
    (folder / "test.txt").write_text("\n".join(names) + "\n")
    (folder / "pairs.json").write_text(
        json.dumps([[names[i], names[(i + 3) % 8]] for i in range(8)] + [["000001", "999999"]])
    )
    return folder


@pytest.fixture(scope="module")
def evaluator(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("evaluator")
    (folder / "finest.tar").symlink_to(shared / "reference" / "t2m_evaluator_tiny" / "finest.tar")
    for name in ("mean", "std"):
        shutil.copy(shared / "reference" / "t2m_evaluator_stats" / f"t2m_{name}.npy", folder / f"t2m_{name}.npy")
    return folder


def run_mtb(
    small_published: Path,
    humanml3d: Path,
    out: Path,
    *extra: str,
    evaluator: Path | None = None,
    glove: Path | None = None,
):
    command = [
        "eval",
        "mtb",
        "--humanml3d",
        str(humanml3d),
        "--pairs",
        str(humanml3d / "pairs.json"),
        "-o",
        str(out),
        "--model",
        str(small_published / "model000000000.pt"),
        "--text-features",
        str(small_published / "features.npz"),
        "--device",
        "cpu",
        "--no-cache",
        *extra,
    ]
    if evaluator is not None:
        command += ["--evaluator", str(evaluator), "--glove", str(glove), "--batch", "4"]
    return CliRunner().invoke(app, command)


def test_only_whole_motion_captions_are_read(humanml3d: Path) -> None:
    item = read_item(humanml3d, "000002")
    assert [c.text for c in item.captions] == [PROMPTS[1]]
    assert item.captions[0].tokens[:3] == ("a/DET", "person/NOUN", "walk/VERB")


def test_mtb_inversion_end_to_end(
    small_published: Path, humanml3d: Path, evaluator: Path, shared: Path, tmp_path: Path
) -> None:
    result = run_mtb(
        small_published,
        humanml3d,
        tmp_path / "report",
        evaluator=evaluator,
        glove=shared / "reference" / "t2m_evaluator_tiny",
    )
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert (report["data"]["pairs"], report["data"]["scored"], report["data"]["test_motions"]) == (9, 8, 8)
    assert report["evaluation"].startswith("corrected")
    assert list(report["methods"]) == [
        "momo",
        "nearest neighbour",
        "softmax",
        "latent nearest neighbour",
        "ground truth",
    ]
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
    rows = report["pairs_figures"]
    assert len(rows) == 8 * 4 and {r["method"] for r in rows} == set(report["methods"]) - {"ground truth"}
    assert momo["follower_rotation"] == pytest.approx(
        np.mean([r["follower_rotation"] for r in rows if r["method"] == "momo"])
    )
    pictures = report["pictures"]
    assert (tmp_path / "report" / pictures["plot"]).is_file() and "](pairs.png)" in table
    assert len(pictures["best"]) == len(pictures["worst"]) == 3
    assert all((tmp_path / "report" / entry["gif"]).is_file() for entry in pictures["best"] + pictures["worst"])


def test_mtb_is_reproducible_and_the_quirks_are_explicit(
    small_published: Path, humanml3d: Path, tmp_path: Path
) -> None:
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
    same = compare_reports([tmp_path / "a", tmp_path / "b"], ["a", "b"])
    assert (
        "b against a: better on 0 (0 beyond the pairs' 95 % interval), worse on 0 (0 beyond it), equal on 4 of 4 "
        "ranked figures." in same
    )
    assert "+0 (+0, +0)" in same, "identical runs differ by nothing on every pair"
    seeds = compare_reports([tmp_path / "a", tmp_path / "seed"], ["a", "seed"])
    contact = runs["seed"]["methods"]["momo"]["leader_contact"]
    assert "| leader contact | " in seeds and f"{contact:.3f}" in seeds.split("| leader contact |")[1].splitlines()[0]


def test_mtb_gen_mode_judges_against_the_generated_members(
    small_published: Path, humanml3d: Path, tmp_path: Path
) -> None:
    result = run_mtb(small_published, humanml3d, tmp_path / "gen", "--mode", "gen", "--limit", "2")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "gen" / "report.json").read_text())
    assert report["settings"]["mode"] == "gen" and report["methods"]["momo"]["pairs"] == 2
    assert report["methods"]["nearest neighbour"]["follower_rotation"] == 1.0
    sidecar = json.loads((tmp_path / "gen" / "outputs" / "pair000.json").read_text())
    assert sidecar["leader"]["kind"] == sidecar["follower"]["kind"] == "generated" and sidecar["guidance"] == 2.5
    leader = np.load(tmp_path / "gen" / "outputs" / "pair000.leader.npy")
    assert leader.shape == (sidecar["frames"], 263) and np.isfinite(leader).all()
    assert np.load(tmp_path / "gen" / "outputs" / "pair000.follower.npy").shape[1] == 263


def test_a_folder_without_the_pairs_is_one_line(small_published: Path, tmp_path: Path) -> None:
    (tmp_path / "empty" / "new_joint_vecs").mkdir(parents=True)
    (tmp_path / "empty" / "test.txt").write_text("000001\n")
    result = CliRunner().invoke(
        app,
        [
            "eval",
            "mtb",
            "--humanml3d",
            str(tmp_path / "empty"),
            "-o",
            str(tmp_path / "r"),
            "--model",
            str(small_published / "model000000000.pt"),
            "--text-features",
            str(small_published / "features.npz"),
            "--device",
            "cpu",
        ],
    )
    assert result.exit_code == 1 and "holds none of the benchmark's pairs" in result.stderr
    assert result.stderr.count("\n") == 1 and not (tmp_path / "r").exists()


def test_the_published_listing_cuts_sub_clips_sorts_by_length_and_resolves_by_substring(
    humanml3d: Path, tmp_path: Path
) -> None:
    """The published loader's listing: sub-clips of 40-199 rows (seconds x 20) cut out as items, motions of 200 rows
    or more dropped with their sub-clips, a motion without a whole-motion caption listed only by its sub-clips, all
    sorted by length; an id resolves to the first item whose name contains it."""
    (tmp_path / "new_joint_vecs").mkdir()
    (tmp_path / "texts").mkdir()
    real = np.concatenate([np.load(humanml3d / "new_joint_vecs" / f"{n:06d}.npy") for n in range(1, 9)])
    motions = {
        "000001": (real[:150], "a person walks#a/DET#0.0#0.0\nwalks a bit#walk/VERB#1.0#4.0\n"),
        "M000001": (real[150:250], "a person walks, mirrored#a/DET#0.0#0.0\n"),
        "000002": (real[250:500], "too long#a/DET#0.0#0.0\na part#a/DET#0.0#3.0\n"),
        "000003": (real[500:620], "only a part#a/DET#nan#nan\nthe part#a/DET#0.5#3.45\n"),
    }
    for name, (features, text) in motions.items():
        np.save(tmp_path / "new_joint_vecs" / f"{name}.npy", features)
        (tmp_path / "texts" / f"{name}.txt").write_text(text)
    listed = read_published_items(tmp_path, list(motions) + ["000404"])
    assert [(item.name, len(item.features)) for item in listed] == [
        ("000003_sub2", 59),
        ("000001_sub2", 60),
        ("M000001", 100),
        ("000003", 120),
        ("000001", 150),
    ]
    sub = containing(listed, "000001")
    assert sub.name == "000001_sub2" and np.array_equal(sub.features, real[20:80])
    assert [c.text for c in sub.captions] == ["walks a bit"]
    assert containing(listed, "000003").name == "000003_sub2", "a NaN time counts as 0: a whole-motion caption"
    assert [c.text for c in containing(listed, "000003").captions] == ["the part"]
    assert containing(listed, "000002") is None
    assert containing(listed, "M000001").name == "M000001"
    assert containing([item for item in listed if "_sub" not in item.name], "000001").name == "M000001", (
        "the shorter mirrored copy comes first"
    )
    assert [c.text for c in read_item(tmp_path, "000003").captions] == ["only a part"]


def test_mtb_outputs_are_kept_and_not_redone_while_their_provenance_matches(
    small_published: Path, humanml3d: Path, tmp_path: Path
) -> None:
    out = tmp_path / "report"
    first = run_mtb(small_published, humanml3d, out, "--limit", "3")
    assert first.exit_code == 0, first.output
    outputs = sorted((out / "outputs").glob("pair*.npy")) + sorted((out / "latent").glob("pair*.npy"))
    assert len(outputs) == 6 and all(p.with_suffix(".json").is_file() for p in outputs)
    stamps = [p.stat().st_mtime_ns for p in outputs]
    report = json.loads((out / "report.json").read_text())
    again = run_mtb(small_published, humanml3d, out, "--limit", "3")
    assert again.exit_code == 0, again.output
    assert [p.stat().st_mtime_ns for p in outputs] == stamps, "finished pairs were redone"
    assert json.loads((out / "report.json").read_text())["methods"] == report["methods"]
    other = run_mtb(small_published, humanml3d, out, "--limit", "3", "--seed", "4")
    assert other.exit_code == 0, other.output
    assert all(p.stat().st_mtime_ns != s for p, s in zip(outputs, stamps)), "other crops, other outputs"


def test_published_quirks_resolve_an_id_to_its_sub_clip_and_widen_the_fid_reference(
    small_published: Path, humanml3d: Path, evaluator: Path, shared: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "humanml3d"
    shutil.copytree(humanml3d, folder)
    text = folder / "texts" / "000001.txt"
    text.write_text(text.read_text() + f"{PROMPTS[2]}#{TOKENS[PROMPTS[2]]}#0.5#3.0\n")  # rows 10:60
    glove = shared / "reference" / "t2m_evaluator_tiny"
    reports = {}
    for name, extra in (("corrected", ()), ("published", ("--published-quirks",))):
        result = run_mtb(
            small_published, folder, tmp_path / name, "--limit", "4", *extra, evaluator=evaluator, glove=glove
        )
        assert result.exit_code == 0, result.output
        reports[name] = json.loads((tmp_path / name / "report.json").read_text())
    corrected, published = reports["corrected"]["data"], reports["published"]["data"]
    assert corrected["resolved_otherwise"] == [] and published["resolved_otherwise"] == ["000001"]
    clips = sorted(p.name for p in (tmp_path / "published" / "clips").glob("*.npy"))
    assert any(name.startswith("000001_sub3_") for name in clips) and not any(
        name.startswith("000001_") and "_sub" not in name for name in clips
    )
    assert corrected["fid_reference_motions"] == 7, "the four pairs hold seven distinct motions (000004 twice)"
    assert published["fid_reference_motions"] == 8, "9 listed items with a benchmark id, in whole batches of 4"
    assert (
        reports["published"]["methods"]["momo"]["leader_contact"]
        != reports["corrected"]["methods"]["momo"]["leader_contact"]
    )


def test_fewer_pairs_than_an_r_precision_batch_is_one_line_before_any_work(
    small_published: Path, humanml3d: Path, evaluator: Path, shared: Path, tmp_path: Path
) -> None:
    result = run_mtb(
        small_published,
        humanml3d,
        tmp_path / "r",
        "--limit",
        "2",
        evaluator=evaluator,
        glove=shared / "reference" / "t2m_evaluator_tiny",
    )
    assert result.exit_code == 1 and "batch 4: R-precision needs at least one batch; 2 pairs" in result.stderr
    assert result.stderr.count("\n") == 1 and not (tmp_path / "r").exists()
