"""What a denoiser is made of, as one small record: enough to build it, save it and load it again."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

TOKEN_MODES = ("none", "t", "tcond", "cond")
# Far beyond any motion model, small enough that a corrupt description fails at once instead of allocating for it.
SIZE_BOUNDS = {
    "n_features": (1, 4096),
    "width": (1, 8192),
    "layers": (1, 128),
    "heads": (1, 256),
    "ff_size": (1, 65536),
    "token_dim": (1, 8192),
    "sentence_dim": (1, 8192),
    "max_positions": (1, 100_000),
}


@dataclass(frozen=True)
class DenoiserConfig:
    """Shape of an MDM-style denoiser.

    `arch` "decoder" has self-attention, cross-attention to text tokens and a feed-forward block per layer; "encoder"
    has no cross-attention and conditions only through the leading token. `leading` and `memory` say what the leading
    token and the cross-attention memory are made of (the published `emb_trans_dec = cls_<leading>_cross_<memory>`):
    nothing, the timestep embedding, timestep + text, or text alone.

    `prediction` says what the network's output is. "x0" (MDM, MoMo, every published checkpoint): the clean motion.
    "v" (Salimans & Ho 2022): v = sqrt(alpha_bar) eps - sqrt(1 - alpha_bar) x0, read back as
    x0 = sqrt(alpha_bar) x_t - sqrt(1 - alpha_bar) v, so at low noise the estimate is mostly its own input. A model
    trained on a few thousand clips in x0 snaps an unseen motion to the training clips even at the lowest noise level
    (what made inversion miss by 7 cm); in v its estimate there stays close to its input. Either way the denoiser
    returns the x0 estimate.
    """

    arch: Literal["decoder", "encoder"] = "decoder"
    n_features: int = 263
    width: int = 512
    layers: int = 12
    heads: int = 4
    ff_size: int = 1024
    dropout: float = 0.1
    leading: str = "tcond"
    memory: str = "cond"
    token_dim: int | None = 768
    sentence_dim: int | None = 512
    mask_frames: bool = True
    max_positions: int = 1000
    prediction: Literal["x0", "v"] = "x0"

    def __post_init__(self) -> None:
        for name, (least, most) in SIZE_BOUNDS.items():
            value = getattr(self, name)
            if value is None and name in ("token_dim", "sentence_dim"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
                raise ValueError(f"{name} must be a whole number from {least} to {most}, not {value!r}")
        if not (isinstance(self.dropout, (int, float)) and 0 <= self.dropout < 1):
            raise ValueError(f"dropout must be in [0, 1), not {self.dropout!r}")
        if not isinstance(self.mask_frames, bool):
            raise ValueError(f"mask_frames must be true or false, not {self.mask_frames!r}")
        if self.prediction not in ("x0", "v"):
            raise ValueError(f"unknown prediction {self.prediction!r} (x0 or v)")
        if self.arch not in ("decoder", "encoder"):
            raise ValueError(f"unknown architecture {self.arch!r} (decoder or encoder)")
        for name in ("leading", "memory"):
            if getattr(self, name) not in TOKEN_MODES:
                raise ValueError(f"{name} must be one of {', '.join(TOKEN_MODES)}, not {getattr(self, name)!r}")
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not divisible by {self.heads} heads")
        if self.arch == "encoder" and self.memory != "none":
            raise ValueError("an encoder has no cross-attention memory: use memory='none'")
        if "cond" in self.leading and self.sentence_dim is None:
            raise ValueError("a text-conditioned leading token needs a sentence feature (sentence_dim)")
        if "cond" in self.memory and self.token_dim is None and self.sentence_dim is None:
            raise ValueError("a text memory needs token features (token_dim) or a sentence feature (sentence_dim)")

    @property
    def has_leading_token(self) -> bool:
        return self.leading != "none"

    @property
    def has_cross_attention(self) -> bool:
        return self.arch == "decoder" and self.memory != "none"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> DenoiserConfig:
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown denoiser settings: {', '.join(unknown)}")
        return cls(**data)
