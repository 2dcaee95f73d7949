"""Options and error handling shared by the model commands (invert, generate, transfer)."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Iterator, Optional

import typer

ModelOption = Annotated[Optional[Path], typer.Option(help="A published checkpoint (.pt with args.json beside it) or a "
                                                          "momo model folder. Default: the bundled model.")]
TextFeaturesOption = Annotated[Optional[Path], typer.Option(help="Precomputed text features (.npz, text/<prompt>/...).")]
DistilbertOption = Annotated[Optional[Path], typer.Option(help="Local DistilBERT folder (published MoMo checkpoints).")]
ClipOption = Annotated[Optional[Path], typer.Option(help="OpenAI ViT-B-32.pt or a local Hugging Face CLIP folder.")]
DeviceOption = Annotated[str, typer.Option(help="cpu, cuda, mps or auto.")]
DtypeOption = Annotated[str, typer.Option(help="float32, or bf16 / fp16 autocast for the network (GPUs; bf16 on CPUs "
                                               "with bf16 units).")]
CacheOption = Annotated[Optional[Path], typer.Option(help="Noise cache folder (default $MOMO_CACHE or ~/.cache/momo/noise).")]
NoCacheOption = Annotated[bool, typer.Option("--no-cache", help="Neither read nor write the noise cache.")]


def cache_folder(cache: Path | None, no_cache: bool) -> Path | None:
    if no_cache:
        return None
    if cache is not None:
        return cache
    return Path(os.environ.get("MOMO_CACHE", Path.home() / ".cache" / "momo" / "noise"))


@contextmanager
def reported(command: str) -> Iterator[None]:
    """Turn a user's bad input into one line on stderr and exit status 1."""
    from momo_tools.errors import InputError

    try:
        yield
    except (InputError, ValueError, RuntimeError, FileNotFoundError) as error:
        print(f"momo {command}: error: {error}", file=sys.stderr)
        raise typer.Exit(1) from None


def open_runtime_from(model, text_features, distilbert, clip, device, dtype):
    from momo_tools.runtime import open_runtime

    return open_runtime(model, text_features, distilbert, clip, device, dtype)
