"""Reading model checkpoints: the published MDM/MoMo layout, EMA training dicts, and momo's own format.

Published layout: `modelNNNNNNNNN.pt` (a flat state_dict) with `args.json` beside it. Layer sizes are read from the
weights (the feed-forward width is not in args.json), the head count is the published 4, the positional-encoding
buffers and frozen `clip_model.*`/`bert_model.*` copies are ignored, and any other key that this loader does not know
is refused. A `{'model', 'model_avg'}` dict (MDM's --use_ema training) loads its EMA weights unless asked otherwise.

Own layout: a folder with `model.json` (format, denoiser config, diffusion, text encoder, normaliser) and
`weights.pt` (state_dict, mean, std). Its content hash covers both files' contents.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch

from momo_tools.errors import InputError
from momo_tools.io.atomic import write_folder_atomically
from momo_tools.io.outputs import file_sha256
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.motion_model import (
    HUMANML3D_MAX_FRAMES,
    MotionModel,
    Normaliser,
    TextEncoderSpec,
    humanml3d_normaliser,
)
from momo_tools.model.schedule import make_schedule

FORMAT = "momo-model"
FORMAT_VERSION = 1
PUBLISHED_HEADS = 4
IGNORED_PREFIXES = ("clip_model.", "bert_model.")
POSITION_BUFFERS = ("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe")
# Old MDM args.json stored emb_trans_dec as a boolean; the published MoMo loader maps it so.
TOKEN_ENCODERS = (None, "distilbert", "minilm")
SENTENCE_ENCODERS = (None, "clip", "minilm")
LEGACY_EMB_TRANS_DEC = {True: "cls_tcond_cross_tcond", False: "cls_none_cross_tcond"}


def load_model(path: str | Path, use_ema: bool = True, mask_frames: bool | None = None) -> MotionModel:
    """Load a checkpoint file (published layout) or model folder (own layout) for inference (eval mode)."""
    path = Path(path)
    if path.is_dir():
        model = load_own_model(path)
    elif path.is_file():
        model = load_published_model(path, use_ema=use_ema, mask_frames=mask_frames)
    else:
        raise InputError(path, "no such model file or folder")
    model.denoiser.eval()
    return model


# --- the published layout -------------------------------------------------------------------------------------


def load_published_model(path: Path, use_ema: bool = True, mask_frames: bool | None = None) -> MotionModel:
    args_path = path.parent / "args.json"
    if not args_path.is_file():
        raise InputError(path, f"no args.json beside the checkpoint (expected {args_path})")
    args = _json_object(args_path)
    try:
        schedule = make_schedule(args.get("noise_schedule", "cosine"), args.get("diffusion_steps", 1000))
        cond_mask_prob = float(args.get("cond_mask_prob", 0.1))
    except (TypeError, ValueError) as error:
        raise InputError(args_path, str(error)) from None
    state = _read_state_dict(path, use_ema)
    config, text_encoder = published_config(args, state, path, mask_frames)
    denoiser = Denoiser(config)
    _load_weights(denoiser, _rename_published_keys(state, args, path), path)
    return MotionModel(
        denoiser=denoiser,
        schedule=schedule,
        normaliser=humanml3d_normaliser(),
        text_encoder=text_encoder,
        guidance_supported=cond_mask_prob > 0,
        content_hash=file_sha256(path, args_path),
        source=path,
    )


def _json_object(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid JSON ({error})") from None
    if not isinstance(value, dict):
        raise InputError(path, f"holds a JSON {type(value).__name__}, not an object of settings")
    return value


def _read_state_dict(path: Path, use_ema: bool) -> dict[str, torch.Tensor]:
    try:
        loaded = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many kinds for a file that is not a checkpoint
        raise InputError(path, f"not a readable torch checkpoint ({type(error).__name__}: {error})") from None
    if isinstance(loaded, dict) and {"model", "model_avg"} <= set(loaded):
        loaded = loaded["model_avg" if use_ema else "model"]
    if not isinstance(loaded, dict) or not all(isinstance(v, torch.Tensor) for v in loaded.values()):
        raise InputError(path, "not a state_dict of tensors (nor a {'model', 'model_avg'} EMA dict)")
    return {key: value.detach() for key, value in loaded.items()}


def published_config(
    args: dict[str, Any], state: dict[str, torch.Tensor], path: Path, mask_frames: bool | None
) -> tuple[DenoiserConfig, TextEncoderSpec]:
    """The denoiser shape of a published checkpoint: sizes from the weights, semantics from args.json."""
    arch = args.get("arch", "trans_enc")
    if arch not in ("trans_dec", "trans_enc"):
        raise InputError(path, f"architecture {arch!r} is not supported (trans_dec or trans_enc)")
    prefix = "seqTransDecoder" if arch == "trans_dec" else "seqTransEncoder"
    layer_ids = {int(m.group(1)) for key in state if (m := re.match(rf"{prefix}\.layers\.(\d+)\.", key))}
    if not layer_ids or "input_process.poseEmbedding.weight" not in state:
        raise InputError(path, f"no {prefix} layers or input projection: not an {arch} checkpoint of MDM/MoMo")
    width, n_features = state["input_process.poseEmbedding.weight"].shape
    ff_size = state[f"{prefix}.layers.0.linear1.weight"].shape[0]
    encoder_type = args.get("text_encoder_type", "clip")
    if encoder_type not in ("clip", "bert"):
        raise InputError(path, f"text encoder {encoder_type!r} is not supported (clip or bert)")
    positions = state.get("sequence_pos_encoder.pe")
    if arch == "trans_enc":
        leading, memory = "tcond", "none"
    else:
        mode = args.get("emb_trans_dec", False)
        mode = LEGACY_EMB_TRANS_DEC.get(mode, mode) if isinstance(mode, bool) else mode
        match = re.fullmatch(r"cls_(none|t|tcond|cond)_cross_(none|t|tcond|cond)", str(mode))
        if not match:
            raise InputError(path, f"emb_trans_dec {mode!r} is not one of cls_<none|t|tcond|cond>_cross_<...>")
        leading, memory = match.groups()
    if encoder_type == "bert":
        token_dim = state["embed_text.weight"].shape[1] if "embed_text.weight" in state else None
        sentence_dim = state["embed_text_clip.weight"].shape[1] if "embed_text_clip.weight" in state else None
        text_encoder = TextEncoderSpec("distilbert" if token_dim else None, "clip" if sentence_dim else None)
    else:
        token_dim = None
        sentence_dim = state["embed_text.weight"].shape[1] if "embed_text.weight" in state else None
        text_encoder = TextEncoderSpec(None, "clip" if sentence_dim else None)
    if mask_frames is None:
        mask_frames = _published_mask_frames(args)
    try:
        config = DenoiserConfig(
            arch="decoder" if arch == "trans_dec" else "encoder",
            n_features=n_features,
            width=width,
            layers=max(layer_ids) + 1,
            heads=PUBLISHED_HEADS,
            ff_size=ff_size,
            leading=leading,
            memory=memory,
            token_dim=token_dim,
            sentence_dim=sentence_dim,
            mask_frames=mask_frames,
            max_positions=positions.shape[0] if positions is not None else 5000,
        )
    except ValueError as error:
        raise InputError(path, f"inconsistent checkpoint: {error}") from None
    return config, text_encoder


def _published_mask_frames(args: dict[str, Any]) -> bool:
    """MoMo checkpoints (string `cls_*` modes) always mask padding frames; MDM's follow `mask_frames` (default off)."""
    if isinstance(args.get("emb_trans_dec"), str):
        return True
    return bool(args.get("mask_frames", False))


