"""`--attention`: which follower frames each output frame attends, recorded while a transfer samples. The record held
against the attention maps computed by hand (short rows and windows of long ones), the output unchanged by recording
it, and `momo transfer --attention` through to `momo view`'s page."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import torch
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.diffusion.windows import WindowPlan
from momo_tools.model.attention import Attention, MixedAttention, attention_maps
from momo_tools.pipeline.view import attended_frames
from momo_tools.transfer.attention_record import AttentionRecorder, read_attention
from momo_tools.transfer.sampling import OutputRows, windowed_attention
from tests.test_steering import _transfer


def _module() -> Attention:
    torch.manual_seed(0)
    return Attention(16, 2).eval()


def test_the_record_is_the_outputs_attention_over_follower_frames_and_leaves_the_output_as_it_was() -> None:
    attention = _module()
    lengths = [12, 9, 12]  # leader, follower, output (frames; each row has a leading token before them)
    x = torch.randn(3, 13, 16)
    padding = torch.zeros(3, 13, dtype=torch.bool)
    padding[1, 10:] = True  # the follower's padding
    mixed = MixedAttention((2,), (0,), ((1,),))
    recorder = AttentionRecorder(mixed, WindowPlan.of(lengths, 12, 196), 2, [(1,)], lengths, [0])
    with torch.no_grad():
        recorded, plain = recorder(attention, x, padding), attention(x, padding, mixed)
    assert torch.equal(recorded, plain), "recording leaves the output byte for byte"
    q, k = attention.project(x[:1], 0), attention.project(x[1:2], 1)
    expected = attention_maps(q, k, ~padding[1:2, None, None, :]).mean(dim=1)[0, 1:, 1:10]
    weights = recorder.sums[0][0]
    assert weights.shape == (12, 9) and torch.allclose(weights, expected, atol=1e-6)
    record = recorder.records([500])[0]
    assert record.frames.shape == (1, 1, 12) and np.array_equal(record.frames[0, 0], expected.argmax(dim=1).numpy())
    assert np.array_equal(record.most_attended, expected.argmax(dim=1).numpy())


def test_windows_of_long_rows_are_mapped_back_to_their_frames() -> None:
    """An output and follower longer than the windows: every output frame gets its weights over every follower
    frame, which sum with the leading tokens' share to one."""
    attention = _module()
    lengths = [50, 70, 50]
    plan = WindowPlan.of(lengths, 70, 20)
    mixed, _ = windowed_attention(plan, [OutputRows(0, (1,))], 2)
    x = torch.randn(len(plan.owner), 21, 16)
    padding = torch.cat([torch.zeros(len(plan.owner), 1, dtype=torch.bool), ~plan.frame_mask()], dim=1)
    recorder = AttentionRecorder(mixed, plan, 2, [(1,)], lengths, [0])
    with torch.no_grad():
        recorder(attention, x, padding)
    weights = recorder.sums[0][0]
    assert weights.shape == (50, 70) and bool((weights > 0).all())
    lead_share = []
    for window, leader in zip(mixed.outs, mixed.leaders):  # per output window (its queries its leader window's),
        q = attention.project(
            x[leader : leader + 1], 0
        )  # the share its frames give the follower windows' leading tokens
        keys = torch.cat([attention.project(x[w : w + 1], 1) for w in mixed.followers[0]], dim=2)
        allowed = ~torch.cat([padding[w] for w in mixed.followers[0]])[None, None, None, :]
        maps = attention_maps(q, keys, allowed).mean(dim=1)[0, 1:]
        lead_share.append((plan.start[window], plan.length[window], maps[:, ::21].sum(dim=1)))
    share = torch.zeros(50)
    count = torch.zeros(50)
    for first, valid, lead in lead_share:
        share[first : first + valid] += lead[:valid]
        count[first : first + valid] += 1
    assert torch.allclose(weights.sum(dim=1) + share / count, torch.ones(50), atol=1e-5)


def test_momo_transfer_attention_is_read_by_momo_view(small_published: Path, steering_clips: Path) -> None:
    _transfer(small_published, "--follower", "chicken.npy", "-o", "plain.npy")
    _transfer(small_published, "--follower", "chicken.npy", "-o", "seen.npy", "--attention")
    assert np.array_equal(np.load("seen.npy"), np.load("plain.npy")), "recording attention changes nothing"
    assert not Path("plain.attention.npz").exists()
    record = read_attention(Path("seen.attention.npz"), np.load("seen.npy"))
    assert record is not None
    window = json.loads(Path("seen.json").read_text())["window"]
    frames = len(np.load("seen.npy"))
    assert record.frames.shape == (len(record.layers), len(record.timesteps), frames)
    assert record.maps.shape == (len(record.layers), frames, len(np.load("chicken.npy")))
    assert list(record.layers) == window["layers"]
    assert sorted(record.timesteps) == window["steps"], "the mixed timesteps (the model's trained ones here)"
    assert bool((record.maps.sum(axis=-1) <= 1 + 1e-5).all()) and bool((record.weight > 0).all())
    result = CliRunner().invoke(app, ["view", "seen.npy", "-o", "seen.html"])
    assert result.exit_code == 0, result.output
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', Path("seen.html").read_text(), re.S)[1])
    output = next(f for f in data["figures"] if f["role"] == "output")
    assert output["attended"] == record.most_attended.tolist()
    assert data["figures"][output["attended_of"]]["role"] == "follower"
    np.save("seen.npy", np.load("seen.npy") * 1.01)  # features the record does not explain
    assert attended_frames(Path("seen.npy")) is None
