"""Mixing beyond self-attention (`--mix`): an output's cross-attention or feed-forward results are its followers'
results of the same block, weighed as the mixed self-attention weighs their frames. Held against a layer computed by
hand, against the maps the capturing processor records, and through `momo transfer` (option, manifest, sidecar)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from momo_tools.errors import MomoError, SettingError
from momo_tools.model.attention import BlockMixing, CapturingAttention, MixedAttention
from momo_tools.pipeline.transfer.manifest import mix_of
from momo_tools.pipeline.transfer.steering import Steering
from momo_tools.transfer.mixing_window import MixingWindow
from tests.test_denoiser import inputs, tiny
from tests.test_model_commands import momo
from tests.test_steering import _led_by_walk, _transfer

LEADER, FOLLOWER, OUT = 0, 1, 2


def _by_hand(layer, x: torch.Tensor, memory: torch.Tensor, blocks: set[str]) -> torch.Tensor:
    """The output row of a decoder layer whose self-attention mixes (queries of row 0, keys and values of row 1) and
    whose `blocks` take row 1's results weighed by those attention maps averaged over heads, from the weights."""
    attn, d, heads = layer.self_attn, layer.self_attn.width, layer.self_attn.heads
    w, b = attn.in_proj_weight, attn.in_proj_bias

    def split(t: torch.Tensor) -> torch.Tensor:  # [S, D] -> [H, S, D/H]
        return t.view(t.shape[0], heads, d // heads).transpose(0, 1)

    q = split(x[LEADER] @ w[:d].T + b[:d])
    k = split(x[FOLLOWER] @ w[d : 2 * d].T + b[d : 2 * d])
    v = split(x[FOLLOWER] @ w[2 * d :].T + b[2 * d :])
    maps = (q @ k.transpose(-1, -2) / math.sqrt(d // heads)).softmax(-1)  # [H, S, S]
    mixed = attn.out_proj((maps @ v).transpose(0, 1).reshape(-1, d))

    def own_layer(row: torch.Tensor, sa: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A row through the layer with self-attention result `sa`: (after norm1, the CA result, after norm2)."""
        h1 = layer.norm1(row + sa)
        ca = layer.cross_attn.attend(h1[None], memory[None], memory[None], None)[0]
        return h1, ca, layer.norm2(h1 + ca)

    follower_sa = layer.self_attn(x[FOLLOWER : FOLLOWER + 1], None)[0]
    _, follower_ca, follower_h2 = own_layer(x[FOLLOWER], follower_sa)
    follower_ff = layer.feed_forward(follower_h2)
    route = maps.mean(0)  # [S_q, S_k]
    h1, ca, h2 = own_layer(x[OUT], mixed)
    if "cross-attention" in blocks:
        h2 = layer.norm2(h1 + route @ follower_ca)
    ff = route @ follower_ff if "feed-forward" in blocks else layer.feed_forward(h2)
    return layer.norm3(h2 + ff)


@pytest.mark.parametrize("blocks", [{"feed-forward"}, {"cross-attention"}, {"cross-attention", "feed-forward"}])
def test_a_mixed_block_takes_the_followers_results_where_the_attention_draws_on_them(blocks: set[str]) -> None:
    model = tiny(leading="none", memory="cond", layers=1)
    layer = model.layers[0]
    x = torch.randn(3, 7, 32, generator=torch.Generator().manual_seed(1))
    memory = torch.randn(1, 5, 32, generator=torch.Generator().manual_seed(2)).expand(3, -1, -1)  # one prompt
    mixed = MixedAttention(outs=(OUT,), leaders=(LEADER,), followers=((FOLLOWER,),))
    with torch.no_grad():
        plain_mixed = layer(x, None, memory, None, mixed)
        routed = layer(x, None, memory, None, BlockMixing(mixed, mixed, frozenset(blocks)))
        expected = _by_hand(layer, x, memory[0], blocks)
    assert torch.allclose(routed[OUT], expected, atol=1e-5)
    assert torch.equal(routed[:OUT], plain_mixed[:OUT]), "the leader and the follower are denoised as before"
    assert not torch.allclose(routed[OUT], plain_mixed[OUT], atol=1e-3)


def test_no_block_beyond_self_attention_is_the_mixed_attention_itself() -> None:
    model = tiny(leading="tcond", memory="cond")
    x, t, text, mask = inputs(batch=3)
    mixed = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),))
    with torch.no_grad():
        assert torch.equal(
            model(x, t, text, mask, [None, BlockMixing(mixed, mixed, frozenset())]),
            model(x, t, text, mask, [None, mixed]),
        )


def test_routing_follows_the_recorded_maps_over_two_followers_and_a_blend() -> None:
    """Routing a block whose result names each (row, token) gives each output token the attention maps themselves:
    the followers' tokens in the order the mixed attention concatenates them, padding, dropped keys and blend
    weights included."""
    model = tiny(leading="tcond", memory="cond", layers=1)
    x, t, text, mask = inputs(batch=4, frames=6)
    mask[1, 4:] = False
    mixed = MixedAttention(outs=(3,), leaders=(0,), followers=((1, 2),), weights=((0.25, 0.75),))
    capture = CapturingAttention(inner=mixed)
    with torch.no_grad():
        model(x, t, text, mask, [capture])
        h = model.input_proj(x)
        time = model.time_mlp(model.positions[t])
        leading = model._leading_token(time, text)
        h = torch.cat([leading[:, None], h], dim=1) + model.positions[:7]
        padding = torch.cat([torch.zeros(4, 1, dtype=torch.bool), ~mask], dim=1)
        routing = mixed.routing(model.layers[0].self_attn, h, padding, frozenset({"feed-forward"}))
    names = F.one_hot(torch.arange(4 * 7), 4 * 7).float().view(4, 7, 28)  # result[row, token] = one-hot of its name
    routed = routing.route("feed-forward", names)[3].view(7, 4, 7)  # [S_q, row, token]
    recorded = capture.calls[-1]["maps"][0].mean(0).view(7, 2, 7)  # [S_q, follower, token]
    assert torch.allclose(routed[:, 1:3], recorded, atol=1e-6)
    assert float(routed[:, 1, 5:].abs().max()) == 0.0, "follower 1's padding draws nothing"
    assert torch.equal(routing.route("cross-attention", names), names), "a block not mixed is left alone"


def test_mix_is_checked_and_read_in_any_order() -> None:
    assert mix_of(["feed-forward,cross-attention"]) == ("cross-attention", "feed-forward")
    assert mix_of("feed-forward") == ("feed-forward",)
    assert Steering(mix=("cross-attention",)).record()["mix"] == ["cross-attention"]
    assert "mix" not in Steering().record(), "a default output's record is as before"
    with pytest.raises(SettingError, match="mix"):
        Steering(mix=mix_of("self-attention,feed-forward"))
    with pytest.raises(MomoError, match="cannot mix"):
        MixingWindow(frozenset({1}), frozenset({10}), frozenset({"norm"}))


def test_mix_reaches_the_transfer_by_option_and_manifest(small_published: Path, steering_clips: Path) -> None:
    tiny_model = small_published
    _transfer(tiny_model, "--follower", "chicken.npy", "-o", "plain.npy")
    _transfer(tiny_model, "--follower", "chicken.npy", "-o", "ff.npy", "--mix", "feed-forward")
    _transfer(tiny_model, "--follower", "chicken.npy", "-o", "both.npy", "--mix", "feed-forward,cross-attention")
    outputs = {name: np.load(f"{name}.npy") for name in ("plain", "ff", "both")}
    assert not np.array_equal(outputs["ff"], outputs["plain"]) and not np.array_equal(outputs["both"], outputs["ff"])
    assert all(np.isfinite(output).all() for output in outputs.values())
    assert json.loads(Path("both.json").read_text())["steering"]["mix"] == ["cross-attention", "feed-forward"]
    Path("jobs.jsonl").write_text(
        json.dumps({"leader": "walk.npy", "follower": "chicken.npy", "out": "m.npy", "mix": "feed-forward"}) + "\n"
    )
    result = momo(tiny_model, "transfer", "--manifest", "jobs.jsonl")
    assert result.exit_code == 0, result.output
    assert np.array_equal(np.load("m.npy"), outputs["ff"])
    redone = momo(tiny_model, "transfer", "--leader", "walk.npy", "--follower", "chicken.npy", "-o", "plain.npy")
    assert redone.exit_code == 0 and "kept" in redone.output
    again = _led_by_walk(tiny_model, "--follower", "chicken.npy", "-o", "plain.npy", "--mix", "feed-forward")
    assert again.exit_code == 0 and np.array_equal(np.load("plain.npy"), outputs["ff"]), "another mix is redone"
    refused = _led_by_walk(tiny_model, "--follower", "chicken.npy", "-o", "x.npy", "--mix", "norm")
    assert refused.exit_code != 0 and "norm" in refused.output and not Path("x.npy").exists()
