"""`momo transfer --leader L --follower F -o OUT`: MoMo motion transfer, one output per follower."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (
    DEFAULT_RATES_TEXT,
    MAX_SECONDS,
    BodyModelsOption,
    CacheOption,
    ClipOption,
    DeviceOption,
    DistilbertOption,
    DtypeOption,
    FollowerFpsOption,
    FollowerJointMapOption,
    FollowerScaleOption,
    FollowerTrimOption,
    FollowerUpOption,
    JointMapOption,
    LeaderFpsOption,
    LeaderJointMapOption,
    LeaderScaleOption,
    LeaderTrimOption,
    LeaderUpOption,
    ModelOption,
    NoCacheOption,
    QuietOption,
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
    parse_range,
    positive_count,
    reading_options,
    reported,
)
from momo_tools.cli.invert import parse_rates
from momo_tools.motion.features import frames_of


def transfer(
    out: Annotated[Optional[Path], typer.Option("-o", "--out", metavar="PATH", help="Output .npy (one follower) or "
                                                                                    "folder.")] = None,
    leader: Annotated[Optional[str], typer.Option(metavar="MEMBER", help="Noise cache .h5, motion file, or "
                                                                         "prompt:TEXT.")] = None,
    follower: Annotated[Optional[list[str]], typer.Option(metavar="MEMBER", help="Noise cache, motion file or "
                                                          "prompt:TEXT; repeat for several (one output each).")] = None,
    leader_prompt: Annotated[Optional[str], typer.Option(metavar="TEXT", help="The leader motion's prompt (default: "
                                                                              "its caption sidecar).")] = None,
    follower_prompt: Annotated[Optional[list[str]], typer.Option(metavar="TEXT", help="A follower motion's prompt "
                               "(default: its caption sidecar); once for all followers or once per --follower.")] = None,
    manifest: Annotated[Optional[Path], typer.Option(metavar="FILE", help="JSON lines {leader, follower, out[, "
                        "prompt, seed, leader_prompt, follower_prompt, leader_joint_map, follower_up, ...]}: many "
                        "transfers, batched; under torchrun each rank takes its share.")] = None,
    outputs_anywhere: Annotated[bool, typer.Option("--outputs-anywhere", help="Let manifest outputs lie outside the "
                                                   "manifest's folder (absolute paths, ../).")] = False,
    prompt: Annotated[Optional[str], typer.Option(metavar="TEXT", help="The outputs' prompt (default: each "
                                                                       "follower's).")] = None,
    layers: Annotated[str, typer.Option(metavar="START:END", help="Mixing layers, 0-based, inclusive (published "
                                                                  "1:-1).")] = "1:-1",
    steps: Annotated[str, typer.Option(metavar="START:END", help="Mixing timesteps, inclusive (published "
                                                                 "10:-10).")] = "10:-10",
    guidance: Annotated[float, typer.Option(metavar="SCALE", help="Scale for generated members (inverted ones and "
                                                                  "their outputs use 1).")] = 2.5,
    followers_per_prompt: Annotated[int, typer.Option(metavar="K", help="Seeds of a generated follower, "
                                                                        "concatenated.")] = 1,
    rotations: Annotated[bool, typer.Option("--rotations", help="Inverted followers also lend their bent copies "
                                                                "(see momo invert).")] = False,
    rates: Annotated[str, typer.Option(metavar="DEG/S,...", help="Turning rates for --rotations, degrees per "
                                                                 "second.")] = DEFAULT_RATES_TEXT,
    direction: Annotated[str, typer.Option(metavar="MODE", help="path: the leader's root yaw and planar velocity "
                                                                "onto the output (its trajectory at its pace); "
                                                                "copy: the yaw velocity only (the paper's); "
                                                                "none.")] = "path",
    plant: Annotated[bool, typer.Option("--plant/--no-plant", help="Plant the output's feet (by --lock-by's "
                                                                  "contacts, on --direction's path) while "
                                                                  "denoising, so the body is generated around feet "
                                                                  "that stick.")] = True,
    smooth: Annotated[float, typer.Option(metavar="FRAMES", help="Smooth the output's body along time by a Gaussian "
                                                                 "of this many frames, then plant its feet again "
                                                                 "(takes out much of the jerk that mixing adds; 0: "
                                                                 "none, the paper's).")] = 0.75,
    seed: Annotated[int, typer.Option(metavar="N", help="Seed of generated members.")] = 0,
    length: Annotated[float, typer.Option(metavar="SECONDS", help="Seconds of generated members.")] = 6.0,
    batch: Annotated[int, typer.Option(metavar="N", help="Most motions per network pass (members + outputs, at "
                                                         "least 2).")] = 64,
    bvh: Annotated[bool, typer.Option("--bvh", help="Also write each output as BVH (<out>.bvh, see momo "
                                                    "export).")] = False,
    foot_lock: Annotated[bool, typer.Option("--foot-lock/--no-foot-lock", help="Hold the BVH's feet where they "
                                                                              "are planted.")] = True,
    lock_by: Annotated[str, typer.Option(metavar="WHOSE", help="Contacts the foot lock follows: leader or own (the "
                                                               "output's).")] = "leader",
    gif: Annotated[bool, typer.Option("--gif", help="Also write <out>.gif: leader | follower | output (see momo "
                                                    "render).")] = False,
    html: Annotated[bool, typer.Option("--html", help="Also write <out>.html: leader | follower | output in 3-D "
                                                      "(see momo view).")] = False,
    joint_map: JointMapOption = None, scale: ScaleOption = None, up: UpOption = None, fps: SourceFpsOption = None,
    trim: TrimOption = None, body_models: BodyModelsOption = None, trust_pickle: TrustPickleOption = False,
    leader_joint_map: LeaderJointMapOption = None, follower_joint_map: FollowerJointMapOption = None,
    leader_up: LeaderUpOption = None, follower_up: FollowerUpOption = None,
    leader_scale: LeaderScaleOption = None, follower_scale: FollowerScaleOption = None,
    leader_fps: LeaderFpsOption = None, follower_fps: FollowerFpsOption = None,
    leader_trim: LeaderTrimOption = None, follower_trim: FollowerTrimOption = None,
    model: ModelOption = None, text_features: TextFeaturesOption = None, distilbert: DistilbertOption = None,
    clip: ClipOption = None, device: DeviceOption = "auto", dtype: DtypeOption = "float32",
    cache: CacheOption = None, no_cache: NoCacheOption = False,
    sampling_steps: SamplingStepsOption = None, quiet: QuietOption = False,
) -> None:
    """Transfer the leader's outline onto each follower's style (Monkey See, Monkey Do).

    Every output path is checked before any work starts: none may be an input, two may not coincide, each must be
    writable."""
    from momo_tools.io.motion_in import check_member_file

    if direction not in ("copy", "path", "none"):
        raise typer.BadParameter("copy, path or none", param_hint="--direction")
    if lock_by not in ("leader", "own"):
        raise typer.BadParameter("leader or own", param_hint="--lock-by")
    if not (math.isfinite(length) and 0 < length <= MAX_SECONDS):
        raise typer.BadParameter(f"must be between 0 and {MAX_SECONDS:g} seconds", param_hint="--length")
    if not math.isfinite(guidance):
        raise typer.BadParameter("must be a number", param_hint="--guidance")
    if not (math.isfinite(smooth) and smooth >= 0):
        raise typer.BadParameter(f"must be 0 (none) or more frames, not {smooth:g}", param_hint="--smooth")
    positive_count(followers_per_prompt, "--followers-per-prompt")
    if batch < 2:
        raise typer.BadParameter(f"must be at least 2, not {batch}", param_hint="--batch")
    if manifest is None and (leader is None or not follower or out is None):
        raise typer.BadParameter("give --leader, --follower and -o (or --manifest)")
    layer_range, step_range = parse_range(layers, "--layers"), parse_range(steps, "--steps")
    reading = reading_options(joint_map, up, fps, scale, trim, body_models, trust_pickle)
    roles = {"leader": member_reading(reading, "leader", leader_joint_map, leader_up, leader_fps, leader_scale,
                                      leader_trim),
             "follower": member_reading(reading, "follower", follower_joint_map, follower_up, follower_fps,
                                        follower_scale, follower_trim)}
    if manifest is None:  # before the heavy imports: a missing file is named at once
        with reported("transfer", quiet):
            for source in [leader] + list(follower):
                check_member_file(source)
    from momo_tools.pipeline.transfer import (
        TransferSettings,
        check_outputs,
        read_manifest,
        run_transfer_jobs,
        share_of,
        single_job,
    )
    from momo_tools.transfer.window import TransferWindow

    frames = frames_of(length)
    extras = tuple(suffix for suffix, wanted in ((".bvh", bvh), (".gif", gif), (".html", html)) if wanted)
    with reported("transfer", quiet):
        if manifest is not None:
            jobs = read_manifest(manifest, frames, seed, reading)
            check_outputs(jobs, extras=extras, extra_inputs=[manifest],
                          within=None if outputs_anywhere else manifest.parent)
            rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
            jobs = share_of(jobs, rank, world)
            if not jobs:
                print(f"momo transfer: rank {rank} of {world}: no job left for this process", file=sys.stderr)
                return
        else:
            jobs = [single_job(leader, follower, out, seed, frames, leader_prompt, follower_prompt, prompt,
                               roles["leader"], roles["follower"])]
            check_outputs(jobs, extras=extras)
        runtime = open_runtime_from(model, text_features, distilbert, clip, device, dtype, sampling_steps)
        n_layers, n_steps = len(runtime.model.denoiser.layers), runtime.model.schedule.trained_steps
        window = TransferWindow.from_ranges(n_layers, n_steps, *layer_range, *step_range)
        settings = TransferSettings(guidance=guidance, window=window, direction=direction,
                                    rotations=(0.0,) + parse_rates(rates) if rotations else (),
                                    followers_per_prompt=followers_per_prompt, cache_dir=cache_folder(cache, no_cache),
                                    batch_rows=batch, bvh=bvh, foot_lock=foot_lock, lock_by=lock_by, gif=gif, html=html,
                                    reading=reading, plant=plant, smooth=smooth)
        results = run_transfer_jobs(runtime, jobs, settings)
        for result in results:
            for path in result.written:
                print(path)
        failed = [r for r in results if r.error]
        if failed:
            print(f"momo transfer: {len(failed)} of {len(results)} job(s) failed", file=sys.stderr)
            raise typer.Exit(1)

