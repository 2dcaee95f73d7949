"""Steering a transfer: the strength dial over the mixing window, takes that differ by seed alone, blends of
followers, each through the library, `momo transfer` (options and manifest lines) and the sidecar; and `momo eval
steering` over a sweep, on the small checkpoint in the published layout."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from momo_tools.errors import SettingError
from momo_tools.model.attention import Attention, KeyDropout, MixedAttention
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob, take_path, with_takes
from momo_tools.pipeline.transfer.steering import Steering
from momo_tools.transfer.mixing_window import MixingWindow
from tests.test_model_commands import WALK, features_of, momo


def test_strength_grows_the_window_from_nothing_through_the_published_one_to_everything() -> None:
    windows = [MixingWindow.of_strength(8, 100, s / 20) for s in range(21)]
    assert not windows[0].layers and not windows[0].timesteps
    assert MixingWindow.of_strength(8, 100, 0.75) == MixingWindow.default(8, 100)
    assert windows[-1] == MixingWindow(frozenset(range(8)), frozenset(range(100)))
    for smaller, larger in zip(windows, windows[1:]):  # each step mixes at least what the one before mixed
        assert smaller.layers <= larger.layers and smaller.timesteps <= larger.timesteps
        assert len(smaller.timesteps) < len(larger.timesteps)
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(Exception, match="strength"):
            MixingWindow.of_strength(8, 100, bad)


def test_a_takes_dropped_keys_depend_on_its_seed_and_frame_numbers_alone() -> None:
    dropout = KeyDropout(0.5, (3, 4))
    short, long = dropout.mask([(0, 1), (0,)], 41), dropout.mask([(0, 1), (0,)], 81)
    assert torch.equal(short[0, :41], long[0, :41]) and torch.equal(short[0, 41:82], long[0, 81:122])
    assert not short[:, 0].any() and not short[0, 41]  # the leading tokens stay
    assert not torch.equal(short[0, :41], short[1, :41])  # another seed leaves out other frames
    blocks = long[0, 1:81].reshape(8, 10)  # frames go in whole blocks of 10
    assert torch.equal(blocks.all(dim=1), blocks.any(dim=1))
    many = KeyDropout(0.5, tuple(range(50))).mask([(0,)] * 50, 81)
    assert 0.4 < float(many[:, 1:].float().mean()) < 0.6
    assert not KeyDropout(0.0, (3,)).mask([(0,)], 81).any()


def test_a_blend_weighs_each_followers_keys_by_its_weight() -> None:
    torch.manual_seed(0)
    attention = Attention(16, 2).eval()
    x = torch.randn(5, 9, 16)

    def output(**fields) -> torch.Tensor:
        with torch.no_grad():
            return attention(x, None, MixedAttention((4,), (0,), **fields))[4]

    both = output(followers=((1, 2),))
    assert torch.allclose(output(followers=((1, 2),), weights=((0.5, 0.5),)), both, atol=1e-6)
    first_alone = output(followers=((1,),))
    assert torch.allclose(output(followers=((1, 2),), weights=((1.0, 1e-12),)), first_alone, atol=1e-5)
    nearer = [float((output(followers=((1, 2),), weights=((w, 1 - w),)) - first_alone).norm()) for w in (0.2, 0.5, 0.8)]
    assert nearer[0] > nearer[1] > nearer[2]


def test_steering_and_takes_are_checked_before_any_work() -> None:
    for fields, setting in (
        ({"strength": 1.2}, "strength"),
        ({"variation": 0.95}, "variation"),
        ({"weights": (1.0, -1.0)}, "follower_weight"),
        ({"take_seed": -1}, "seed"),
    ):
        with pytest.raises(SettingError, match=setting):
            Steering(**fields)
    job = TransferJob(MemberSpec("a.npy"), (MemberSpec("b.npy"),), (Path("out.npy"),), steering=Steering(variation=0.5))
    takes = with_takes(job, 3, 7)
    assert [t.outputs[0].name for t in takes] == ["out_take1.npy", "out_take2.npy", "out_take3.npy"]
    assert [t.steering.take_seed for t in takes] == [7, 8, 9]
    assert take_path(Path("d/x.npy"), 2) == Path("d/x_take2.npy")
    with pytest.raises(SettingError, match="variation"):
        with_takes(TransferJob(MemberSpec("a.npy"), (MemberSpec("b.npy"),), (Path("o.npy"),)), 2, 0)
    with pytest.raises(SettingError, match="per follower"):
        TransferJob(
            MemberSpec("a.npy"),
            (MemberSpec("b.npy"), MemberSpec("c.npy")),
            (Path("o.npy"),),
            steering=Steering(weights=(1, 2, 3)),
        )


@pytest.fixture(scope="module")
def tiny(small_published: Path) -> Path:
    return small_published


@pytest.fixture()
def clips(steering_clips: Path) -> Path:
    return steering_clips


def _led_by_walk(tiny: Path, *args: str):
    """`momo transfer --leader walk.npy ARGS` on the small model."""
    return momo(tiny, "transfer", "--leader", "walk.npy", *args)


def _transfer(tiny: Path, *args: str) -> None:
    result = _led_by_walk(tiny, *args)
    assert result.exit_code == 0, result.output


def test_strength_075_is_the_default_transfer_and_0_leaves_the_follower_out(tiny: Path, clips: Path) -> None:
    _transfer(tiny, "--follower", "chicken.npy", "-o", "default.npy")
    _transfer(tiny, "--follower", "chicken.npy", "-o", "s075.npy", "--strength", "0.75")
    _transfer(tiny, "--follower", "chicken.npy", "-o", "s0.npy", "--strength", "0", "--prompt", WALK)
    _transfer(tiny, "--follower", "jump.npy", "-o", "s0_jump.npy", "--strength", "0", "--prompt", WALK)
    assert np.array_equal(np.load("default.npy"), np.load("s075.npy"))
    record = json.loads(Path("s075.json").read_text())
    assert (
        record["steering"]["strength"] == 0.75
        and record["window"] == json.loads(Path("default.json").read_text())["window"]
    )
    assert np.array_equal(np.load("s0.npy"), np.load("s0_jump.npy")), "nothing mixed: the follower plays no part"
    assert not np.array_equal(np.load("s0.npy"), np.load("default.npy"))
    refused = _led_by_walk(
        tiny,
        "--follower",
        "chicken.npy",
        "-o",
        "x.npy",
        "--strength",
        "0.5",
        "--layers",
        "2:-1",
    )
    assert refused.exit_code != 0 and "--strength" in refused.output and not Path("x.npy").exists()


@pytest.mark.slow
def test_takes_differ_and_each_is_made_again_from_its_seed_alone(tiny: Path, clips: Path) -> None:
    _transfer(tiny, "--follower", "chicken.npy", "-o", "t.npy", "--takes", "3", "--seed", "5")
    takes = [np.load(f"t_take{k}.npy") for k in (1, 2, 3)]
    assert all(np.isfinite(t).all() for t in takes)
    assert not np.array_equal(takes[0], takes[1]) and not np.array_equal(takes[1], takes[2])
    records = [json.loads(Path(f"t_take{k}.json").read_text())["steering"] for k in (1, 2, 3)]
    assert [r["take_seed"] for r in records] == [5, 6, 7] and {r["variation"] for r in records} == {0.5}
    _transfer(tiny, "--follower", "chicken.npy", "-o", "again.npy", "--seed", "6", "--variation", "0.5")
    assert np.array_equal(np.load("again.npy"), takes[1])
    rerun = _led_by_walk(
        tiny,
        "--follower",
        "chicken.npy",
        "-o",
        "t.npy",
        "--takes",
        "3",
        "--seed",
        "5",
    )
    assert rerun.exit_code == 0 and "kept 3 current output(s)" in rerun.output


@pytest.mark.slow
def test_a_blend_is_one_output_between_its_followers(tiny: Path, clips: Path) -> None:
    args = ["--follower", "chicken.npy", "--follower", "jump.npy"]
    _transfer(tiny, *args, "--follower-weight", "3", "--follower-weight", "1", "-o", "blend.npy")
    assert sorted(p.name for p in clips.glob("blend*")) == ["blend.json", "blend.npy"]
    record = json.loads(Path("blend.json").read_text())
    assert [round(f["weight"], 6) for f in record["blend"]] == [0.75, 0.25]
    assert [Path(f["source"]).name for f in record["blend"]] == ["chicken.npy", "jump.npy"]
    _transfer(tiny, "--follower", "chicken.npy", "-o", "chicken_only.npy")
    _transfer(tiny, "--follower", "jump.npy", "-o", "jump_only.npy")
    blend, chicken, jump = (np.load(f"{name}.npy") for name in ("blend", "chicken_only", "jump_only"))
    assert np.linalg.norm(blend - chicken) < np.linalg.norm(blend - jump)
    wrong = _led_by_walk(tiny, *args, "--follower-weight", "1", "-o", "w.npy")
    assert (
        wrong.exit_code != 0 and "--follower-weight 1: weights for 2 followers: give one per follower" in wrong.output
    )


@pytest.mark.slow
def test_manifest_lines_steer_their_own_jobs_and_are_kept_when_current(tiny: Path, clips: Path) -> None:
    lines = [
        {"leader": "walk.npy", "follower": "chicken.npy", "out": "m/s.npy", "strength": 0.25},
        {"leader": "walk.npy", "follower": "chicken.npy", "out": "m/t.npy", "takes": 2, "variation": 0.25, "seed": 3},
        {"leader": "walk.npy", "follower": ["chicken.npy", "jump.npy"], "out": "m/b.npy", "follower_weight": [1, 1]},
    ]
    Path("jobs.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    result = momo(tiny, "transfer", "--manifest", "jobs.jsonl")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (clips / "m").glob("*.npy")) == ["b.npy", "s.npy", "t_take1.npy", "t_take2.npy"]
    assert json.loads(Path("m/s.json").read_text())["steering"]["strength"] == 0.25
    assert json.loads(Path("m/t_take2.json").read_text())["steering"]["take_seed"] == 4
    _transfer(tiny, "--follower", "chicken.npy", "-o", "s.npy", "--strength", "0.25")
    assert np.array_equal(np.load("s.npy"), np.load("m/s.npy"))
    again = momo(tiny, "transfer", "--manifest", "jobs.jsonl")
    assert again.exit_code == 0 and "kept 4 current output(s)" in again.output
    Path("bad.jsonl").write_text(json.dumps(lines[0] | {"strength": 2}) + "\n")
    bad = momo(tiny, "transfer", "--manifest", "bad.jsonl")
    assert bad.exit_code != 0 and "line 1: strength 2" in bad.output


@pytest.mark.slow
def test_eval_steering_sweeps_each_dial_into_figures_and_curves(tiny: Path, clips: Path, tmp_path: Path) -> None:
    """The suite's outputs are `momo transfer`'s (strength 0.75 and a blend at weight 1 are the default transfer),
    its summary the means of its rows; a second run keeps every output."""
    from momo_tools.eval.metrics import follower_similarity
    from momo_tools.io.motion_files import read_motion
    from momo_tools.io.motion_in import LoadOptions
    from momo_tools.motion.features import ROTATIONS
    from momo_tools.pipeline.runtime import open_runtime
    from momo_tools.pipeline.steering_eval import SteeringSweep, Trio, evaluate_steering, fidelity

    motions = {name: read_motion(str(clips / f"{name}.npy"), LoadOptions()) for name in ("walk", "chicken", "jump")}
    features = {name: m.features for name, m in motions.items()}
    trio = Trio("walk", "chicken", "jump")
    runtime = open_runtime(tiny / "model000000000.pt", features_of(tiny), device="cpu")
    sweep = SteeringSweep(
        strengths=(0.0, 0.75), variations=(0.5,), takes=2, weights=(0.5, 1.0), parts=("arms",), mixes=("feed-forward",)
    )
    out = tmp_path / "r"
    report = evaluate_steering(runtime, [trio], motions, "test", out, tmp_path / "cache", sweep)
    outputs = out / "outputs"
    default = np.load(outputs / "default" / "pair00.npy")
    assert np.array_equal(np.load(outputs / "strength-0.75" / "pair00.npy"), default)
    assert np.array_equal(np.load(outputs / "blend-1" / "pair00.npy"), default)
    summary = report["summary"]
    strength0 = np.load(outputs / "strength-0" / "pair00.npy")
    assert summary["strength"]["0"] == {"pairs": 1} | fidelity(strength0, trio, features)
    blend = np.load(outputs / "blend-0.5" / "pair00.npy")
    share = follower_similarity(blend, features["jump"], features["chicken"], ROTATIONS)
    assert summary["blend"]["0.5"]["first_follower_share"] == share
    takes = [np.load(outputs / "variation-0.5" / f"pair00_take{k}.npy") for k in (1, 2)]
    assert summary["variation"]["0.5"]["takes_apart_cm"] > 0 and not np.array_equal(*takes)
    arms = summary["parts"]["arms"]
    assert arms["outside_from_leader_cm"] < fidelity(default, trio, features)["from_leader_cm"]
    assert arms["composed_seam_bone_cm"] > 0 and arms["leader_seam_jitter_m_s3"] > 0
    assert summary["mix"]["self-attention"] == {"pairs": 1} | fidelity(default, trio, features)
    mixed = np.load(outputs / "mix-feed-forward" / "pair00.npy")
    assert summary["mix"]["feed-forward"] == {"pairs": 1} | fidelity(mixed, trio, features)
    seen = summary["attention"]["default"]
    assert np.array_equal(np.load(outputs / "attention" / "pair00.npy"), default), "recording changes no output"
    assert seen["nearest_pose_cm"] <= seen["attended_pose_cm"] and 0 < seen["attended_weight"] <= 1
    pictures = ["attention.png", "blend.png", "mix.png", "parts.png", "strength.png", "variation.png"]
    assert sorted(p.name for p in out.glob("*.png")) == pictures
    assert "## --strength S" in (out / "report.md").read_text()
    made = {p: p.stat().st_mtime_ns for p in outputs.rglob("*.npy")}
    evaluate_steering(runtime, [trio], motions, "test", out, tmp_path / "cache", sweep)
    assert {p: p.stat().st_mtime_ns for p in made} == made, "a second run keeps every output"


def test_transfer_steps_sample_the_transfer_on_fewer_steps_from_the_same_inversions(tiny: Path, clips: Path) -> None:
    """The leader and follower stay inverted at every step (one cache entry each); the transfer walks 20 of them."""
    _transfer(tiny, "--follower", "chicken.npy", "-o", "every.npy", "--cache", "c")
    cached = sorted(Path("c").glob("*.h5"))
    _transfer(tiny, "--follower", "chicken.npy", "-o", "fewer.npy", "--cache", "c", "--transfer-steps", "20")
    assert sorted(Path("c").glob("*.h5")) == cached, "no inversion at 20 steps"
    every, fewer = np.load("every.npy"), np.load("fewer.npy")
    assert fewer.shape == every.shape and np.isfinite(fewer).all() and not np.array_equal(fewer, every)
    window = json.loads(Path("fewer.json").read_text())["window"]
    assert (
        window["sampling_steps"] == 20 and "sampling_steps" not in json.loads(Path("every.json").read_text())["window"]
    )
    again = _led_by_walk(tiny, "--follower", "chicken.npy", "-o", "fewer.npy", "--cache", "c", "--transfer-steps", "20")
    assert again.exit_code == 0 and "kept" in again.output
    for bad, problem in (
        (["--transfer-steps", "1"], "--transfer-steps 1"),
        (["--transfer-steps", "20", "--sampling-steps", "50"], "not both"),
    ):
        refused = _led_by_walk(tiny, "--follower", "chicken.npy", "-o", "x.npy", *bad)
        assert refused.exit_code != 0 and problem in refused.output and not Path("x.npy").exists()
