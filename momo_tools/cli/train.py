"""`momo train DATA_DIR -o RUN_DIR`: train a denoiser on a folder that `momo convert` wrote."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import DeviceOption, QuietOption, positive_count, reported


def train(
    data_dir: Annotated[
        Path,
        typer.Argument(metavar="DATA_DIR", help="A HumanML3D-layout folder: new_joint_vecs/*.npy and texts/*.txt."),
    ],
    out: Annotated[
        Path,
        typer.Option("-o", "--out", metavar="RUN_DIR", help="Run folder: settings, checkpoints, loss.csv, model/."),
    ],
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the run in --out from its last checkpoint.")
    ] = False,
    config: Annotated[
        Optional[Path], typer.Option(metavar="FILE", help="JSON with 'model' and/or 'train' settings (options win).")
    ] = None,
    arch: Annotated[Optional[str], typer.Option(metavar="ARCH", help="decoder (MoMo's) or encoder (MDM's).")] = None,
    layers: Annotated[Optional[int], typer.Option(metavar="N", help="Transformer layers.")] = None,
    width: Annotated[Optional[int], typer.Option(metavar="N", help="Model width.")] = None,
    ff_size: Annotated[Optional[int], typer.Option(metavar="N", help="Feed-forward width.")] = None,
    prediction: Annotated[
        Optional[str],
        typer.Option(
            metavar="x0|v", help="x0 (MDM's, the default) or v (keeps unseen motions at low noise; see MODEL_CARD.md)."
        ),
    ] = None,
    init: Annotated[
        Optional[Path],
        typer.Option(
            metavar="MODEL_DIR", help="Start from this momo model's weights and normalisation statistics (same shape)."
        ),
    ] = None,
    steps: Annotated[Optional[int], typer.Option(metavar="N", help="Total training steps.")] = None,
    batch: Annotated[
        Optional[int], typer.Option(metavar="N", help="Clips per step (per process under torchrun).")
    ] = None,
    lr: Annotated[Optional[float], typer.Option(metavar="RATE", help="AdamW learning rate.")] = None,
    anneal: Annotated[
        Optional[int],
        typer.Option(
            metavar="N",
            help="Over the last N steps the rate falls along a half "
            "cosine towards 0 (with --resume: anneal a run's end).",
        ),
    ] = None,
    low_noise: Annotated[
        Optional[int],
        typer.Option(
            metavar="N", help="Draw noise levels from the lowest N timesteps only: a low-noise fine-tune (0: all)."
        ),
    ] = None,
    max_frames: Annotated[
        Optional[int], typer.Option(metavar="FRAMES", help="Longest random crop, in 20 fps frames.")
    ] = None,
    bf16: Annotated[
        Optional[bool], typer.Option("--bf16/--float32", help="bf16 autocast (default) or float32.")
    ] = None,
    seed: Annotated[Optional[int], typer.Option(metavar="N", help="Seed of every random draw.")] = None,
    save_every: Annotated[Optional[int], typer.Option(metavar="STEPS", help="Checkpoint every N steps.")] = None,
    threads: Annotated[Optional[int], typer.Option(metavar="N", help="CPU threads for torch.")] = None,
    device: DeviceOption = "auto",
    quiet: QuietOption = False,
) -> None:
    """Train the MoMo decoder (MiniLM text encoder) with condition dropout, EMA and resumable checkpoints."""
    import torch

    from momo_tools.model.text_encoders import build_prompt_encoder
    from momo_tools.pipeline.runtime import pick_device
    from momo_tools.train.loop import read_training_config, training_setup
    from momo_tools.train.loop import train as run_training

    if threads is not None:
        torch.set_num_threads(positive_count(threads, "--threads"))
    with reported("train", quiet):
        model, settings, spec = training_setup(
            read_training_config(config) if config else None,
            dict(arch=arch, layers=layers, width=width, ff_size=ff_size, prediction=prediction),
            dict(
                steps=steps,
                batch=batch,
                lr=lr,
                anneal=anneal,
                low_noise=low_noise,
                max_frames=max_frames,
                bf16=bf16,
                seed=seed,
                save_every=save_every,
                init=str(init) if init else None,
            ),
        )
        run_training(
            data_dir,
            out,
            model,
            settings,
            spec,
            lambda: build_prompt_encoder(spec),
            resume=resume,
            device=pick_device(device),
        )
    print(out / "model")
