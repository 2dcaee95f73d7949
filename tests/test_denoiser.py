"""The denoiser's conditioning modes, padding masks, the capturing processor and what each depends on."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
import torch

from momo_tools.model.attention import CapturingAttention, MixedAttention
from momo_tools.model.config import TOKEN_MODES, DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.schedule import make_schedule
from momo_tools.model.text_features import TextFeatures


def inputs(seed: int = 0, batch: int = 3, frames: int = 10):
    g = torch.Generator().manual_seed(seed)
    text = TextFeatures(
        torch.randn(batch, 4, 24, generator=g),
        torch.ones(batch, 4, dtype=torch.bool),
        torch.randn(batch, 16, generator=g),
    )
    return (
        torch.randn(batch, frames, 263, generator=g),
        torch.full((batch,), 30),
        text,
        torch.ones(batch, frames, dtype=torch.bool),
    )


def tiny(**changes) -> Denoiser:
    torch.manual_seed(0)
    settings = dict(width=32, layers=2, ff_size=64, token_dim=24, sentence_dim=16) | changes
    return Denoiser(DenoiserConfig(**settings)).eval()


@pytest.mark.parametrize("leading,memory", list(itertools.product(TOKEN_MODES, TOKEN_MODES)))
def test_every_decoder_mode_uses_exactly_its_conditions(leading: str, memory: str) -> None:
    model = tiny(leading=leading, memory=memory)
    x, t, text, mask = inputs()
    other = inputs(seed=1)[2]
    with torch.no_grad():
        base = model(x, t, text, mask)
        new_sentence = model(x, t, TextFeatures(text.tokens, text.token_mask, other.sentence), mask)
        new_tokens = model(x, t, TextFeatures(other.tokens, text.token_mask, text.sentence), mask)
        new_time = model(x, t + 10, text, mask)
    assert base.shape == x.shape
    assert (not torch.allclose(base, new_sentence)) == ("cond" in leading)
    assert (not torch.allclose(base, new_tokens)) == ("cond" in memory)
    assert (not torch.allclose(base, new_time)) == (leading in ("t", "tcond") or memory in ("t", "tcond"))


def test_padding_frames_do_not_reach_valid_frames_when_masked() -> None:
    x, t, text, mask = inputs()
    mask[1, 6:] = False
    changed = x.clone()
    changed[1, 6:] += 5.0
    for mask_frames in (True, False):
        model = tiny(mask_frames=mask_frames)
        with torch.no_grad():
            same = torch.allclose(model(x, t, text, mask)[1, :6], model(changed, t, text, mask)[1, :6], atol=1e-6)
        assert same == mask_frames


def test_capturing_records_what_the_mixed_attention_computes() -> None:
    model = tiny(leading="tcond", memory="cond")
    x, t, text, mask = inputs()
    mask[1, 8:] = False
    mixed = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),))
    capture = CapturingAttention(inner=mixed)
    with torch.no_grad():
        expected = model(x, t, text, mask, [None, mixed])
        captured = model(x, t, text, mask, [None, capture])
    assert torch.allclose(captured, expected, atol=1e-5)
    own, out = capture.calls  # rows 0 and 1 attending to themselves, then the output
    assert own["maps"].shape == (2, 4, 11, 11) and out["maps"].shape == (1, 4, 11, 11)
    for call in capture.calls:
        assert torch.allclose(call["maps"].sum(-1), torch.ones(call["maps"].shape[:-1]))
    assert float(out["maps"][0, :, :, 9:].abs().max()) == 0.0, "the output never attends to its follower's padding"
    assert torch.equal(out["q"][0], own["q"][0]), "the output's queries are its leader's"
    assert torch.equal(out["k"][0, :, :9], own["k"][1, :, :9]), "its keys are its follower's"


def test_capturing_wraps_plain_attention_too() -> None:
    model = tiny(leading="tcond", memory="cond")
    x, t, text, mask = inputs()
    capture = CapturingAttention()
    with torch.no_grad():
        expected = model(x, t, text, mask)
        captured = model(x, t, text, mask, [capture, capture])
    assert torch.allclose(captured, expected, atol=1e-5)
    assert len(capture.calls) == 2 and capture.calls[0]["maps"].shape == (3, 4, 11, 11)


def test_two_followers_are_concatenated_with_their_own_masks() -> None:
    """An output following rows 1 and 2 equals one following a single row that holds both, frame for frame."""
    model = tiny(leading="none", memory="cond", mask_frames=True)
    x, t, text, mask = inputs(batch=4, frames=6)
    mask[1, 4:] = False
    two = MixedAttention(outs=(3,), leaders=(0,), followers=((1, 2),))
    capture = CapturingAttention(inner=two)
    with torch.no_grad():
        model(x, t, text, mask, [capture, None])
    out = capture.calls[-1]
    assert out["k"][0].shape[1] == 12
    assert float(out["maps"][0, :, :, 4:6].abs().max()) == 0.0
    assert float(out["maps"][0, :, :, 6:12].sum()) > 0.0


def test_a_v_prediction_denoiser_keeps_its_input_at_low_noise() -> None:
    """x0 = sqrt(alpha_bar) x_t - sqrt(1 - alpha_bar) v: at t = 0 the estimate is the input give or take 2.5% of the
    network's output; at the last step it is almost the network's output alone."""
    schedule = make_schedule("cosine", 100)
    torch.manual_seed(0)
    config = DenoiserConfig(width=32, layers=2, ff_size=64, token_dim=24, sentence_dim=16)
    x0_model = Denoiser(config).eval()
    v_model = Denoiser(dataclasses.replace(config, prediction="v"), schedule.alphas_cumprod).eval()
    v_model.load_state_dict(x0_model.state_dict())
    x, _, text, mask = inputs()
    for t in (0, 50, 99):
        timesteps = torch.full((len(x),), t)
        with torch.no_grad():
            network_output = x0_model(x, timesteps, text, mask)
            estimate = v_model(x, timesteps, text, mask)
        alpha_bar = schedule.alpha_bar(t)
        expected = math.sqrt(alpha_bar) * x - math.sqrt(1 - alpha_bar) * network_output
        assert torch.allclose(estimate, expected, atol=1e-5)
        if t == 0:
            assert (estimate - x).abs().max() < 0.03 * network_output.abs().max()


def test_hard_mixed_attention_takes_the_best_matching_follower_value() -> None:
    """The latent nearest-neighbour baseline: per head, each output query gets the follower value whose key scores
    highest against the leader's query, computed here by hand."""
    from momo_tools.model.attention import Attention

    torch.manual_seed(0)
    attn = Attention(width=8, heads=2).eval()
    x = torch.randn(3, 5, 8)
    hard = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),), nearest_neighbour=(True,))
    with torch.no_grad():
        out = hard(attn, x, None)
        soft = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),))(attn, x, None)
        q, k, v = (attn.project(x, which) for which in range(3))
        best = (q[0] @ k[1].transpose(-1, -2)).argmax(dim=-1)  # [H, S]
        chosen = torch.stack([v[1, h, best[h]] for h in range(2)])[None]
        expected = attn.merge(chosen)[0]
    assert torch.allclose(out[2], expected, atol=1e-6)
    assert torch.allclose(out[:2], soft[:2]) and not torch.allclose(out[2], soft[2], atol=1e-3)


def test_hard_and_mixed_outputs_in_one_batch_equal_each_kind_alone() -> None:
    """`nearest_neighbour` is per output, so MoMo's output and the latent baseline's of one pair can share the member
    rows."""
    from momo_tools.model.attention import Attention

    torch.manual_seed(1)
    attn = Attention(width=8, heads=2).eval()
    x = torch.randn(4, 5, 8)
    x[3] = x[2]
    with torch.no_grad():
        both = MixedAttention(outs=(2, 3), leaders=(0, 0), followers=((1,), (1,)), nearest_neighbour=(False, True))(
            attn, x, None
        )
        soft = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),))(attn, x[:3], None)
        hard = MixedAttention(outs=(2,), leaders=(0,), followers=((1,),), nearest_neighbour=(True,))(attn, x[:3], None)
    assert torch.allclose(both[2], soft[2], atol=1e-6) and torch.allclose(both[3], hard[2], atol=1e-6)
    assert torch.allclose(both[:2], soft[:2], atol=1e-6)
