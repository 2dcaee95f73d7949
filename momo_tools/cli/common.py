"""What the commands share: the options that read motion files, the model options, and error reporting."""

from __future__ import annotations

import logging
import math
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Iterator, Optional

import typer

MAX_SECONDS = 600.0  # of a generated motion (--length)

# How motion files are read (convert, export, render, invert, transfer): one definition, so every command that reads
# a BVH or AMASS file takes the options its error messages point to.
JointMapOption = Annotated[
    Optional[Path],
    typer.Option(
        "--joint-map",
        metavar="FILE",
        help="JSON map from SMPL joint names to the file's joint names, where the "
        "matcher cannot find them (see formats/README.md); used for the files it fits.",
    ),
]
UpOption = Annotated[
    Optional[str],
    typer.Option(
        "--up",
        metavar="AXIS",
        help="The file's up axis: y, z, or auto (where the head is above the pelvis). "
        "Default: auto for BVH, y for joints.",
    ),
]
SourceFpsOption = Annotated[
    Optional[float],
    typer.Option(
        "--fps", metavar="FPS", help="Source frame rate (default: the BVH header's, the AMASS file's; 20 for joints)."
    ),
]
ScaleOption = Annotated[
    Optional[float],
    typer.Option("--scale", metavar="M", help="Metres per file unit (default: detected from the leg length)."),
]
TrimOption = Annotated[
    Optional[str],
    typer.Option("--trim", metavar="START:END", help="Source frames to keep (disables leading-frame detection)."),
]
BodyModelsOption = Annotated[
    Optional[Path],
    typer.Option("--body-models", metavar="DIR", help="Folder of SMPL/SMPL-H/SMPL-X body models (AMASS input)."),
]
TrustPickleOption = Annotated[
    bool,
    typer.Option(
        "--trust-pickle", help="Allow body models stored as .pkl: a pickle is code, so only for files you trust."
    ),
]

ModelOption = Annotated[
    Optional[Path],
    typer.Option(
        metavar="PATH",
        help="A published checkpoint (.pt with args.json beside it) or a momo model folder. "
        "Default: the bundled model.",
    ),
]
TextFeaturesOption = Annotated[
    Optional[Path], typer.Option(metavar="FILE", help="Precomputed text features (.npz, text/<prompt>/...).")
]
DistilbertOption = Annotated[
    Optional[Path], typer.Option(metavar="DIR", help="Local DistilBERT folder (published MoMo checkpoints).")
]
ClipOption = Annotated[
    Optional[Path], typer.Option(metavar="PATH", help="OpenAI ViT-B-32.pt or a local Hugging Face CLIP folder.")
]
DeviceOption = Annotated[str, typer.Option(metavar="DEVICE", help="cpu, cuda, mps or auto.")]
DtypeOption = Annotated[
    str,
    typer.Option(
        metavar="DTYPE",
        help="float32, or bf16 / fp16 autocast for the network "
        "(GPUs; bf16 on CPUs with bf16 units), or auto: "
        "bf16 where the hardware has bf16 units, else "
        "float32.",
    ),
]
CacheOption = Annotated[
    Optional[Path], typer.Option(metavar="DIR", help="Noise cache folder (default $MOMO_CACHE or ~/.cache/momo/noise).")
]
NoCacheOption = Annotated[bool, typer.Option("--no-cache", help="Neither read nor write the noise cache.")]


def reading_options(
    joint_map: Path | None = None,
    up: str | None = None,
    fps: float | None = None,
    scale: float | None = None,
    trim: str | None = None,
    body_models: Path | None = None,
    trust_pickle: bool = False,
    fps_option: str | None = None,
    role: str = "",
):
    """The `LoadOptions` the reading options describe, or a usage error naming the option that is wrong (`role`'s
    own option, `--leader-up`, where it is one role's)."""
    from momo_tools.errors import SettingError
    from momo_tools.io.motion_in import LoadOptions, parse_trim

    def option(what: str) -> str:
        return f"--{role}-{what}" if role else f"--{what}"

    if up is not None and up not in ("y", "z", "auto"):
        raise typer.BadParameter(f"must be y, z or auto, not {up!r}", param_hint=option("up"))
    for value, name in ((fps, fps_option or option("fps")), (scale, option("scale"))):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise typer.BadParameter(f"must be a positive number, not {value:g}", param_hint=name)
    try:
        trim_range = parse_trim(trim) if trim else None
    except SettingError as error:
        raise typer.BadParameter(error.problem, param_hint=option("trim")) from None
    return LoadOptions(
        joint_map=joint_map,
        scale=scale,
        up=up,
        fps=fps,
        trim=trim_range,
        body_models=body_models,
        trust_pickle=trust_pickle,
    )


def member_reading(
    shared, role: str, joint_map: Path | None, up: str | None, fps: float | None, scale: float | None, trim: str | None
):
    """The `LoadOptions` of one role's files: the shared reading options with the role's own (`--leader-up`...)
    in their place; None where the role gives none."""
    from dataclasses import replace

    if all(value is None for value in (joint_map, up, fps, scale, trim)):
        return None
    own = reading_options(joint_map, up, fps, scale, trim, role=role)
    given = {
        name: getattr(own, name)
        for name in ("joint_map", "up", "fps", "scale", "trim")
        if getattr(own, name) is not None
    }
    return replace(shared, **given)


