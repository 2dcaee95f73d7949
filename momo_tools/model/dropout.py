"""Dropout whose mask comes from uniform draws compared with p: the same distribution as `torch.nn.Dropout`, drawn
faster. torch's Bernoulli draws took a quarter of a training step on a CPU (profiled on the default model: 1.03 of
4.25 s over two steps), its uniform draws 0.56 of 3.61 s; on a CPU the uniform draws come from numpy's generator
(PCG64), about 2.7 times faster again, seeded from torch's, so `torch.manual_seed` still decides every mask."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn


def dropped(x: Tensor, p: float) -> Tensor:
    """`x` with each element zeroed with probability `p` and the rest scaled by 1 / (1 - p)."""
    if x.device.type == "cpu":
        generator = np.random.default_rng(int(torch.randint(0, 2**62, (1,))))
        keep = torch.from_numpy(generator.random(x.shape, dtype=np.float32) >= p)
    else:
        keep = torch.rand(x.shape, device=x.device) >= p  # drawn in float32 also under bf16 autocast
    return x * (keep * (1 / (1 - p))).to(x.dtype)


class Dropout(nn.Module):
    """`dropped` in training mode with p > 0, the identity otherwise (no parameters, as `torch.nn.Dropout`)."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = p

    def forward(self, x: Tensor) -> Tensor:
        return dropped(x, self.p) if self.training and self.p > 0 else x