def _rename_published_keys(state: dict[str, torch.Tensor], args: dict[str, Any], path: Path) -> dict[str, torch.Tensor]:
    text_key = "token_proj" if args.get("text_encoder_type", "clip") == "bert" else "sentence_proj"
    fixed = {
        "input_process.poseEmbedding": "input_proj",
        "output_process.poseFinal": "output_proj",
        "embed_timestep.time_embed.0": "time_mlp.0",
        "embed_timestep.time_embed.2": "time_mlp.2",
        "embed_text": text_key,
        "embed_text_clip": "sentence_proj",
    }
    layer_parts = {
        "self_attn": "self_attn",
        "multihead_attn": "cross_attn",
        "linear1": "feed_forward.linear1",
        "linear2": "feed_forward.linear2",
        "norm1": "norm1",
        "norm2": "norm2",
        "norm3": "norm3",
    }
    renamed, unknown = {}, []
    for key, value in state.items():
        if key in POSITION_BUFFERS or key.startswith(IGNORED_PREFIXES):
            continue
        module, _, leaf = key.rpartition(".")
        if module in fixed:
            renamed[f"{fixed[module]}.{leaf}"] = value
            continue
        match = re.fullmatch(r"seqTrans(?:Decoder|Encoder)\.layers\.(\d+)\.([a-z_]+\d?)\.(.+)", key)
        if match and match.group(2) in layer_parts:
            renamed[f"layers.{match.group(1)}.{layer_parts[match.group(2)]}.{match.group(3)}"] = value
            continue
        unknown.append(key)
    if unknown:
        raise InputError(
            path, f"unknown checkpoint keys: {', '.join(unknown[:5])}" + (" ..." if len(unknown) > 5 else "")
        )
    return renamed


