"""Emulated bf16 (`momo_tools.model.emulated_bf16`) against the bf16 kernels this CPU really runs: the emulation is
worth its figures only if it errs from float32 as real bf16 does and sits as close to real bf16 as two real bf16
kernels sit to each other."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

from momo_tools.io.motion_in import convert_file
from momo_tools.model.emulated_bf16 import PRODUCTS, EmulatedBf16
from momo_tools.pipeline.runtime import open_runtime

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


class AtenBf16Products(TorchDispatchMode):
    """bf16 products through ATen's own bf16 matrix kernels instead of oneDNN's: a second real bf16 implementation."""

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func in PRODUCTS and any(isinstance(arg, torch.Tensor) and arg.dtype == torch.bfloat16 for arg in args):
            with torch.autocast("cpu", enabled=False):
                return func(
                    *[arg.contiguous() if isinstance(arg, torch.Tensor) else arg for arg in args], **(kwargs or {})
                )
        return func(*args, **(kwargs or {}))


def test_a_linear_layer_rounds_as_bf16_kernels_do() -> None:
    torch.manual_seed(0)
    x, weight, bias = torch.randn(300, 256), torch.randn(512, 256), torch.randn(512)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        real = torch.nn.functional.linear(x, weight, bias)
        with EmulatedBf16():
            emulated = torch.nn.functional.linear(x, weight, bias)
    exact = torch.nn.functional.linear(x, weight, bias)
    assert emulated.dtype == real.dtype == torch.bfloat16
    assert (emulated == real).float().mean() > 0.999  # 99.994 % here: the rest one bf16 step apart
    assert (emulated.float() - exact).abs().max() < 2**-7 * exact.abs().max()  # bf16's rounding, no more


def test_the_default_model_errs_from_float32_as_real_bf16_does() -> None:
    runtime = open_runtime(device="cpu")
    network = runtime.model.denoiser.eval()
    torch.manual_seed(0)
    x, mask = torch.randn(3, 120, 263), torch.ones(3, 120, dtype=torch.bool)
    mask[2, 80:] = False
    text = runtime.encoder.encode(["a person walks forward", "a zombie walks", "someone jumps"])
    t = torch.tensor([90, 40, 5])
    with torch.no_grad():
        exact = network(x, t, text, mask)
        runs = {}
        for name, mode in (("oneDNN", contextlib.nullcontext), ("ATen", AtenBf16Products), ("emulated", EmulatedBf16)):
            with torch.autocast("cpu", dtype=torch.bfloat16), mode():
                runs[name] = network(x, t, text, mask).float()
    valid = mask.unsqueeze(-1).expand_as(exact)

    def apart(a: torch.Tensor, b: torch.Tensor) -> float:
        return float((a - b).abs()[valid].mean())

    bf16_error = apart(runs["oneDNN"], exact)
    # Measured: 0.00170 real, 0.00172 emulated from float32; 0.00102 between the two real kernels, 0.00111 emulated
    # from either (at B = 4, T = 196).
    assert 0.8 < apart(runs["emulated"], exact) / bf16_error < 1.25
    assert 0.8 < apart(runs["ATen"], exact) / bf16_error < 1.25
    between_real = apart(runs["ATen"], runs["oneDNN"])
    if between_real == 0.0:  # e.g. a CPU with AMX bf16 units, where ATen's products go to oneDNN's kernel
        pytest.skip(
            "this CPU gives ATen's and oneDNN's bf16 products bit for bit alike: the emulation's closeness "
            "to real bf16 has no second real kernel to be measured against"
        )
    assert apart(runs["emulated"], runs["oneDNN"]) < 1.5 * between_real
    assert apart(runs["emulated"], runs["ATen"]) < 1.5 * between_real


def test_the_output_layer_stays_in_float32_under_bf16_autocast() -> None:
    """x0 is not rounded to bf16: each frame's rounding error would be frame-to-frame noise, which the jitter
    figures pick up (+4.5 % on generated motions before, +1.2 % now, benchmarks/bf16_figures.py)."""
    runtime = open_runtime(device="cpu")
    network = runtime.model.denoiser.eval()
    features, _ = convert_file(EXAMPLES / "cmu" / "walk.bvh")
    walk = runtime.model.normaliser.normalise(torch.from_numpy(features[:100]).float())
    torch.manual_seed(1)
    x = torch.stack([0.99 * walk + 0.1 * torch.randn_like(walk), 0.7 * walk + 0.7 * torch.randn_like(walk)])
    mask, t = torch.ones(2, len(walk), dtype=torch.bool), torch.tensor([3, 40])
    text = runtime.encoder.encode(["a person walks"] * 2)
    with torch.no_grad():
        exact = network(x, t, text, mask)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            bf16 = network(x, t, text, mask)
    assert bf16.dtype == torch.float32
    error, rounded_error = (bf16 - exact).abs().mean(), (bf16.bfloat16().float() - exact).abs().mean()
    assert error < 0.7 * rounded_error, (error, rounded_error)  # about half: 0.00097 against 0.00193 measured
