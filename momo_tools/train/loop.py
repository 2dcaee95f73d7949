"""The training loop: diffusion training (x0 or v prediction) with condition dropout, AdamW, EMA and atomic
checkpoints.

A run folder holds `settings.json` (model shape and training settings), `state.pt` (step, weights, EMA weights,
optimiser; written atomically every `save_every` steps), `model/` (the EMA weights in momo's own model format, what
`--model` takes) and `loss.csv`. Each step's randomness is seeded by (seed, step, rank), so `resume` continues
bit for bit. `init` starts a new run from another model's weights and normalisation statistics (same shape; the
prediction may differ, e.g. to turn an x0 model into a v model). Under torchrun (WORLD_SIZE > 1) the model is
wrapped in DistributedDataParallel and rank 0 writes.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import os
import pickle
import time
import zipfile
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor

from momo_tools.diffusion.ddim import noised
from momo_tools.errors import InputError, MomoError
from momo_tools.io.atomic import save_text, write_atomically
from momo_tools.model.checkpoint import load_own_model, save_own_model
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.motion_model import MotionModel, Normaliser, TextEncoderSpec
from momo_tools.model.schedule import make_schedule
from momo_tools.model.text_encoders import PromptEncoder
from momo_tools.model.text_features import TextFeatures
from momo_tools.progress import progress
from momo_tools.train.data import (
    TrainingClip,
    draw_batch,
    load_training_folder,
    normaliser_from_clips,
)

log = logging.getLogger(__name__)


CLIP_WEIGHTINGS = ("uniform", "frames")


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 20000
    batch: int = 64
    lr: float = 2e-4
    warmup: int = 500
    weight_decay: float = 0.0
    max_frames: int = 120
    clip_weighting: str = "uniform"  # "uniform": every clip as likely; "frames": in proportion to its length
    cond_dropout: float = 0.1
    ema_decay: float = 0.999
    grad_clip: float = 1.0
    velocity_weight: float = 1.0
    diffusion_steps: int = 100
    noise_schedule: str = "cosine"
    bf16: bool = True
    seed: int = 0
    save_every: int = 500
    log_every: int = 25
    init: str | None = None  # a momo model folder whose weights the run starts from
    length_groups: int = 1  # micro-batches of rows of similar length a batch runs as (less padding, same loss)
    anneal: int = 0  # the last N steps, the learning rate falls along a half cosine towards 0
    low_noise: int = 0  # > 0: noise levels drawn from the lowest N timesteps only (a low-noise fine-tune)

    def __post_init__(self) -> None:
        if self.clip_weighting not in CLIP_WEIGHTINGS:
            raise MomoError(f"clip_weighting must be one of {', '.join(CLIP_WEIGHTINGS)}, not {self.clip_weighting!r}")
        least = {
            "steps": 1,
            "batch": 1,
            "warmup": 0,
            "max_frames": 2,
            "diffusion_steps": 1,
            "save_every": 1,
            "log_every": 1,
            "length_groups": 1,
            "anneal": 0,
            "low_noise": 0,
        }
        for name, minimum in least.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise MomoError(f"{name} must be a whole number of at least {minimum}, not {value!r}")
        for name, (low, high) in {
            "lr": (0, 1),
            "weight_decay": (0, 1),
            "cond_dropout": (0, 1),
            "ema_decay": (0, 1),
            "grad_clip": (0, 1e6),
            "velocity_weight": (0, 1e6),
        }.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not (low <= value <= high) or (name == "lr" and value == 0):
                raise MomoError(f"{name} must be a number from {low:g} to {high:g}, not {value!r}")
        if self.anneal > self.steps:
            raise MomoError(f"anneal ({self.anneal} steps) must not exceed steps ({self.steps})")
        if self.low_noise > self.diffusion_steps:
            raise MomoError(f"low_noise ({self.low_noise}) must not exceed diffusion_steps ({self.diffusion_steps})")


def learning_rate(settings: TrainSettings, step: int) -> float:
    """The rate of training step `step` (from 0): a linear warm-up, then constant, then over the last `anneal` steps
    a half cosine from the full rate towards 0 (the last step's rate is small but not 0, so no step is wasted)."""
    rate = settings.lr * min(1.0, (step + 1) / max(settings.warmup, 1))
    into = step - (settings.steps - settings.anneal)
    if settings.anneal and into >= 0:
        rate *= 0.5 * (1.0 + math.cos(math.pi * into / settings.anneal))
    return rate


# The default model: MoMo's decoder, small enough for a CPU, reading MiniLM's 384-d token and sentence features.
DEFAULT_MODEL = {"token_dim": 384, "sentence_dim": 384, "layers": 4, "width": 256, "ff_size": 1024}


def read_training_config(path: str | Path) -> dict[str, Any]:
    """A training config file: a JSON object with a 'model' and/or a 'train' object of settings."""
    try:
        config = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None
    if not isinstance(config, dict) or not all(isinstance(config.get(k, {}), dict) for k in ("model", "train")):
        raise InputError(path, "not a JSON object with 'model' and/or 'train' objects of settings")
    return config


def training_setup(
    config: dict[str, Any] | None = None, model: dict[str, Any] | None = None, train: dict[str, Any] | None = None
) -> tuple[DenoiserConfig, TrainSettings, TextEncoderSpec]:
    """A run's model, settings and text encoder: the defaults, then `config`'s sections, then `model` and `train`
    (their None values left out). An encoder has no cross-attention memory unless asked for; the text encoder is
    MiniLM, its tokens only where the model reads tokens."""
    config = config or {}
    model_values = DEFAULT_MODEL | config.get("model", {}) | {k: v for k, v in (model or {}).items() if v is not None}
    if model_values.get("arch") == "encoder":
        model_values.setdefault("memory", "none")
    train_values = config.get("train", {}) | {k: v for k, v in (train or {}).items() if v is not None}
    try:
        denoiser = DenoiserConfig(**model_values)
        settings = TrainSettings(**train_values)
    except TypeError as error:  # an unknown setting
        raise MomoError(str(error).replace("__init__() ", "")) from None
    spec = TextEncoderSpec("minilm" if denoiser.token_dim and denoiser.has_cross_attention else None, "minilm")
    return denoiser, settings, spec


@dataclass(frozen=True)
class TrainSummary:
    steps: int
    first_loss: float
    last_loss: float
    seconds: float
    losses: list[float]
    denoiser: Denoiser


def train(
    data_dir: str | Path,
    run_dir: str | Path,
    model: DenoiserConfig,
    settings: TrainSettings,
    text_encoder: TextEncoderSpec,
    make_encoder: Callable[[], PromptEncoder],
    resume: bool = False,
    device: torch.device | str = "cpu",
) -> TrainSummary:
    """Train on `device` (the model, the optimiser state and every batch live there; random draws are made on the
    CPU and moved, so a run gives the same weights whichever device it takes, up to the device's arithmetic)."""
    run_dir = Path(run_dir)
    device = torch.device(device)
    rank, world = _distributed(device)
    if resume:
        model, settings, text_encoder = _read_settings(run_dir, settings)
        state = _read_state(run_dir / "state.pt")
    elif rank == 0 and (run_dir / "state.pt").exists():
        raise InputError(run_dir, "holds a run already", needs="resume")
    clips = load_training_folder(data_dir)  # the data and the initial model read before the run folder is written
    initial = load_own_model(Path(settings.init)) if settings.init and not resume else None
    if rank == 0:  # what the run trains with, a resumed run's new step count and annealed steps included
        run_dir.mkdir(parents=True, exist_ok=True)
        _write_json(
            run_dir / "settings.json",
            {"model": model.to_json(), "train": asdict(settings), "text_encoder": asdict(text_encoder)},
        )
    normaliser = _run_normaliser(run_dir, clips, initial, resume)
    schedule = make_schedule(settings.noise_schedule, settings.diffusion_steps)
    alpha_bar = torch.tensor(schedule.alphas_cumprod, dtype=torch.float32, device=device)
    torch.manual_seed(settings.seed)
    denoiser = Denoiser(model, schedule.alphas_cumprod)
    if initial:
        _load_initial_weights(denoiser, initial, Path(settings.init))
    denoiser.to(device)
    ema = copy.deepcopy(denoiser).requires_grad_(False)
    optimiser = torch.optim.AdamW(denoiser.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    step = 0
    if resume:
        try:
            denoiser.load_state_dict(state["model"])
            ema.load_state_dict(state["ema"])
            optimiser.load_state_dict(state["optimiser"])
        except (RuntimeError, ValueError, KeyError, TypeError) as error:
            message = str(error).splitlines()[0]
            raise InputError(run_dir / "state.pt", f"does not fit this run's model ({message})") from None
        step = int(state["step"])
        _truncate_log(run_dir / "loss.csv", step)
    network = denoiser
    if world > 1:
        ids = [device.index] if device.type == "cuda" else None
        network = torch.nn.parallel.DistributedDataParallel(denoiser, device_ids=ids)
    encoder = make_encoder()
    if rank == 0:
        log.info(
            "%d clips, %.2f M parameters, steps %d -> %d, %d process(es) on %s",
            len(clips),
            sum(p.numel() for p in denoiser.parameters()) / 1e6,
            step,
            settings.steps,
            world,
            device,
        )
    started, losses = time.perf_counter(), []
    denoiser.train()
    reporting = progress("training", settings.steps - step) if rank == 0 else nullcontext(lambda count=1: None)
    with reporting as advance:
        while step < settings.steps:
            optimiser.zero_grad(set_to_none=True)
            loss = _train_step(network, encoder, clips, normaliser, alpha_bar, settings, step, rank, device)
            for group in optimiser.param_groups:
                group["lr"] = learning_rate(settings, step)
            torch.nn.utils.clip_grad_norm_(denoiser.parameters(), settings.grad_clip)
            optimiser.step()
            _update_ema(ema, denoiser, settings.ema_decay, step)
            step += 1
            advance()
            losses.append(loss)
            if rank == 0 and (step % settings.log_every == 0 or step == settings.steps):
                _log(run_dir / "loss.csv", step, float(np.mean(losses[-settings.log_every :])), optimiser, started)
            if rank == 0 and (step % settings.save_every == 0 or step == settings.steps):
                _save(run_dir, step, denoiser, ema, optimiser, normaliser, settings, text_encoder)
    if world > 1:
        dist.barrier()
    seconds = time.perf_counter() - started
    summary = TrainSummary(
        step,
        losses[0] if losses else math.nan,
        float(np.mean(losses[-20:])) if losses else math.nan,
        seconds,
        losses,
        denoiser,
    )
    if rank == 0 and losses:
        log.info(
            "%d steps in %.0f s (%.2f s/step), loss %.4f -> %.4f; model in %s",
            len(losses),
            seconds,
            seconds / len(losses),
            summary.first_loss,
            summary.last_loss,
            run_dir / "model",
        )
    return summary


def _train_step(
    network: torch.nn.Module,
    encoder: PromptEncoder,
    clips,
    normaliser: Normaliser,
    alpha_bar: Tensor,
    settings: TrainSettings,
    step: int,
    rank: int,
    device: torch.device,
) -> float:
    """One step's loss, with its gradients accumulated in the network; every random draw is seeded by (seed, step,
    rank) and made on the CPU. With `length_groups` > 1 the batch's rows are sorted by length and run as that many
    micro-batches, each padded only to its own longest crop: the same loss over the same draws, with fewer padding
    frames (about 0.7x the frames at 4 groups for crops of up to 196 frames drawn by length)."""
    batch = draw_batch(
        clips,
        normaliser,
        settings.batch,
        settings.max_frames,
        settings.seed,
        step,
        rank,
        by_frames=settings.clip_weighting == "frames",
    )
    torch.manual_seed(int(np.random.default_rng([settings.seed, step, rank, 1]).integers(2**62)))
    x0 = torch.from_numpy(batch.features)
    lengths = torch.from_numpy(batch.lengths)
    t = torch.randint(0, settings.low_noise or len(alpha_bar), (x0.shape[0],))  # on the CPU, as every draw
    noise = torch.randn_like(x0)
    text = _drop_conditions(encoder.encode(batch.captions), settings.cond_dropout)
    frames = Frames(int(lengths.sum()), int((lengths - 1).clamp(min=0).sum()))
    if settings.length_groups == 1:
        groups = [torch.arange(x0.shape[0])]
    else:
        groups = [
            rows
            for rows in torch.tensor_split(torch.argsort(lengths, stable=True), settings.length_groups)
            if len(rows)
        ]
    total = 0.0
    for index, rows in enumerate(groups):
        longest = int(lengths[rows].max())
        last = index == len(groups) - 1
        # under DistributedDataParallel the gradients are averaged across processes once, after the last group
        accumulating = network.no_sync() if hasattr(network, "no_sync") and not last else nullcontext()
        with accumulating:
            loss = _group_loss(
                network,
                x0[rows, :longest],
                lengths[rows],
                t[rows],
                noise[rows, :longest],
                text.rows(rows),
                alpha_bar,
                settings,
                frames,
                device,
            )
            loss.backward()
        total += float(loss.detach())
    return total


@dataclass(frozen=True)
class Frames:
    """A batch's valid frames and its pairs of consecutive valid frames: the denominators of its losses."""

    valid: int
    moving: int


def _group_loss(
    network: torch.nn.Module,
    x0: Tensor,
    lengths: Tensor,
    t: Tensor,
    noise: Tensor,
    text: TextFeatures,
    alpha_bar: Tensor,
    settings: TrainSettings,
    frames: Frames,
    device: torch.device,
) -> Tensor:
    """Rows `x0` of a batch: their share of the batch's loss (sums over their frames divided by the whole batch's
    frame counts, so the groups' losses add up to the batch's)."""
    mask = torch.arange(x0.shape[1])[None] < lengths[:, None]
    x0, mask, t, noise, text = x0.to(device), mask.to(device), t.to(device), noise.to(device), text.to(device)
    x_t = noised(x0, noise, alpha_bar[t])
    bf16 = settings.bf16 and device.type in ("cpu", "cuda")  # autocast where the tensors are
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
        prediction = network(x_t, t, text, mask)
    prediction = prediction.float()
    # errors in the units of the network's output: x0 as it is; v = x0 error / sqrt(1 - alpha_bar)
    weight = 1 / (1 - alpha_bar[t][:, None, None]) if _prediction(network) == "v" else 1.0
    valid = mask[:, :, None].float() * weight
    loss = ((prediction - x0) ** 2 * valid).sum() / (frames.valid * x0.shape[2])
    if settings.velocity_weight:
        moving = (mask[:, 1:] & mask[:, :-1])[:, :, None]
        velocity_error = (prediction.diff(dim=1) - x0.diff(dim=1)) ** 2 * (moving.float() * weight)
        loss = loss + settings.velocity_weight * velocity_error.sum() / (frames.moving * x0.shape[2])
    return loss


def _prediction(network: torch.nn.Module) -> str:
    """ "x0" or "v", through a DistributedDataParallel wrapper too."""
    return getattr(network, "module", network).config.prediction


def _run_normaliser(run_dir: Path, clips: list[TrainingClip], initial: MotionModel | None, resume: bool) -> Normaliser:
    """A resumed run keeps the statistics it saved; a run started from a model keeps that model's, the units its
    weights were trained in (fine-tuning on other data would otherwise shift every input); a new run computes them."""
    if resume:
        return load_own_model(run_dir / "model").normaliser
    if initial:
        return initial.normaliser
    return normaliser_from_clips(clips)


def _load_initial_weights(denoiser: Denoiser, initial: MotionModel, folder: Path) -> None:
    try:
        denoiser.load_state_dict(initial.denoiser.state_dict())
    except RuntimeError as error:
        raise MomoError(
            f"{folder}: its weights do not fit this run's model shape ({str(error).splitlines()[0]})"
        ) from None


def _drop_conditions(text: TextFeatures, probability: float) -> TextFeatures:
    """Zero each sample's token features and sentence feature independently with `probability` (as published)."""

    def drop(part: Tensor | None) -> Tensor | None:
        if part is None:
            return None
        keep = (torch.rand(part.shape[0]) >= probability).to(part.dtype)
        return part * keep.view(-1, *([1] * (part.dim() - 1)))

    return TextFeatures(drop(text.tokens), text.token_mask, drop(text.sentence))


@torch.no_grad()
def _update_ema(ema: torch.nn.Module, model: torch.nn.Module, decay: float, step: int) -> None:
    """EMA with warm-up: the effective decay grows as (1 + n) / (10 + n) until it reaches `decay`."""
    rate = min(decay, (1 + step) / (10 + step))
    for average, current in zip(ema.parameters(), model.parameters()):
        average.lerp_(current, 1 - rate)


def _save(
    run_dir: Path,
    step: int,
    model: Denoiser,
    ema: Denoiser,
    optimiser: torch.optim.Optimizer,
    normaliser: Normaliser,
    settings: TrainSettings,
    text_encoder: TextEncoderSpec,
) -> None:
    state = {"step": step, "model": model.state_dict(), "ema": ema.state_dict(), "optimiser": optimiser.state_dict()}
    write_atomically(run_dir / "state.pt", lambda tmp: torch.save(state, tmp))
    save_own_model(
        run_dir / "model",
        ema,
        settings.diffusion_steps,
        settings.noise_schedule,
        normaliser,
        text_encoder,
        extra={"training": {"steps": step, "batch": settings.batch, "max_frames": settings.max_frames}},
    )


def _log(path: Path, step: int, loss: float, optimiser: torch.optim.Optimizer, started: float) -> None:
    new = not path.exists()
    with open(path, "a") as handle:
        if new:
            handle.write("step,loss,lr,seconds\n")
        handle.write(f"{step},{loss:.6f},{optimiser.param_groups[0]['lr']:.3g},{time.perf_counter() - started:.1f}\n")
    log.info("step %d loss %.4f", step, loss)


def _truncate_log(path: Path, step: int) -> None:
    """Drop log rows past the checkpoint a resumed run starts from."""
    if not path.exists():
        return
    lines = path.read_text().splitlines()
    kept = [lines[0]] + [line for line in lines[1:] if int(line.split(",")[0]) <= step]
    save_text(path, "\n".join(kept) + "\n")


def _read_settings(run_dir: Path, requested: TrainSettings) -> tuple[DenoiserConfig, TrainSettings, TextEncoderSpec]:
    """A resumed run keeps its model and settings but for the step count, which may grow, and the annealed steps
    (kept unless `requested` names some)."""
    path = run_dir / "settings.json"
    if not path.is_file() or not (run_dir / "state.pt").is_file():
        raise InputError(run_dir, "no run to resume (settings.json and state.pt are written at the first save)")
    try:
        saved = json.loads(path.read_text())
        changed = {"steps": requested.steps} | ({"anneal": requested.anneal} if requested.anneal else {})
        train_values = saved["train"] | changed
        model, encoder = DenoiserConfig.from_json(saved["model"]), TextEncoderSpec(**saved["text_encoder"])
        settings = TrainSettings(**train_values)
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise InputError(path, f"not the settings of a momo run ({type(error).__name__}: {error})") from None
    return model, settings, encoder


STATE_KEYS = ("model", "ema", "optimiser", "step")  # what state.pt holds


def _read_state(path: Path) -> dict:
    """A run's saved state, read as data (`weights_only`), refused in one line when it is not one."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
        raise InputError(path, f"not a readable training state ({str(error).splitlines()[0][:200]})") from None
    missing = [key for key in STATE_KEYS if not isinstance(state, dict) or key not in state]
    if missing:
        raise InputError(path, f"not a momo training state (no {', '.join(missing)})")
    return state


def _write_json(path: Path, data: dict) -> None:
    save_text(path, json.dumps(data, indent=2) + "\n")


def _distributed(device: torch.device) -> tuple[int, int]:
    """(rank, world size); joins the process group that torchrun describes when there is more than one process:
    nccl for processes on CUDA devices, gloo otherwise."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return (dist.get_rank() if world > 1 else 0), world