def _load_weights(denoiser: Denoiser, state: dict[str, torch.Tensor], path: Path) -> None:
    expected = denoiser.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing[:5])}")
        if unexpected:
            parts.append(f"unexpected {', '.join(unexpected[:5])}")
        raise InputError(path, "weights do not fit the model: " + "; ".join(parts))
    for key, value in state.items():
        if value.shape != expected[key].shape:
            raise InputError(
                path, f"{key} has shape {tuple(value.shape)}, the model needs {tuple(expected[key].shape)}"
            )
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise InputError(path, f"{key} holds NaN or inf weights")
    denoiser.load_state_dict(state)


# --- the own layout -------------------------------------------------------------------------------------------


def save_own_model(
    folder: str | Path,
    denoiser: Denoiser,
    diffusion_steps: int,
    noise_schedule: str,
    normaliser: Normaliser,
    text_encoder: TextEncoderSpec,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write `model.json` + `weights.pt` into a temporary folder beside `folder`, then put it in place."""
    description = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "denoiser": denoiser.config.to_json(),
        "diffusion": {"steps": diffusion_steps, "schedule": noise_schedule},
        "text_encoder": {"tokens": text_encoder.tokens, "sentence": text_encoder.sentence},
        **(extra or {}),
    }
    weights = {
        "state_dict": {k: v.detach().cpu() for k, v in denoiser.state_dict().items()},
        "mean": torch.as_tensor(normaliser.mean),
        "std": torch.as_tensor(normaliser.std),
    }

    def write(tmp: Path) -> None:
        (tmp / "model.json").write_text(json.dumps(description, indent=2) + "\n")
        torch.save(weights, tmp / "weights.pt")

    write_folder_atomically(folder, write)


def load_own_model(folder: Path) -> MotionModel:
    description_path, weights_path = folder / "model.json", folder / "weights.pt"
    if not description_path.is_file() or not weights_path.is_file():
        raise InputError(folder, "a model folder needs model.json and weights.pt")
    description = _json_object(description_path)
    if description.get("format") != FORMAT or description.get("version") != FORMAT_VERSION:
        raise InputError(description_path, f"not a {FORMAT} version {FORMAT_VERSION} description")
    try:
        config = DenoiserConfig.from_json(description["denoiser"])
        diffusion = description["diffusion"]
        schedule = make_schedule(diffusion["schedule"], diffusion["steps"])
        text = TextEncoderSpec(description["text_encoder"].get("tokens"), description["text_encoder"].get("sentence"))
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise InputError(description_path, f"bad model description ({error})") from None
    if text.tokens not in TOKEN_ENCODERS or text.sentence not in SENTENCE_ENCODERS:
        raise InputError(
            description_path, f"unknown text encoder {text} (tokens: distilbert or minilm; sentence: clip or minilm)"
        )
    try:
        weights = torch.load(weights_path, map_location="cpu", weights_only=True)
        state, mean, std = weights["state_dict"], weights["mean"], weights["std"]
        mean, std = np.asarray(mean, dtype=np.float32), np.asarray(std, dtype=np.float32)
    except Exception as error:
        raise InputError(weights_path, f"not a readable momo weights file ({type(error).__name__}: {error})") from None
    if mean.shape != (config.n_features,) or std.shape != (config.n_features,):
        raise InputError(
            weights_path, f"normaliser of shape {mean.shape} / {std.shape}: the model has {config.n_features} features"
        )
    if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
        raise InputError(weights_path, "the normaliser's mean or std holds NaN, inf or a std <= 0")
    try:
        denoiser = Denoiser(config, schedule.alphas_cumprod)
    except ValueError as error:
        raise InputError(description_path, f"bad model description ({error})") from None
    _load_weights(denoiser, state, weights_path)
    return MotionModel(
        denoiser=denoiser,
        schedule=schedule,
        normaliser=Normaliser(mean, std),
        text_encoder=text,
        guidance_supported=True,
        content_hash=file_sha256(description_path, weights_path),
        source=folder,
        training_frames=_training_frames(description, description_path),
    )


def _training_frames(description: dict, path: Path) -> int:
    """The longest training crop a model folder records (folders written before it was recorded: HumanML3D's)."""
    frames = (description.get("training") or {}).get("max_frames", HUMANML3D_MAX_FRAMES)
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise InputError(path, f"bad model description (training max_frames {frames!r} is not a whole number >= 2)")
    return frames