def parse_range(text: str, option: str) -> tuple[int, int]:
    """'A:B' inclusive; a negative end counts from the end (the published -1 / -10)."""
    first, sep, last = text.partition(":")
    try:
        start, end = int(first), int(last)
    except ValueError:
        raise typer.BadParameter(f"takes START:END, got {text!r}", param_hint=option) from None
    if (start < 0) == (end < 0) and start > end:
        raise typer.BadParameter(
            f"{text}: the range is reversed (START:END with START <= END, e.g. {end}:{start})", param_hint=option
        )
    return start, end


def positive_count(value: int, option: str) -> int:
    if value < 1:
        raise typer.BadParameter(f"must be at least 1, not {value}", param_hint=option)
    return value


def cache_folder(cache: Path | None, no_cache: bool) -> Path | None:
    if no_cache:
        return None
    if cache is not None:
        return cache
    return Path(os.environ.get("MOMO_CACHE", Path.home() / ".cache" / "momo" / "noise"))


# How the command line gives what the library says is missing (`needs` of an error) or wrong (`setting`).
HINTS = {
    "distilbert": "give --distilbert FOLDER (a local copy of the encoder) or --text-features FILE (precomputed "
    "features)",
    "clip": "give --clip PATH (ViT-B-32.pt or a local Hugging Face folder) or --text-features FILE (precomputed "
    "features)",
    "model": "give --model",
    "prompt": "give --prompt TEXT or a caption sidecar",
    "leader_prompt": "give --leader-prompt TEXT (leader_prompt in a manifest)",
    "follower_prompt": "give --follower-prompt TEXT (follower_prompt in a manifest)",
    "rotations": "invert it with --rotations to use --rotations here",
    "outputs_anywhere": "give --outputs-anywhere to allow it",
    "force": "give --force to replace it",
    "resume": "give --resume to continue it, or another folder",
    "up": "give --up y or --up z",
    "scale": "give --scale M (metres per file unit)",
    "body_models": "give --body-models DIR",
    "trust_pickle": "give --trust-pickle if you trust this file",
    "joint_map": 'give a JSON map with --joint-map, e.g. {"joints": {"pelvis": "Hips", "left_hip": "LeftUpLeg", ...}} '
    "(see formats/README.md)",
    "skeleton_map": 'give a JSON map with --skeleton-map, e.g. {"joints": {"pelvis": "Hips", "left_hip": '
    '"LeftUpLeg", ...}} (see formats/README.md)',
}


def describe(error: BaseException) -> str:
    """An error as one line in the command line's terms: settings named by their options, with how to give what
    is missing."""
    from momo_tools.errors import SettingError

    if isinstance(error, SettingError):
        return f"--{error.setting.replace('_', '-')} {error.value}: {error.problem}"
    hint = HINTS.get(getattr(error, "needs", None) or "")
    return f"{error}: {hint}" if hint else str(error)


class _StderrHandler(logging.Handler):
    """The library's log lines as `momo COMMAND: message` on the stderr of the moment (tests replace it), and its
    progress reports as bars or periodic lines (cli/progress.py)."""

    def __init__(self, command: str, quiet: bool) -> None:
        from momo_tools.cli.progress import ProgressDisplay

        super().__init__(logging.WARNING if quiet else logging.INFO)
        self.command = command
        self.display = ProgressDisplay(command)

    def emit(self, record: logging.LogRecord) -> None:
        state = getattr(record, "progress", None)
        if state is not None:
            self.display.show(state)
            return
        args = record.args if isinstance(record.args, tuple) else ()
        message = (
            record.msg % tuple(describe(a) if isinstance(a, BaseException) else a for a in args)
            if args
            else str(record.msg)
        )
        self.display.write(f"momo {self.command}: {message}")


QuietOption = Annotated[
    bool, typer.Option("--quiet", "-q", help="Only warnings and errors on stderr: no progress bars or lines.")
]


DEBUG_VARIABLE = "MOMO_DEBUG"  # 1: failures show their traceback (`momo --debug` sets it for its command)


def debugging() -> bool:
    return os.environ.get(DEBUG_VARIABLE) == "1"


@contextmanager
def reported(command: str, quiet: bool = False) -> Iterator[None]:
    """Run a command's work: the library's log lines and progress on stderr (only its warnings when `quiet`), and a
    `MomoError` (what the user gave is wrong or missing) or a file system that refuses a write as one line on stderr
    and exit status 1 (with `debugging`, the traceback instead). Any other exception is a bug and raises with its
    traceback."""
    from momo_tools.errors import MomoError

    library = logging.getLogger("momo_tools")
    handler = _StderrHandler(command, quiet)
    library.addHandler(handler)
    library.setLevel(logging.INFO)
    library.propagate = False
    try:
        yield
    except MomoError as error:
        handler.display.close()
        if debugging():
            raise
        print(f"momo {command}: error: {describe(error)}", file=sys.stderr)
        raise typer.Exit(1) from None
    except OSError as error:  # disk full, read-only folder, permission denied
        handler.display.close()
        if debugging():
            raise
        where = f"{error.filename}: " if error.filename else ""
        print(f"momo {command}: error: {where}{error.strerror or error}", file=sys.stderr)
        raise typer.Exit(1) from None
    finally:
        handler.display.close()
        library.removeHandler(handler)


def open_runtime_from(model, text_features, distilbert, clip, device, dtype, sampling_steps=None):
    from momo_tools.pipeline.runtime import open_runtime

    return open_runtime(model, text_features, distilbert, clip, device, dtype, sampling_steps)


SamplingStepsOption = Annotated[
    Optional[int],
    typer.Option(
        metavar="N",
        help="DDIM steps: N of the model's trained steps, evenly spaced (default: all of them; a cache, "
        "a transfer window and an output record which).",
    ),
]
