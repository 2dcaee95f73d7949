"""`momo invert`, `momo generate` and `momo transfer` end to end on a small checkpoint in the published layout with
fixed text features: caches and their provenance, refusals, the manifest, and bad input; and, with ../shared, the
published implementation's transfer on its reference checkpoint (momo_tiny)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.eval.usability import contact_foot_speed
from momo_tools.io.bvh import read_bvh, world_positions
from momo_tools.io.noise_cache import arrays_digest, read_noise_cache
from momo_tools.motion.features import CONTACTS, Joint
from momo_tools.motion.humanml3d import recover_from_ric, recover_with_next_frame
from momo_tools.motion.skeleton import SMPL_JOINTS, humanml3d_skeleton
from momo_tools.pipeline.export import transfer_foot_lock

WALK = "a person walks forward slowly"
CHICKEN = "a person walks like a chicken flapping arms"
JUMP = "a person jumps up and down"


@pytest.fixture(scope="module")
def tiny(small_published: Path) -> Path:
    return small_published


@pytest.fixture(scope="module")
def reference_tiny(shared: Path) -> Path:
    return shared / "reference" / "momo_tiny"


@pytest.fixture()
def work(tmp_path: Path, humanml3d_ref: Path, tiny: Path, monkeypatch) -> Path:
    """Two captioned motions cut from HumanML3D 012314, and a private noise cache."""
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "walk.npy", features[8:48])
    (tmp_path / "walk.txt").write_text(WALK + "\n")
    np.save(tmp_path / "chicken.npy", features[118:154])
    (tmp_path / "chicken.txt").write_text(CHICKEN + "\n")
    monkeypatch.setenv("MOMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def features_of(folder: Path) -> Path:
    return folder / "cases.npz" if (folder / "cases.npz").is_file() else folder / "features.npz"


def momo(tiny: Path, *args: str):
    model = ["--model", str(tiny / "model000000000.pt"), "--text-features", str(features_of(tiny)), "--device", "cpu"]
    return CliRunner().invoke(app, [*args, *model])


@pytest.mark.slow
def test_invert_then_transfer_then_reuse_the_cache(tiny: Path, work: Path) -> None:
    inverted = momo(tiny, "invert", "walk.npy", "chicken.npy", "-o", "inv", "--no-check")
    assert inverted.exit_code == 0, inverted.output
    assert inverted.stdout.split() == ["inv/walk.h5", "inv/chicken.h5"]
    record = read_noise_cache(work / "inv" / "chicken.h5")
    assert record.noise.shape == (36, 263) and record.length == 36 and record.prompt == CHICKEN
    with h5py.File(work / "inv" / "chicken.h5") as h5:
        for name in (
            "schema_version",
            "model_hash",
            "normaliser_hash",
            "text_encoder",
            "prompt",
            "steps",
            "guidance",
            "source_hash",
            "toolkit_version",
            "created",
        ):
            assert name in h5.attrs, name

    # Without --plant, so that the two leaders' outputs differ by their root channels alone (planted feet follow the
    # leader file's contacts, or without a file the output's own).
    result = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "out.npy", "--no-plant")
    assert result.exit_code == 0, result.output
    assert "inverting" not in result.stderr and result.stderr.count("inversion from cache") == 2
    out = np.load(work / "out.npy")
    assert out.shape == (40, 263) and np.isfinite(out).all()
    sidecar = json.loads((work / "out.json").read_text())
    assert sidecar["prompt"] == CHICKEN and sidecar["guidance"] == 1.0 and sidecar["leader"]["kind"] == "inverted"
    assert sidecar["window"]["layers"] == [1, 2, 3] and sidecar["window"]["steps"] == list(range(10, 91))
    assert np.array_equal(out[:, :3], np.load(work / "walk.npy")[:, :3])  # direction path: the leader file's root
    assert sidecar["direction"] == "path" and sidecar["root_from"] == "leader motion"
    exported = CliRunner().invoke(app, ["export", "out.npy", "-o", "out.bvh", "--no-foot-lock"])
    assert exported.exit_code == 0, exported.output
    bvh = read_bvh(work / "out.bvh")
    positions = world_positions(bvh)[:, [bvh.names.index(name) for name in SMPL_JOINTS]]
    parents = humanml3d_skeleton().parents

    def bones(joints):
        vectors = joints[:, 1:] - joints[:, parents[1:]]
        return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)

    # A network output's bone lengths wander; the BVH keeps one length per bone and every bone's direction.
    expected = recover_with_next_frame(out)
    assert np.abs(bones(positions) - bones(expected)).max() < 1e-3
    from_caches = momo(
        tiny,
        "transfer",
        "--leader",
        "inv/walk.h5",
        "--follower",
        "inv/chicken.h5",
        "-o",
        "same.npy",
        "--bvh",
        "--gif",
        "--no-plant",
    )
    assert from_caches.exit_code == 0, from_caches.output
    same = np.load(work / "same.npy")  # a cache holds no motion: path takes the denoised leader's root
    assert np.allclose(same[:, 3:], out[:, 3:], atol=1e-5) and not np.allclose(same[:, :3], out[:, :3], atol=1e-5)
    assert json.loads((work / "same.json").read_text())["root_from"] == "denoised leader"
    assert (work / "same.bvh").is_file() and (work / "same.gif").is_file()


def test_transfer_bvh_feet_stay_planted_and_export_of_the_output_locks_them_alike(tiny: Path, work: Path) -> None:
    """The BVH of a transfer locks the feet by the leader's contacts, its swings at the leader's pace (both recorded
    in the sidecar); `momo export` of the output locks the same way, --no-foot-lock writes the output as it is, and
    a sidecar from before the pace was kept locks by the stances alone, as its transfer did."""
    from momo_tools.eval.usability import contact_foot_speed
    from momo_tools.pipeline.export import PACE_UNIT, LockGuide, export_bvh, leader_guide

    result = momo(
        tiny, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "out.npy", "--bvh", "--no-plant"
    )  # the features as sampled: the lock of the BVH alone holds the feet
    assert result.exit_code == 0, result.output
    leader_contacts = np.load(work / "walk.npy")[:, 259:263]
    record = json.loads((work / "out.json").read_text())["foot_lock"]
    assert record["on"] and record["by"] == "leader"
    assert record["contacts"][0] == "".join("1" if c > 0.5 else "0" for c in leader_contacts[:, 0])
    pace = leader_guide(np.load(work / "walk.npy")).pace
    assert len(record["pace"][0]) == len(leader_contacts) and np.array_equal(
        np.array(record["pace"]).T * PACE_UNIT, pace
    )
    assert 0.02 < pace.mean() < 0.15, "metres an ankle moves in a frame of a walk (1.5 m/s here)"
    for args in (["--no-foot-lock"], []):
        exported = CliRunner().invoke(app, ["export", "out.npy", "-o", f"export{len(args)}.bvh", *args])
        assert exported.exit_code == 0, exported.output

    def planted_speed(name: str) -> float:
        bvh = read_bvh(work / name)
        joints = world_positions(bvh)[:, [bvh.names.index(joint) for joint in SMPL_JOINTS]]
        return contact_foot_speed(joints, np.concatenate([leader_contacts, leader_contacts[-1:]]))

    assert (work / "out.bvh").read_bytes() == (work / "export0.bvh").read_bytes()
    assert planted_speed("out.bvh") < 0.5 * planted_speed("export1.bvh")  # a random model: not every goal in reach
    sidecar = json.loads((work / "out.json").read_text())
    del sidecar["foot_lock"]["pace"]
    (work / "out.json").write_text(json.dumps(sidecar))
    assert CliRunner().invoke(app, ["export", "out.npy", "-o", "older.bvh"]).exit_code == 0
    export_bvh(work / "out.npy", work / "stances.bvh", foot_lock=True, guide=LockGuide(leader_contacts))
    assert (work / "older.bvh").read_bytes() == (work / "stances.bvh").read_bytes() != (work / "out.bvh").read_bytes()


@pytest.mark.slow
def test_transfer_matches_the_library_on_the_reference_case(reference_tiny: Path, work: Path) -> None:
    """A generated leader and follower from the command line equal the reference's transfer_generated outputs when
    started from the same noise (fed through noise caches)."""
    tiny = reference_tiny
    cases = np.load(tiny / "cases.npz")
    noise = torch.tensor(cases["transfer_generated/noise"])[..., 0, :].transpose(-1, -2)
    for name, row, prompt in (("leader", 0, WALK), ("follower", 1, CHICKEN)):
        generated = momo(
            tiny,
            "generate",
            "--prompt",
            prompt,
            "--length",
            "2",
            "--seed",
            str(row),
            "-o",
            f"{name}.npy",
            "--noise-out",
            f"{name}.h5",
        )
        assert generated.exit_code == 0, generated.output
        with h5py.File(work / f"{name}.h5", "r+") as h5:  # the reference noise, with its checksum
            h5["noise"][...] = noise[row].numpy()
            h5.attrs["arrays_sha256"] = arrays_digest(h5["noise"][()], [], None)
    result = momo(
        tiny,
        "transfer",
        "--leader",
        "leader.h5",
        "--follower",
        "follower.h5",
        "-o",
        "out.npy",
        "--direction",
        "none",
        "--no-plant",
        "--smooth",
        "0",
    )  # the published method
    assert result.exit_code == 0, result.output
    from momo_tools.model.motion_model import humanml3d_normaliser

    reference = torch.tensor(cases["transfer_generated/sample"])[2, :, 0].T
    expected = humanml3d_normaliser().denormalise(reference).numpy()
    assert np.abs(np.load(work / "out.npy") - expected).max() < 1e-3 * 20  # 1e-3 in normalised units times std


def test_a_cache_from_another_model_is_refused(tiny: Path, work: Path) -> None:
    assert momo(tiny, "invert", "walk.npy", "-o", "walk.h5", "--no-check").exit_code == 0
    other = work / "other"
    other.mkdir()
    state = torch.load(tiny / "model000000000.pt", weights_only=True)
    state["output_process.poseFinal.bias"] += 0.01
    torch.save(state, other / "model000000000.pt")
    shutil.copy(tiny / "args.json", other / "args.json")
    result = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            "walk.h5",
            "--follower",
            "walk.h5",
            "-o",
            "x.npy",
            "--model",
            str(other / "model000000000.pt"),
            "--text-features",
            str(features_of(tiny)),
        ],
    )
    assert result.exit_code == 1
    assert "walk.h5: made with another model hash" in result.stderr
    assert not (work / "x.npy").exists()


def test_an_interrupted_cache_write_leaves_nothing(tiny: Path, work: Path, monkeypatch) -> None:
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(h5py.Group, "create_dataset", interrupted)
    result = momo(tiny, "invert", "walk.npy", "-o", "walk.h5", "--no-check")
    assert result.exit_code != 0
    assert not (work / "walk.h5").exists()
    leftovers = [p for p in work.rglob("*") if p.suffix in (".h5", ".part")]
    assert leftovers == []


@pytest.mark.slow
def test_manifest_equals_one_by_one(tiny: Path, work: Path) -> None:
    jobs = [
        {"leader": f"prompt:{WALK}", "follower": f"prompt:{CHICKEN}", "out": "a.npy", "seed": 1},
        {"leader": f"prompt:{JUMP}", "follower": f"prompt:{CHICKEN}", "out": "b.npy", "seed": 1},
    ]
    (work / "jobs.jsonl").write_text("\n".join(json.dumps(j) for j in jobs) + "\n")
    batched = momo(tiny, "transfer", "--manifest", "jobs.jsonl", "--length", "2")
    assert batched.exit_code == 0, batched.output
    for job, name in zip(jobs, ("a1.npy", "b1.npy")):
        single = momo(
            tiny,
            "transfer",
            "--leader",
            job["leader"],
            "--follower",
            job["follower"],
            "-o",
            name,
            "--seed",
            "1",
            "--length",
            "2",
        )
        assert single.exit_code == 0, single.output
        assert np.allclose(np.load(work / name), np.load(work / job["out"]), atol=1e-4), name


def test_bad_inputs_are_one_line_and_write_nothing(tiny: Path, work: Path) -> None:
    np.save(work / "wide.npy", np.zeros((30, 251), np.float32))
    result = momo(tiny, "invert", "wide.npy", "-o", "wide.h5", "--prompt", WALK)
    assert result.exit_code == 1 and "wide.npy: shape (30, 251) is neither features" in result.stderr
    (work / "nocap.npy").write_bytes((work / "walk.npy").read_bytes())
    result = momo(tiny, "invert", "nocap.npy", "-o", "nocap.h5", "--no-check")
    assert result.exit_code == 0 and "nocap.npy: no prompt (no caption sidecar nocap.txt" in result.stderr
    assert read_noise_cache(work / "nocap.h5").prompt == ""
    result = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "prompt:a person dances", "-o", "o.npy")
    assert result.exit_code == 1 and "no bert_tokens features for the prompt 'a person dances'" in result.stderr
    assert not any((work / name).exists() for name in ("wide.h5", "o.npy"))


@pytest.mark.slow
def test_manifest_shares_across_ranks(tiny: Path, work: Path, monkeypatch) -> None:
    """Under torchrun (RANK, WORLD_SIZE) each process writes its share; jobs with one leader stay on one process, and
    the shares together give what one process gives."""
    jobs = [
        {"leader": f"prompt:{WALK}", "follower": f"prompt:{CHICKEN}", "out": "a.npy", "seed": 1},
        {"leader": f"prompt:{JUMP}", "follower": f"prompt:{CHICKEN}", "out": "b.npy", "seed": 1},
        {"leader": f"prompt:{WALK}", "follower": f"prompt:{JUMP}", "out": "c.npy", "seed": 1},
    ]
    (work / "jobs.jsonl").write_text("\n".join(json.dumps(j) for j in jobs) + "\n")
    assert momo(tiny, "transfer", "--manifest", "jobs.jsonl", "--length", "2").exit_code == 0
    alone = {name: np.load(work / name) for name in ("a.npy", "b.npy", "c.npy")}
    written = {}
    for rank in (0, 1, 2):
        for name in alone:
            (work / name).unlink(missing_ok=True)
        monkeypatch.setenv("RANK", str(rank))
        monkeypatch.setenv("WORLD_SIZE", "3")
        result = momo(tiny, "transfer", "--manifest", "jobs.jsonl", "--length", "2")
        assert result.exit_code == 0, result.output
        written[rank] = {p.name: np.load(p) for p in work.glob("[abc].npy")}
    assert sorted(written[0]) == ["a.npy", "c.npy"], "the two walk-led jobs share rank 0"
    assert sorted(written[1]) == ["b.npy"] and written[2] == {}, "rank 2 has nothing left and says so"
    for rank_outputs in written.values():
        for name, out in rank_outputs.items():
            assert np.allclose(out, alone[name], atol=1e-4), name


def test_mixed_members_get_the_same_outputs_from_the_library_and_the_command(tiny: Path, work: Path) -> None:
    """A generated leader with one inverted and one generated follower: one guidance rule (inverted members and
    every output at 1, generated members at 2.5), so `momo transfer` writes what `transfer()` returns."""
    from momo_tools.model.checkpoint import load_model
    from momo_tools.model.text_encoders import build_prompt_encoder
    from momo_tools.transfer.momo import Member, transfer

    run = momo(
        tiny,
        "transfer",
        "--leader",
        f"prompt:{JUMP}",
        "--follower",
        "walk.npy",
        "--follower",
        f"prompt:{CHICKEN}",
        "-o",
        "outs",
        "--direction",
        "none",
        "--seed",
        "3",
        "--length",
        "2",
        "--no-plant",
        "--smooth",
        "0",
    )  # as denoised
    assert run.exit_code == 0, run.output
    written = sorted((work / "outs").glob("*.npy"))
    assert [json.loads(p.with_suffix(".json").read_text())["guidance"] for p in written] == [1.0, 1.0]
    model = load_model(tiny / "model000000000.pt")
    encoder = build_prompt_encoder(model.text_encoder, text_features=features_of(tiny))
    cache = read_noise_cache(next((work / "cache").glob("*.h5")))

    def drawn() -> torch.Tensor:  # a generated member's noise: seed * 1000 + copy, 2 s at 20 fps
        return torch.randn(40, 263, generator=torch.Generator().manual_seed(3 * 1000))

    leader = Member(JUMP, 40, drawn())
    followers = [Member(WALK, cache.length, torch.from_numpy(cache.noise), inverted=True), Member(CHICKEN, 40, drawn())]
    result = transfer(model, encoder, leader, followers)
    for path, output in zip(written, result.outputs):
        expected = model.normaliser.denormalise(output[: result.length]).numpy()
        assert np.abs(np.load(path) - expected).max() < 1e-4, path.name


def test_a_damaged_cache_entry_is_recomputed_with_a_note(tiny: Path, work: Path) -> None:
    first = momo(tiny, "invert", "walk.npy", "-o", "walk.h5", "--no-check")
    assert first.exit_code == 0, first.output
    entry = next((work / "cache").glob("*.h5"))
    with h5py.File(entry, "r+") as h5:
        h5["noise"][0, 0] = np.nan
    again = momo(tiny, "invert", "walk.npy", "-o", "again.h5", "--no-check")
    assert again.exit_code == 0, again.output
    assert "ignoring the cache entry" in again.stderr and "noise holds NaN or inf" in again.stderr
    assert np.array_equal(read_noise_cache(work / "again.h5").noise, read_noise_cache(work / "walk.h5").noise)
    assert np.isfinite(read_noise_cache(entry).noise).all(), "the entry was rewritten"


@pytest.mark.slow
def test_a_motion_without_a_caption_is_inverted_without_text(tiny: Path, work: Path) -> None:
    """No caption and no --leader-prompt: the leader is inverted with the unconditional text, said in one line; a
    prompt given is used."""
    (work / "bare.npy").write_bytes((work / "walk.npy").read_bytes())
    bare = momo(tiny, "transfer", "--leader", "bare.npy", "--follower", "chicken.npy", "-o", "bare_out.npy")
    assert bare.exit_code == 0, bare.output
    assert "bare.npy: no prompt (no caption sidecar bare.txt beside it): inverted without text" in bare.stderr
    assert json.loads((work / "bare_out.json").read_text())["leader"]["prompt"] == ""
    given = momo(
        tiny, "transfer", "--leader", "bare.npy", "--leader-prompt", WALK, "--follower", "chicken.npy", "-o", "o.npy"
    )
    assert given.exit_code == 0, given.output
    assert json.loads((work / "o.json").read_text())["leader"]["prompt"] == WALK


def test_transfer_html_shows_leader_follower_and_output(tiny: Path, work: Path) -> None:
    """`--html` writes the page beside the output: leader | follower | output with their prompts and the settings;
    `momo view` of the output finds the same three through its sidecar."""
    from test_view import page_data

    result = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "out.npy", "--html")
    assert result.exit_code == 0, result.output
    data = page_data(work / "out.html")
    assert [(f["role"], f["caption"]) for f in data["figures"]] == [
        ("leader", WALK),
        ("follower", CHICKEN),
        ("output", CHICKEN),
    ]
    output = np.array(data["figures"][2]["joints"]).reshape(-1, 22, 3)
    np.testing.assert_allclose(
        output, recover_with_next_frame(np.load(work / "out.npy").astype(np.float64)), atol=5.1e-4
    )
    assert data["settings"]["direction"] == "path" and data["settings"]["foot_lock"]["by"] == "leader"
    viewed = CliRunner().invoke(app, ["view", "out.npy", "-o", "again.html"])
    assert viewed.exit_code == 0, viewed.output
    again = page_data(work / "again.html")
    assert [f["role"] for f in again["figures"]] == ["leader", "follower", "output"]
    assert again["figures"][0]["joints"] == data["figures"][0]["joints"]
    assert again["settings"] == data["settings"]


def test_long_work_reports_progress_and_quiet_silences_it(tiny: Path, work: Path) -> None:
    """Inversion and transfer report every denoising step (momo_tools.progress), the command line draws them, and
    --quiet leaves only warnings and errors on stderr."""
    import logging

    from momo_tools.progress import ProgressState

    states: list[ProgressState] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            states.append(record.progress)

    collect = Collect()
    logging.getLogger("momo_tools.progress").addHandler(collect)
    try:
        result = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "out.npy")
    finally:
        logging.getLogger("momo_tools.progress").removeHandler(collect)
    assert result.exit_code == 0, result.output
    by_task: dict[int, list[ProgressState]] = {}
    for state in states:
        by_task.setdefault(state.task, []).append(state)
    works = {runs[0].what: runs for runs in by_task.values()}
    assert set(works) == {"inverting 2 motion(s)", "transferring 1 output(s), job 1/1"}
    totals = {"inverting 2 motion(s)": 200, "transferring 1 output(s), job 1/1": 100}  # one motion at a time
    for what, runs in works.items():
        steps = totals[what]
        assert [s.done for s in runs[:-1]] == list(range(steps + 1)) and runs[-1].finished and runs[-1].total == steps

    quiet = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "again.npy", "--quiet")
    assert quiet.exit_code == 0 and quiet.stderr == "" and quiet.stdout.split() == ["again.npy"]
    refused = momo(tiny, "transfer", "--leader", "walk.npy", "--follower", "nothing.npy", "-o", "x.npy", "--quiet")
    assert refused.exit_code == 1 and "nothing.npy" in refused.stderr


@pytest.mark.slow
def test_plant_holds_the_feet_in_the_features_on_the_leaders_path_with_the_legs_whole(tiny: Path, work: Path) -> None:
    common = ["transfer", "--leader", "walk.npy", "--follower", "chicken.npy"]
    assert momo(tiny, *common, "-o", "plain.npy", "--no-plant").exit_code == 0
    result = momo(tiny, *common, "-o", "planted.npy")  # planted by default
    assert result.exit_code == 0, result.output
    walk, plain, planted = (np.load(work / name) for name in ("walk.npy", "plain.npy", "planted.npy"))

    def planted_speed(features: np.ndarray) -> float:  # m/s of feet the leader plants
        return contact_foot_speed(recover_from_ric(features.astype(np.float64)), walk[:, CONTACTS])

    def shin_variation(features: np.ndarray) -> float:
        joints = recover_from_ric(features.astype(np.float64))
        shin = np.linalg.norm(joints[:, Joint.LEFT_KNEE] - joints[:, Joint.LEFT_ANKLE], axis=-1)
        return float(shin.std() / shin.mean())

    # This small checkpoint's legs change length from frame to frame, so the lock cannot always reach: 1.1 -> 0.13 m/s
    assert planted_speed(planted) < 0.2 * planted_speed(plain)
    assert np.array_equal(planted[:, :3], walk[:, :3])  # on the leader's path, as --direction path puts it
    assert shin_variation(planted) < 1.5 * shin_variation(plain)  # the legs bent to reach, not stretched
    assert (
        json.loads((work / "planted.json").read_text())["planted"]
        == "stances held by the leader's contacts, swings at its pace"
    )
    assert json.loads((work / "plain.json").read_text())["planted"] is False
    # A generated leader has no file: its denoising lends the path and, step by step, the contacts that plant the
    # feet and the pace of the swings (the same in both runs: members do not see the outputs); the BVH's foot lock
    # follows the same contacts, as the sidecar records them.
    prompt = ["transfer", "--leader", f"prompt:{JUMP}", "--follower", "chicken.npy", "--length", "2"]
    assert momo(tiny, *prompt, "-o", "free.npy", "--no-plant").exit_code == 0
    assert momo(tiny, *prompt, "-o", "held.npy").exit_code == 0
    free, held = np.load(work / "free.npy"), np.load(work / "held.npy")
    leaders_contacts = transfer_foot_lock(work / "held.npy")[1].contacts
    assert np.array_equal(leaders_contacts, transfer_foot_lock(work / "free.npy")[1].contacts)
    speeds = [contact_foot_speed(recover_from_ric(f.astype(np.float64)), leaders_contacts) for f in (free, held)]
    assert np.isfinite(held).all() and speeds[1] < 0.7 * speeds[0], speeds  # 0.60 -> 0.34 m/s (legs that vary)
    assert np.allclose(held[:, :3], free[:, :3], atol=1e-5) and not np.allclose(held[:, 4:67], free[:, 4:67], atol=1e-3)
    assert (
        json.loads((work / "held.json").read_text())["planted"]
        == "stances held by the denoised leader's contacts, swings at its pace"
    )


@pytest.mark.slow
def test_smooth_smooths_the_outputs_body_then_plants_its_feet_again_and_says_so(tiny: Path, work: Path) -> None:
    """By default (0.75 frames, momo transfer's and TransferSettings' alike); `--smooth 0` gives the output as
    denoised."""
    import inspect

    from momo_tools.cli.transfer import transfer
    from momo_tools.motion.foot_lock import ankle_strides
    from momo_tools.motion.planting import plant_feet
    from momo_tools.motion.smoothing import smooth_body
    from momo_tools.pipeline.transfer.settings import TransferMethod

    assert inspect.signature(transfer).parameters["smooth"].default == TransferMethod().smooth == 0.75
    common = ["transfer", "--leader", "walk.npy", "--follower", "chicken.npy"]
    for name, options in (
        ("raw", ["--smooth", "0"]),
        ("smooth", []),
        ("free", ["--no-plant", "--smooth", "0"]),
        ("free_smooth", ["--no-plant", "--smooth", "0.75"]),
    ):
        assert momo(tiny, *common, "-o", f"{name}.npy", *options).exit_code == 0
    raw, smooth, free, free_smooth = (
        np.load(work / f"{name}.npy") for name in ("raw", "smooth", "free", "free_smooth")
    )
    assert np.allclose(free_smooth, smooth_body(free, 0.75), atol=1e-5)
    assert not np.allclose(free_smooth, free, atol=1e-3)
    walk = np.load(work / "walk.npy")
    pace = ankle_strides(recover_from_ric(walk.astype(np.float64)))
    replanted = plant_feet(smooth_body(raw, 0.75), walk[:, CONTACTS], pace)
    assert np.allclose(smooth, replanted, atol=1e-5), "a planted output is planted again after the smoothing"

    def planted_speed(features: np.ndarray) -> float:
        return contact_foot_speed(recover_from_ric(features.astype(np.float64)), walk[:, CONTACTS])

    assert planted_speed(smooth) < planted_speed(smooth_body(raw, 0.75)), "the feet the smoothing loosened hold again"
    assert json.loads((work / "smooth.json").read_text())["smooth"] == 0.75
    assert json.loads((work / "raw.json").read_text())["smooth"] == 0.0
    from momo_tools.pipeline.info import describe

    described = describe(work / "smooth.json")  # momo info of the sidecar says how the output was made
    assert (described["kind"], described["direction"], described["smooth"]) == ("transfer sidecar", "path", 0.75)
    assert described["planted"].startswith("stances held") and describe(work / "free.json")["planted"] is False
    refused = momo(tiny, *common, "-o", "bad.npy", "--smooth", "-1")
    assert refused.exit_code != 0 and "--smooth" in refused.output and not (work / "bad.npy").exists()


def test_dtype_auto_picks_bf16_only_where_the_cpu_multiplies_in_it(tiny: Path, work: Path) -> None:
    """`--dtype auto`: bf16 on a CPU with AMX or AVX-512 BF16 units (read from /proc/cpuinfo's flags), float32 on
    one without (bf16 is emulated there, slower than float32); this machine's choice runs and is logged."""
    from momo_tools.pipeline.runtime import auto_dtype, cpu_flags

    cpu = torch.device("cpu")
    plain, units = work / "plain_cpuinfo", work / "bf16_cpuinfo"
    plain.write_text("processor\t: 0\nflags\t\t: fpu sse avx avx2 fma\n\nprocessor\t: 1\nflags\t\t: fpu\n")
    units.write_text("processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512_bf16 amx_tile amx_bf16\n")
    assert auto_dtype(cpu, plain) == "float32" and auto_dtype(cpu, units) == "bf16"
    assert auto_dtype(cpu, work / "missing") == "float32" and cpu_flags(plain) == {"fpu", "sse", "avx", "avx2", "fma"}
    expected = "bf16" if {"amx_bf16", "avx512_bf16"} & cpu_flags() else "float32"
    result = momo(tiny, "generate", "--prompt", WALK, "--length", "2", "-o", "gen.npy", "--dtype", "auto")
    assert result.exit_code == 0, result.output
    assert f"dtype auto: {expected} on cpu" in result.stderr and np.isfinite(np.load(work / "gen.npy")).all()
    bad = momo(tiny, "generate", "--prompt", WALK, "--length", "2", "-o", "gen2.npy", "--dtype", "fp64")
    assert bad.exit_code == 1 and "--dtype fp64: must be one of float32, bf16, fp16 or auto" in bad.stderr


def test_each_precision_keeps_its_own_inversions_and_outputs(tiny: Path, work: Path) -> None:
    """bf16 perturbs a noise and an output without changing what they mean: a bf16 run does not reuse the cache's
    float32 inversions (nor a float32 run bf16 ones), each precision finds its own again, and the sidecars and
    caches say which precision made them, so a resumed evaluation redoes outputs of another precision."""
    from momo_tools.pipeline.runtime import open_runtime

    common = ["transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "--no-plant", "--sampling-steps", "20"]
    assert momo(tiny, *common, "-o", "float32.npy").exit_code == 0
    for run in ("bf16.npy", "bf16_again.npy"):
        result = momo(tiny, *common, "-o", run, "--dtype", "bf16")
        assert result.exit_code == 0, result.output
        assert ("inverting 2 motion(s)" in result.stderr) == (run == "bf16.npy")
    again = momo(tiny, *common, "-o", "float32_again.npy")
    assert "inverting" not in again.stderr and again.stderr.count("inversion from cache") == 2
    exact, bf16 = np.load(work / "float32.npy"), np.load(work / "bf16.npy")
    assert np.array_equal(np.load(work / "float32_again.npy"), exact)
    assert np.array_equal(np.load(work / "bf16_again.npy"), bf16)
    assert not np.allclose(bf16[:, 4:], exact[:, 4:], atol=1e-4) and np.isfinite(bf16).all()
    caches = sorted(read_noise_cache(path).provenance.dtype for path in (work / "cache").glob("*.h5"))
    assert caches == ["bf16", "bf16", "float32", "float32"]
    sidecars = {name: json.loads((work / f"{name}.json").read_text())["model"] for name in ("float32", "bf16")}
    assert sidecars["float32"]["dtype"] == "float32" and sidecars["bf16"]["dtype"] == "bf16"
    runtime = open_runtime(tiny / "model000000000.pt", text_features=features_of(tiny), device="cpu", sampling_steps=20)
    older = {key: value for key, value in sidecars["float32"].items() if key != "dtype"}  # before dtype was recorded
    assert runtime.made(sidecars["float32"]) and runtime.made(older) and not runtime.made(sidecars["bf16"])


def test_a_new_version_of_the_arithmetic_makes_inversions_and_outputs_again(
    tiny: Path, work: Path, monkeypatch
) -> None:
    """A code change that changes what the same weights compute bumps NUMERICS: the cache's inversions and the
    outputs made before are not reused (sidecars and caches say which version made them), and a noise file named by
    the user is still used, with a warning."""
    from momo_tools.pipeline import runtime as runtime_module

    common = ["transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "--no-plant", "--sampling-steps", "20"]
    assert momo(tiny, *common, "-o", "before.npy").exit_code == 0
    assert momo(tiny, "invert", "walk.npy", "-o", "walk.h5", "--no-check", "--sampling-steps", "20").exit_code == 0
    monkeypatch.setattr(runtime_module, "NUMERICS", 2)
    after = momo(tiny, *common, "-o", "after.npy")
    assert after.exit_code == 0 and "inverting 2 motion(s)" in after.stderr, after.output
    assert sorted(read_noise_cache(path).provenance.numerics for path in (work / "cache").glob("*.h5")) == [1, 1, 2, 2]
    before, now = (json.loads((work / f"{name}.json").read_text())["model"] for name in ("before", "after"))
    assert before["numerics"] == 1 and now["numerics"] == 2
    runtime = runtime_module.open_runtime(
        tiny / "model000000000.pt", text_features=features_of(tiny), device="cpu", sampling_steps=20
    )
    older = {key: value for key, value in before.items() if key != "numerics"}  # before the version was recorded
    assert runtime.made(now) and not runtime.made(before) and not runtime.made(older)
    named = momo(
        tiny,
        "transfer",
        "--leader",
        "walk.h5",
        "--follower",
        "chicken.npy",
        "--no-plant",
        "--sampling-steps",
        "20",
        "-o",
        "named.npy",
    )
    assert named.exit_code == 0 and "walk.h5: made by momo's arithmetic version 1, this one is 2" in named.stderr
