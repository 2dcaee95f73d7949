"""What the model commands share: the model, its text encoder, the device and the precision, opened once."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from momo_tools.errors import MissingInput, SettingError
from momo_tools.io.noise_cache import NoiseRecord, Provenance, read_noise_cache
from momo_tools.model.checkpoint import load_model
from momo_tools.model.motion_model import ASSETS, MotionModel
from momo_tools.model.text_encoders import PromptEncoder, build_prompt_encoder

log = logging.getLogger(__name__)

DEFAULT_MODEL = ASSETS / "default_model"
DTYPES = {"float32": None, "bf16": torch.bfloat16, "fp16": torch.float16}
CPU_BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})  # /proc/cpuinfo's names of bf16 multiply units
# The version of the arithmetic: bumped whenever a change to the network or the sampler changes what the same weights
# compute, so that noise caches and outputs made before are made again rather than reused.
NUMERICS = 1


@dataclass
class Runtime:
    model: MotionModel
    encoder: PromptEncoder
    device: torch.device
    dtype: torch.dtype | None  # autocast dtype for the network; None = float32

    @property
    def precision(self) -> str:
        """The network's precision by its `--dtype` name (float32, bf16, fp16)."""
        return next(name for name, dtype in DTYPES.items() if dtype == self.dtype)

    def read_cache(self, path: str | Path) -> NoiseRecord:
        """A noise cache made for this model (its provenance and feature width checked; one of other numerics is
        used with a warning)."""
        record = read_noise_cache(path, self.provenance, self.model.denoiser.config.n_features)
        if record.provenance.numerics != NUMERICS:
            log.warning(
                "%s: made by momo's arithmetic version %d, this one is %d: invert the motion again for the "
                "exact result",
                path,
                record.provenance.numerics,
                NUMERICS,
            )
        return record

    @property
    def provenance(self) -> Provenance:
        return Provenance(
            self.model.content_hash,
            self.model.normaliser.content_hash,
            self.encoder.name,
            self.model.schedule.step_count,
            self.precision,
            NUMERICS,
        )

    @property
    def model_description(self) -> dict:
        """The model as sidecars and reports name it: where it came from, its hashes, its text encoder, the steps
        and precision it ran at."""
        return {
            "source": str(self.model.source),
            "hash": self.model.content_hash,
            "normaliser_hash": self.model.normaliser.content_hash,
            "text_encoder": self.encoder.name,
            "sampling_steps": self.model.schedule.step_count,
            "dtype": self.precision,
            "numerics": NUMERICS,
        }

    def made(self, description: dict) -> bool:
        """Whether a sidecar's or report's model `description` is this model at these sampling steps and precision
        (outputs written before respacing existed were made with every trained step, before the precision was
        recorded in float32, before the arithmetic's version was, by version 1)."""
        return (
            description.get("hash") == self.model.content_hash
            and description.get("sampling_steps", self.model.schedule.trained_step_count)
            == self.model.schedule.step_count
            and description.get("dtype", "float32") == self.precision
            and description.get("numerics", 1) == NUMERICS
        )


def pick_device(name: str) -> torch.device:
    """The device `name` names; under torchrun each process takes the GPU of its LOCAL_RANK."""
    if name == "auto":
        if torch.cuda.is_available():
            return _local_cuda()
        if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise SettingError("device", name, "no CUDA device is available")
    if name not in ("cpu", "cuda", "mps"):
        raise SettingError("device", name, "must be cpu, cuda, mps or auto")
    return _local_cuda() if name == "cuda" else torch.device(name)


def _local_cuda() -> torch.device:
    return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")) % torch.cuda.device_count())


def open_runtime(
    model_path: Path | None = None,
    text_features: Path | None = None,
    distilbert: Path | None = None,
    clip: Path | None = None,
    device: str = "auto",
    dtype: str = "float32",
    sampling_steps: int | None = None,
) -> Runtime:
    """Load `model_path` (default: the bundled model) with the text encoder it needs, on `device`; with
    `sampling_steps`, DDIM walks that many of its trained steps (a respaced schedule)."""
    if model_path is None:
        if not (DEFAULT_MODEL / "model.json").is_file():
            raise MissingInput("no bundled default model in this installation", needs="model")
        model_path = DEFAULT_MODEL
    if dtype not in DTYPES and dtype != "auto":
        raise SettingError("dtype", dtype, f"must be one of {', '.join(DTYPES)} or auto")
    model = load_model(model_path)
    if sampling_steps is not None:
        try:
            model = replace(model, schedule=model.schedule.respaced(sampling_steps))
        except ValueError as error:
            raise SettingError("sampling_steps", sampling_steps, str(error)) from None
    target = pick_device(device)
    if dtype == "auto":
        dtype = auto_dtype(target)
        log.info("dtype auto: %s on %s", dtype, target)
    model.denoiser.to(target)
    encoder = build_prompt_encoder(model.text_encoder, text_features=text_features, distilbert=distilbert, clip=clip)
    return Runtime(model, encoder, target, DTYPES[dtype])


def auto_dtype(device: torch.device, cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """bf16 where the hardware multiplies in it (a CUDA GPU of compute capability 8 or more; a CPU with AMX or
    AVX-512 BF16 units), float32 elsewhere: without such units bf16 is emulated and runs slower than float32."""
    if device.type == "cuda":
        return "bf16" if torch.cuda.get_device_capability(device)[0] >= 8 else "float32"
    if device.type == "cpu" and CPU_BF16_FLAGS & cpu_flags(cpuinfo):
        return "bf16"
    return "float32"


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> set[str]:
    """The first processor's feature flags in Linux's /proc/cpuinfo (none where it cannot be read)."""
    try:
        lines = cpuinfo.read_text().splitlines()
    except OSError:
        return set()
    return next((set(line.split(":", 1)[1].split()) for line in lines if line.startswith("flags")), set())
