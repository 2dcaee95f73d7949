"""`momo train DATA_DIR -o RUN_DIR`: train a denoiser on a folder that `momo convert` wrote."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import DeviceOption, positive_count, reported


def train(
    data_dir: Annotated[Path, typer.Argument(metavar="DATA_DIR", help="A HumanML3D-layout folder: new_joint_vecs/*.npy and texts/*.txt.")],
    out: Annotated[Path, typer.Option("-o", "--out", metavar="RUN_DIR", help="Run folder: settings, checkpoints, loss.csv, model/.")],
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint.")] = False,
    config: Annotated[Optional[Path], typer.Option(metavar="FILE", help="JSON with 'model' and/or 'train' settings (options win).")] = None,
    arch: Annotated[Optional[str], typer.Option(metavar="ARCH", help="decoder (MoMo's) or encoder (MDM's).")] = None,
    layers: Annotated[Optional[int], typer.Option(metavar="N", help="Transformer layers.")] = None,
    width: Annotated[Optional[int], typer.Option(metavar="N", help="Model width.")] = None,
    ff_size: Annotated[Optional[int], typer.Option(metavar="N", help="Feed-forward width.")] = None,
    prediction: Annotated[Optional[str], typer.Option(metavar="x0|v", help="x0 (MDM's, the default) or v (keeps unseen motions at low "
                                                           "noise; see MODEL_CARD.md).")] = None,
    init: Annotated[Optional[Path], typer.Option(metavar="MODEL_DIR", help="Start from this momo model's weights and normalisation "
                                                      "statistics (same shape).")] = None,
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Total training steps.")] = None,
    batch: Annotated[Optional[int], typer.Option(metavar="N", help="Clips per step (per process under torchrun).")] = None,
    lr: Annotated[Optional[float], typer.Option(metavar="RATE", help="AdamW learning rate.")] = None,
    max_frames: Annotated[Optional[int], typer.Option(metavar="FRAMES", help="Longest random crop, in 20 fps frames.")] = None,
    bf16: Annotated[Optional[bool], typer.Option("--bf16/--float32", help="bf16 autocast (default) or float32.")] = None,
    seed: Annotated[Optional[int], typer.Option(metavar="N", help="Seed of every random draw.")] = None,
    save_every: Annotated[Optional[int], typer.Option(metavar="STEPS", help="Checkpoint every N steps.")] = None,
    threads: Annotated[Optional[int], typer.Option(metavar="N", help="CPU threads for torch.")] = None,
    device: DeviceOption = "auto",
) -> None:
    """Train the MoMo decoder (MiniLM text encoder) with condition dropout, EMA and resumable checkpoints."""
    import torch

    from momo_tools.model.config import DenoiserConfig
    from momo_tools.model.motion_model import TextEncoderSpec
    from momo_tools.model.text_encoders import build_prompt_encoder
    from momo_tools.train.loop import TrainSettings
    from momo_tools.train.loop import train as run_training

    if threads is not None:
        torch.set_num_threads(positive_count(threads, "--threads"))
    try:
        settings_file = json.loads(config.read_text()) if config else {}
    except (OSError, json.JSONDecodeError) as error:
        raise typer.BadParameter(f"{config}: {error}", param_hint="--config") from None
    if not isinstance(settings_file, dict):
        raise typer.BadParameter(f"{config}: a JSON object with 'model' and/or 'train'", param_hint="--config")
    model_values = {"token_dim": 384, "sentence_dim": 384, "layers": 4, "width": 256, "ff_size": 1024}
    model_values |= settings_file.get("model", {})
    model_values |= {k: v for k, v in dict(arch=arch, layers=layers, width=width, ff_size=ff_size,
                                                    prediction=prediction).items() if v is not None}
    if model_values.get("arch") == "encoder":
        model_values.setdefault("memory", "none")
    train_values = settings_file.get("train", {}) | {
        k: v for k, v in dict(steps=steps, batch=batch, lr=lr, max_frames=max_frames, bf16=bf16, seed=seed,
                              save_every=save_every, init=str(init) if init else None).items() if v is not None}
    try:
        model = DenoiserConfig(**model_values)
        settings = TrainSettings(**train_values)
    except (TypeError, ValueError) as error:
        raise typer.BadParameter(str(error)) from None
    spec = TextEncoderSpec("minilm" if model.token_dim and model.has_cross_attention else None, "minilm")
    with reported("train"):
        from momo_tools.pipeline.runtime import pick_device

        run_training(data_dir, out, model, settings, spec, lambda: build_prompt_encoder(spec), resume=resume,
                     device=pick_device(device))
    print(out / "model")
