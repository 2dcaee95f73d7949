"""The model's dropout: torch.nn.Dropout's distribution from faster draws, in the layers and in attention maps."""

from __future__ import annotations

import torch

from momo_tools.model.attention import Attention
from momo_tools.model.dropout import Dropout, dropped


def test_dropped_zeroes_a_tenth_and_scales_the_rest_with_the_gradient_to_match() -> None:
    torch.manual_seed(0)
    x = torch.randn(1000, 1000, requires_grad=True)
    y = dropped(x, 0.1)
    kept = y != 0
    assert abs(kept.float().mean().item() - 0.9) < 0.002
    assert torch.allclose(y[kept], x[kept] / 0.9)
    y.sum().backward()
    assert torch.allclose(x.grad, kept.float() / 0.9)
    other = dropped(x, 0.1) != 0
    assert (other != kept).float().mean() > 0.1, "each call draws a new mask"
    torch.manual_seed(0)
    torch.randn(1000, 1000)
    assert torch.equal(dropped(x.detach(), 0.1) != 0, kept), "torch's seed decides the mask"


def test_dropout_acts_only_while_training() -> None:
    layer, x = Dropout(0.1), torch.randn(64, 64)
    assert not torch.equal(layer(x), x)
    assert torch.equal(layer.eval()(x), x) and torch.equal(Dropout(0.0)(x), x)


def test_attention_maps_dropped_in_training_average_to_the_undropped_output_and_ignore_padding() -> None:
    """E[dropout(P) V] = P V: the explicit training path's mean over many draws is the fused kernel's output, and a
    padded key's value never reaches it."""
    torch.manual_seed(0)
    attention = Attention(16, 2, dropout=0.1)
    x = torch.randn(3, 7, 16)
    padding = torch.zeros(3, 7, dtype=torch.bool)
    padding[1, 5:] = True
    expected = attention.eval().attend(x, x, x, padding)
    attention.train()
    draws = torch.stack([attention.attend(x, x, x, padding) for _ in range(4000)])
    assert (draws.mean(0) - expected).abs().max() < 0.02
    assert (draws[0] - expected).abs().max() > 0.05, "a single draw drops weights"
    poisoned = x.clone()
    poisoned[1, 5:] = 1e6
    q, k, v = attention.project(x, 0), attention.project(x, 1), attention.project(poisoned, 2)
    torch.manual_seed(1)
    clean = attention.weigh(q, k, attention.project(x, 2), ~padding[:, None, None, :])
    torch.manual_seed(1)
    assert torch.allclose(attention.weigh(q, k, v, ~padding[:, None, None, :]), clean)
