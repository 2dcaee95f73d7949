"""Option groups: options that several commands share, declared once as a dataclass whose fields are typer options.

`@with_groups(reading=Reading, runtime=RuntimeChoice)` adds a group's fields to a command's options and hands the
command one value per group, so a command's signature lists only what is its own."""

from __future__ import annotations

import functools
import inspect
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from momo_tools.cli.common import (
    BodyModelsOption,
    CacheOption,
    ClipOption,
    DeviceOption,
    DistilbertOption,
    DtypeOption,
    JointMapOption,
    ModelOption,
    NoCacheOption,
    SamplingStepsOption,
    ScaleOption,
    SourceFpsOption,
    TextFeaturesOption,
    TrimOption,
    TrustPickleOption,
    UpOption,
    cache_folder,
    member_reading,
    open_runtime_from,
    reading_options,
)


def with_groups(**groups: type) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A decorator: each keyword names a command parameter that receives the group (a dataclass of options) made
    from its options on the command line."""

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        signature = inspect.signature(command, eval_str=True)
        own = [parameter for name, parameter in signature.parameters.items() if name not in groups]
        added = []
        for group in groups.values():
            hints = typing.get_type_hints(group, include_extras=True)
            added += [
                inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, annotation=hints[f.name], default=f.default)
                for f in fields(group)
            ]

        @functools.wraps(command)
        def run(**given: Any) -> Any:
            for name, group in groups.items():
                given[name] = group(**{f.name: given.pop(f.name) for f in fields(group)})
            return command(**given)

        run.__signature__ = signature.replace(parameters=own + added)  # type: ignore[attr-defined]
        return run

    return decorate


@dataclass(frozen=True)
class Reading:
    """How motion files are read (momo convert's options)."""

    joint_map: JointMapOption = None
    scale: ScaleOption = None
    up: UpOption = None
    fps: SourceFpsOption = None
    trim: TrimOption = None
    body_models: BodyModelsOption = None
    trust_pickle: TrustPickleOption = False

    def load_options(self):  # -> LoadOptions, imported late: reading options do not load torch
        return reading_options(
            self.joint_map, self.up, self.fps, self.scale, self.trim, self.body_models, self.trust_pickle
        )


@dataclass(frozen=True)
class ExportReading:
    """How `momo export` reads a motion file (its --fps is the BVH's rate, so the source's is --source-fps)."""

    joint_map: JointMapOption = None
    scale: ScaleOption = None
    up: UpOption = None
    source_fps: Annotated[
        Optional[float],
        typer.Option(metavar="FPS", help="Source frame rate of MOTION when it is not features (momo convert's --fps)."),
    ] = None
    trim: TrimOption = None
    body_models: BodyModelsOption = None
    trust_pickle: TrustPickleOption = False

    def load_options(self):
        return reading_options(
            self.joint_map,
            self.up,
            self.source_fps,
            self.scale,
            self.trim,
            self.body_models,
            self.trust_pickle,
            "--source-fps",
        )


def _member_option(role: str, what: str, metavar: str, kind: type = str) -> Any:
    return Annotated[
        Optional[kind],
        typer.Option(
            f"--{role}-{what}",
            metavar=metavar,  # type: ignore[valid-type]
            help=f"As --{what}, for the {role} file alone.",
        ),
    ]


@dataclass(frozen=True)
class MemberReadings:
    """A transfer's leader and followers read each their own way: these override the reading options for one
    role's files."""

    leader_joint_map: _member_option("leader", "joint-map", "FILE", Path) = None
    follower_joint_map: _member_option("follower", "joint-map", "FILE", Path) = None
    leader_up: _member_option("leader", "up", "AXIS") = None
    follower_up: _member_option("follower", "up", "AXIS") = None
    leader_scale: _member_option("leader", "scale", "M", float) = None
    follower_scale: _member_option("follower", "scale", "M", float) = None
    leader_fps: _member_option("leader", "fps", "FPS", float) = None
    follower_fps: _member_option("follower", "fps", "FPS", float) = None
    leader_trim: _member_option("leader", "trim", "START:END") = None
    follower_trim: _member_option("follower", "trim", "START:END") = None

    def of(self, role: str, shared):
        """The `LoadOptions` of `role`'s files over the `shared` ones; None where the role gives none."""
        values = [getattr(self, f"{role}_{what}") for what in ("joint_map", "up", "fps", "scale", "trim")]
        return member_reading(shared, role, *values)


@dataclass(frozen=True)
class RuntimeChoice:
    """The model, its text encoders, and where and how it runs."""

    model: ModelOption = None
    text_features: TextFeaturesOption = None
    distilbert: DistilbertOption = None
    clip: ClipOption = None
    device: DeviceOption = "auto"
    dtype: DtypeOption = "float32"
    sampling_steps: SamplingStepsOption = None

    def open(self):  # -> Runtime
        return open_runtime_from(
            self.model, self.text_features, self.distilbert, self.clip, self.device, self.dtype, self.sampling_steps
        )


@dataclass(frozen=True)
class Caching:
    """Where inversions are cached."""

    cache: CacheOption = None
    no_cache: NoCacheOption = False

    def folder(self) -> Path | None:
        return cache_folder(self.cache, self.no_cache)


def _default_rates() -> str:
    from momo_tools.motion.bend import DEFAULT_RATES

    return ",".join(f"{rate:g}" for rate in DEFAULT_RATES)


@dataclass(frozen=True)
class Bending:
    """Bent copies: a motion also inverted along paths that turn at these rates (momo invert), and lent by a
    follower (momo transfer)."""

    rotations: Annotated[
        bool,
        typer.Option(
            "--rotations",
            help="Also invert copies whose path bends at the --rates "
            "turning rates (momo transfer: inverted followers "
            "lend them too).",
        ),
    ] = False
    rates: Annotated[
        str, typer.Option(metavar="DEG/S,...", help="Turning rates of --rotations copies, degrees per second.")
    ] = _default_rates()

    def bend_rates(self) -> tuple[float, ...]:
        """The motion itself (0) and the copies' rates, or none without --rotations."""
        return (0.0,) + parse_rates(self.rates) if self.rotations else ()


def parse_rates(text: str) -> tuple[float, ...]:
    try:
        rates = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        rates = (math.nan,)
    if not rates or not all(math.isfinite(rate) and abs(rate) <= 720 for rate in rates):
        raise typer.BadParameter(
            f"comma-separated degrees per second (at most 720), got {text!r}", param_hint="--rates"
        )
    return rates


@dataclass(frozen=True)
class OutputRules:
    """Where a transfer may write, and what it may replace."""

    outputs_anywhere: Annotated[
        bool,
        typer.Option(
            "--outputs-anywhere", help="Let manifest outputs lie outside the manifest's folder (absolute paths, ../)."
        ),
    ] = False
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Replace output files that exist though no transfer wrote them (no sidecar beside them)."
        ),
    ] = False


