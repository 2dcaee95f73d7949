"""Predictors built by wrapping the denoiser: guidance, attention mixing, and which rows are denoised.

DDIM (`ddim.py`) needs a `Predictor`: (x_t of the whole batch, t) -> x0. The wrappers here build one in layers, in
the manner of k-diffusion's model wrappers, so that a MoMo transfer reads `ddim_sample(rows(mixing(guided(net))))`:

- `guided` turns the denoiser into a `RowPredictor` with classifier-free guidance per row;
- `mixing` makes it mix attention (MoMo) at the timesteps and layers of a window;
- `every_row` makes a `Predictor` of it; `rows_from` makes one that drops rows (the members of a transfer) once
  below a timestep nothing that is kept depends on them;
- `imposing` overwrites chosen channels of chosen rows' x0 at every step (a transfer output given its leader's foot
  contacts or root motion), so the network generates the rest of the motion to fit them.

A `RowPredictor` sees a subset of the batch: (x_t of those rows, t, their indices into the batch, per-layer
self-attention processors or None) -> their x0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

from momo_tools.diffusion.ddim import Predictor
from momo_tools.diffusion.guidance import guided_prediction
from momo_tools.model.attention import AttentionProcessor
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.text_features import TextFeatures

Processors = Sequence[AttentionProcessor | None] | None
RowPredictor = Callable[[Tensor, int, Tensor, Processors], Tensor]


def autocast(like: Tensor, dtype: torch.dtype | None) -> torch.autocast:
    """The network under autocast in `dtype` (e.g. torch.bfloat16, float32 accumulation); off when None."""
    return torch.autocast(like.device.type, dtype=dtype or torch.bfloat16, enabled=dtype is not None)


def guided(
    denoiser: Denoiser, text: TextFeatures, frame_mask: Tensor, scales: Tensor, dtype: torch.dtype | None = None
) -> RowPredictor:
    """x0 = uncond + s * (cond - uncond) per row (one network pass; rows with s = 1 skip the unconditional half),
    the network under autocast in `dtype`, the result in x_t's dtype."""

    def predict(x: Tensor, t: int, rows: Tensor, self_attention: Processors = None) -> Tensor:
        with autocast(x, dtype):
            x0 = guided_prediction(
                denoiser, x, t, text.rows(rows), frame_mask[rows.to(frame_mask.device)], scales[rows], self_attention
            )
        return x0.to(x.dtype)

    return predict


def mixing(
    predict: RowPredictor, processor: AttentionProcessor, layers: frozenset[int], steps: frozenset[int], n_layers: int
) -> RowPredictor:
    """`predict` with `processor` as the self-attention of `layers` at timesteps `steps` (the whole batch then:
    the processor's row indices refer to it)."""
    processors = [processor if layer in layers else None for layer in range(n_layers)]

    def predict_mixed(x: Tensor, t: int, rows: Tensor, self_attention: Processors = None) -> Tensor:
        return predict(x, t, rows, processors if t in steps else self_attention)

    return predict_mixed


def every_row(predict: RowPredictor) -> Predictor:
    """A predictor of the whole batch."""

    def full(x: Tensor, t: int) -> Tensor:
        return predict(x, t, torch.arange(len(x)), None)

    return full


def rows_from(predict: RowPredictor, kept: Tensor, below: int) -> Predictor:
    """The whole batch down to timestep `below`, then only the rows `kept`. The other rows' predictions from then on
    are their x_t, a placeholder: their results must not be used."""

    def partial(x: Tensor, t: int) -> Tensor:
        if t >= below:
            return predict(x, t, torch.arange(len(x)), None)
        x0 = x.clone()
        rows = kept.to(x.device)
        x0[rows] = predict(x[rows], t, kept, None)
        return x0

    return partial


def imposing(
    predict: Predictor, rows: Tensor, channels: Tensor, values: Tensor | None = None, sources: Tensor | None = None
) -> Predictor:
    """`predict` with x0[rows][..., channels] replaced at every step (`channels` a [F] bool mask) by `values`
    [len(rows), T, F], or where `values` is None by the same step's x0 of the rows `sources`: inpainting in x0, as
    DDIM's update then carries the imposed channels into x_t."""

    def imposed(x: Tensor, t: int) -> Tensor:
        x0 = predict(x, t)
        target = rows.to(x.device)
        if values is not None:
            given = values.to(x0)
        else:
            assert sources is not None  # `imposing` takes values or sources
            given = x0[sources.to(x.device)]
        x0[target] = torch.where(channels.to(x.device), given, x0[target])
        return x0

    return imposed
