"""Generation and inversion of motion batches with a loaded model: prompts and lengths in, tensors out.

Tensors are normalised features [B, T, F]; T is the longest length, shorter motions are padded and masked. A motion
longer than the model's training crops is denoised as overlapping windows (`windows.py`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from momo_tools.diffusion.ddim import Predictor, StepCallback, ddim_invert, ddim_sample
from momo_tools.diffusion.predictors import every_row, guided
from momo_tools.diffusion.windows import WindowPlan
from momo_tools.errors import MomoError
from momo_tools.model.motion_model import MotionModel
from momo_tools.model.text_encoders import PromptEncoder
from momo_tools.model.text_features import TextFeatures


def frame_mask(lengths: Sequence[int], frames: int | None = None, device: torch.device | str = "cpu") -> Tensor:
    """[B, T] True for the first `lengths[b]` frames."""
    frames = max(lengths) if frames is None else frames
    return torch.arange(frames, device=device)[None] < torch.tensor(list(lengths), device=device)[:, None]


def padded_batch(rows: Sequence[Tensor | np.ndarray], frames: int | None = None) -> Tensor:
    """[B, T, F] float32 of rows [T_b, F], zero-padded (or cut) to T frames (default: the longest), on the rows'
    device."""
    tensors = [torch.as_tensor(row, dtype=torch.float32) for row in rows]
    frames = max(len(row) for row in tensors) if frames is None else frames
    batch = torch.zeros(len(tensors), frames, tensors[0].shape[1], device=tensors[0].device)
    for index, row in enumerate(tensors):
        batch[index, : min(len(row), frames)] = row[:frames]
    return batch


def guidance_scales(model: MotionModel, scale: float | Sequence[float], batch: int) -> Tensor:
    scales = torch.as_tensor(scale, dtype=torch.float32).expand(batch).clone()
    if not model.guidance_supported and bool((scales != 1).any()):
        raise MomoError("this model was trained without condition dropout, so it cannot be guided: use guidance 1")
    return scales


def _guided_predictor(
    model: MotionModel,
    text: TextFeatures,
    scales: Tensor,
    batch: Tensor,
    lengths: Sequence[int],
    dtype: torch.dtype | None,
) -> Predictor:
    """The guided predictor of a batch [B, T, F] whose rows have `lengths`; rows longer than the model's training
    crops are predicted as overlapping windows blended back (`windows.py`)."""
    plan = WindowPlan.of(lengths, batch.shape[1], model.training_frames)
    if plan.is_identity:
        mask = frame_mask(lengths, batch.shape[1], batch.device)
        return every_row(guided(model.denoiser, text, mask, scales, dtype))
    windows = guided(
        model.denoiser, text.rows(plan.owner), plan.frame_mask(batch.device), scales[list(plan.owner)], dtype
    )
    return plan.around(every_row(windows))


def generate(
    model: MotionModel,
    encoder: PromptEncoder,
    prompts: Sequence[str],
    noise: Tensor,
    lengths: Sequence[int],
    guidance: float | Sequence[float] = 2.5,
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
) -> Tensor:
    """DDIM (eta 0) from `noise` [B, T, F] with classifier-free guidance per sample; `dtype` as in
    `predictors.autocast`."""
    text = encoder.encode(prompts).to(noise.device, noise.dtype)
    scales = guidance_scales(model, guidance, len(prompts))
    return ddim_sample(_guided_predictor(model, text, scales, noise, lengths, dtype), noise, model.schedule, on_step)


def invert(
    model: MotionModel,
    encoder: PromptEncoder,
    prompts: Sequence[str],
    motions: Tensor,
    lengths: Sequence[int],
    on_step: StepCallback | None = None,
    dtype: torch.dtype | None = None,
) -> Tensor:
    """DDIM inversion of normalised motions [B, T, F], each with its own prompt, conditional and unguided."""
    text = encoder.encode(prompts).to(motions.device, motions.dtype)
    predictor = _guided_predictor(model, text, torch.ones(len(prompts)), motions, lengths, dtype)
    return ddim_invert(predictor, motions, model.schedule, on_step)
