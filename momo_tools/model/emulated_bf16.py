"""bf16 autocast's numerics at float32 speed, for CPUs without bf16 units.

On such a CPU `--dtype bf16` runs its matrix products in emulated bf16, about 4x slower than float32, so judging
bf16 on a whole evaluation suite would take hours. Under autocast the bf16 products take bf16 operands, accumulate
in float32 and round their result to bf16. The product of two bf16 numbers is exact in float32, so a float32 product
of the same operands, rounded to bf16 afterwards, gives the same result up to the order of the float32 sums. This
mode does that for the network's products (its linear layers and attention) while autocast decides, as it does on
bf16 hardware, which operations run in bf16; everything else (GELU, residual sums, layer norms) runs as it would
there. Sums in another order round some elements to the neighbouring bf16 number, and those differences grow
through the layers: a forward of the default model lands as far from real bf16 as this CPU's two real bf16 kernels
(oneDNN's and ATen's) land from each other, and as far from float32 as they do (tests/test_emulated_bf16.py). What
it does not give is bf16 hardware's speed.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.utils._python_dispatch import TorchDispatchMode

aten = torch.ops.aten
PRODUCTS = {aten.mm.default, aten.addmm.default, aten.bmm.default, aten.baddbmm.default}
FLASH_ATTENTION = aten._scaled_dot_product_flash_attention_for_cpu.default


class EmulatedBf16(TorchDispatchMode):
    """Inside `with EmulatedBf16():`, bf16 matrix products and CPU attention run in float32 on the same bf16 operands
    and round to bf16 where bf16 kernels do."""

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if not any(isinstance(arg, Tensor) and arg.dtype == torch.bfloat16 for arg in args):
            return func(*args, **kwargs)
        if func in PRODUCTS:
            with _no_autocast(args):
                return func(*[_widened(arg) for arg in args], **kwargs).to(torch.bfloat16)
        if func is FLASH_ATTENTION:
            with _no_autocast(args):
                return _attention(*args, **kwargs)
        return func(*args, **kwargs)


def _no_autocast(args) -> torch.autocast:
    """Autocast off for the float32 work: left on, it would cast the widened operands back to bf16."""
    device = next(arg.device.type for arg in args if isinstance(arg, Tensor))
    return torch.autocast(device, enabled=False)


def _widened(value):
    return value.float() if isinstance(value, Tensor) and value.dtype == torch.bfloat16 else value


def _attention(
    query: Tensor,
    key: Tensor,
    value: Tensor,
    dropout_p: float = 0.0,
    is_causal: bool = False,
    *,
    attn_mask: Tensor | None = None,
    scale: float | None = None,
) -> tuple[Tensor, Tensor]:
    """The CPU flash kernel's rounding in one key block: scores and softmax sums in float32, the unnormalised
    probabilities rounded to bf16 for their product with the values, the output rounded to bf16."""
    if dropout_p or is_causal:
        raise NotImplementedError("emulated bf16 attention without dropout or a causal mask only")
    q, k, v = query.float(), key.float(), value.float()
    scores = q @ k.transpose(-2, -1) * (scale if scale is not None else q.shape[-1] ** -0.5)
    if attn_mask is not None:  # additive by now: SDPA turns a boolean mask into 0 / -inf of the query's dtype
        scores = scores + attn_mask.float()
    peak = scores.amax(dim=-1, keepdim=True)
    weights = torch.exp(scores - peak)
    total = weights.sum(dim=-1, keepdim=True)
    out = (weights.to(torch.bfloat16).float() @ v) / total
    logsumexp = (peak + total.log()).squeeze(-1)
    return out.to(torch.bfloat16), logsumexp
