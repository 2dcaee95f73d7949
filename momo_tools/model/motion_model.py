"""A loaded model: the denoiser with everything needed to use it (diffusion, normaliser, text encoder, identity)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from momo_tools.model.denoiser import Denoiser
from momo_tools.model.schedule import NoiseSchedule

ASSETS = Path(__file__).resolve().parents[1] / "assets"


@dataclass(frozen=True)
class TextEncoderSpec:
    """Which encoders a model was trained with: `tokens` feed cross-attention, `sentence` the leading token.

    Names: "distilbert" (768-d tokens), "clip" (CLIP ViT-B/32 512-d sentence), "minilm" (all-MiniLM-L6-v2, 384-d).
    """

    tokens: str | None
    sentence: str | None


@dataclass(frozen=True)
class Normaliser:
    """HumanML3D-style z-scoring of the 263 features."""

    mean: np.ndarray
    std: np.ndarray

    def normalise(self, features: Tensor) -> Tensor:
        return (features - torch.as_tensor(self.mean, device=features.device)) / torch.as_tensor(
            self.std, device=features.device
        )

    def denormalise(self, features: Tensor) -> Tensor:
        return features * torch.as_tensor(self.std, device=features.device) + torch.as_tensor(
            self.mean, device=features.device
        )

    @property
    def content_hash(self) -> str:
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.mean, dtype=np.float32).tobytes())
        digest.update(np.ascontiguousarray(self.std, dtype=np.float32).tobytes())
        return digest.hexdigest()


def humanml3d_normaliser() -> Normaliser:
    """HumanML3D's own Mean/Std (bundled; MIT licence beside them), which the published models use."""
    folder = ASSETS / "humanml3d"
    return Normaliser(np.load(folder / "Mean.npy").astype(np.float32), np.load(folder / "Std.npy").astype(np.float32))


HUMANML3D_MAX_FRAMES = 196  # HumanML3D's longest motion (9.8 s), MDM's and MoMo's training length


@dataclass(frozen=True)
class MotionModel:
    denoiser: Denoiser
    schedule: NoiseSchedule
    normaliser: Normaliser
    text_encoder: TextEncoderSpec
    guidance_supported: bool
    content_hash: str
    source: Path
    # The longest crop it was trained on: longer motions are denoised as overlapping windows of this many frames.
    training_frames: int = HUMANML3D_MAX_FRAMES