@dataclass(frozen=True)
class ExtraFiles:
    """What each transfer output writes besides its features and sidecar."""

    bvh: Annotated[bool, typer.Option("--bvh", help="Also write each output as BVH (<out>.bvh, see momo export).")] = (
        False
    )
    foot_lock: Annotated[
        bool, typer.Option("--foot-lock/--no-foot-lock", help="Hold the BVH's feet where they are planted.")
    ] = True
    gif: Annotated[
        bool, typer.Option("--gif", help="Also write <out>.gif: leader | follower | output (see momo render).")
    ] = False
    html: Annotated[
        bool, typer.Option("--html", help="Also write <out>.html: leader | follower | output in 3-D (see momo view).")
    ] = False
    attention: Annotated[
        bool,
        typer.Option(
            "--attention",
            help="Also write <out>.attention.npz: per mixed layer and step, the follower frames each output frame "
            "attends (momo view shows the most attended one under the output).",
        ),
    ] = False

    def files(self):  # -> OutputFiles
        from momo_tools.pipeline.transfer.settings import OutputFiles

        return OutputFiles(
            bvh=self.bvh, foot_lock=self.foot_lock, gif=self.gif, html=self.html, attention=self.attention
        )


@dataclass(frozen=True)
class Steer:
    """How far and how a transfer follows its followers (`pipeline/transfer/steering.py`)."""

    strength: Annotated[
        Optional[float],
        typer.Option(
            metavar="S",
            help="How much of the followers' style, 0 (the leader re-denoised) to 1 (every layer and step mixed); "
            "0.75 is the published window, the default (instead of --layers/--steps).",
        ),
    ] = None
    takes: Annotated[
        int,
        typer.Option(
            metavar="K",
            help="K different outputs of each pair, OUT_take1.npy ..., take k reproducible alone with "
            "--takes 1 --seed N+k-1 (and the same --variation).",
        ),
    ] = 1
    variation: Annotated[
        Optional[float],
        typer.Option(
            metavar="ETA",
            help="How far takes differ: the share of the follower's frames (in half-second blocks) each take "
            "leaves out, 0 to 0.9 (default: 0 for one take, 0.5 for several).",
        ),
    ] = None
    follower_weight: Annotated[
        Optional[list[float]],
        typer.Option(
            metavar="W",
            help="Blend the followers into ONE output: once per --follower, the share of its style "
            "(weights are normalised).",
        ),
    ] = None
    parts: Annotated[
        Optional[list[str]],
        typer.Option(
            metavar="PART",
            help="The followers' style on these body parts only, the leader's motion elsewhere (repeatable or "
            "comma-separated): arms, legs, upper, lower, spine, head, left_arm, right_arm, left_leg, right_leg.",
        ),
    ] = None
    mix: Annotated[
        Optional[list[str]],
        typer.Option(
            metavar="BLOCK",
            help="Mix these blocks too, beyond self-attention (repeatable or comma-separated): cross-attention, "
            "feed-forward; each output takes its followers' results of the block where its attention draws on them.",
        ),
    ] = None

    def steering(self, seed: int, layers_or_steps_given: bool):  # -> Steering, imported late (it loads torch)
        from momo_tools.pipeline.transfer.manifest import mix_of, parts_of
        from momo_tools.pipeline.transfer.steering import TAKE_VARIATION, Steering

        if self.strength is not None and layers_or_steps_given:
            raise typer.BadParameter("give --strength or --layers/--steps, not both", param_hint="--strength")
        variation = self.variation if self.variation is not None else (TAKE_VARIATION if self.takes > 1 else 0.0)
        weights = tuple(self.follower_weight or ())
        return Steering(self.strength, variation, seed, weights, parts_of(self.parts or []), mix_of(self.mix or []))
