"""`momo transfer --leader L --follower F -o OUT`: MoMo motion transfer, one output per follower."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import MAX_SECONDS, QuietOption, parse_range, reported
from momo_tools.cli.options import (
    Bending,
    Caching,
    ExtraFiles,
    MemberReadings,
    OutputRules,
    Reading,
    RuntimeChoice,
    Steer,
    with_groups,
)
from momo_tools.motion.features import frames_of


@with_groups(
    reading=Reading,
    members=MemberReadings,
    bending=Bending,
    extras=ExtraFiles,
    rules=OutputRules,
    runtime=RuntimeChoice,
    caching=Caching,
    steer=Steer,
)
def transfer(
    reading: Reading,
    members: MemberReadings,
    bending: Bending,
    extras: ExtraFiles,
    rules: OutputRules,
    runtime: RuntimeChoice,
    caching: Caching,
    steer: Steer,
    out: Annotated[
        Optional[Path], typer.Option("-o", "--out", metavar="PATH", help="Output .npy (one follower) or folder.")
    ] = None,
    leader: Annotated[
        Optional[str], typer.Option(metavar="MEMBER", help="Noise cache .h5, motion file, or prompt:TEXT.")
    ] = None,
    follower: Annotated[
        Optional[list[str]],
        typer.Option(
            metavar="MEMBER", help="Noise cache, motion file or prompt:TEXT; repeat for several (one output each)."
        ),
    ] = None,
    leader_prompt: Annotated[
        Optional[str], typer.Option(metavar="TEXT", help="The leader motion's prompt (default: its caption sidecar).")
    ] = None,
    follower_prompt: Annotated[
        Optional[list[str]],
        typer.Option(
            metavar="TEXT",
            help="A follower motion's prompt "
            "(default: its caption sidecar); once for all followers or once per --follower.",
        ),
    ] = None,
    manifest: Annotated[
        Optional[Path],
        typer.Option(
            metavar="FILE",
            help="JSON lines {leader, follower, out[, "
            "prompt, seed, leader_prompt, follower_prompt, leader_joint_map, follower_up, ...]}: many "
            "transfers; current outputs are kept, a killed run resumes, and under torchrun each rank takes its share.",
        ),
    ] = None,
    prompt: Annotated[
        Optional[str], typer.Option(metavar="TEXT", help="The outputs' prompt (default: each follower's).")
    ] = None,
    layers: Annotated[
        str, typer.Option(metavar="START:END", help="Mixing layers, 0-based, inclusive (published 1:-1).")
    ] = "1:-1",
    steps: Annotated[
        str, typer.Option(metavar="START:END", help="Mixing timesteps, inclusive (published 10:-10).")
    ] = "10:-10",
    guidance: Annotated[
        float,
        typer.Option(metavar="SCALE", help="Scale for generated members (inverted ones and their outputs use 1)."),
    ] = 2.5,
    followers_per_prompt: Annotated[
        int, typer.Option(metavar="K", help="Seeds of a generated follower, concatenated.")
    ] = 1,
    direction: Annotated[
        str,
        typer.Option(
            metavar="MODE",
            help="path: the leader's root yaw and planar velocity "
            "onto the output (its trajectory at its pace); "
            "copy: the yaw velocity only (the paper's); "
            "none.",
        ),
    ] = "path",
    plant: Annotated[
        bool,
        typer.Option(
            "--plant/--no-plant",
            help="Plant the output's feet (by --lock-by's "
            "contacts, on --direction's path) while "
            "denoising, so the body is generated around feet "
            "that stick.",
        ),
    ] = True,
    lock_by: Annotated[
        str,
        typer.Option(
            metavar="WHOSE", help="Contacts the planting and the BVH's foot lock follow: leader or own (the output's)."
        ),
    ] = "leader",
    smooth: Annotated[
        float,
        typer.Option(
            metavar="FRAMES",
            help="Smooth the output's body along time by a Gaussian "
            "of this many frames, then plant its feet again "
            "(takes out much of the jerk that mixing adds; 0: "
            "none, the paper's).",
        ),
    ] = 0.75,
    transfer_steps: Annotated[
        Optional[int],
        typer.Option(
            metavar="N",
            help="Sample the transfer on N of the model's trained DDIM steps, the leader and follower still inverted "
            "at every one (unlike --sampling-steps, which respaces both).",
        ),
    ] = None,
    seed: Annotated[
        int, typer.Option(metavar="N", help="Seed of generated members and of the first take (--takes).")
    ] = 0,
    length: Annotated[float, typer.Option(metavar="SECONDS", help="Seconds of generated members.")] = 6.0,
    batch: Annotated[
        Optional[int],
        typer.Option(
            metavar="N",
            help="Pack jobs into network passes of at most N motions (members + outputs): faster on a GPU, but an "
            "output's float rounding then depends on the jobs beside it (default: each job alone, so its bytes "
            "never do).",
        ),
    ] = None,
    quiet: QuietOption = False,
) -> None:
    """Transfer the leader's outline onto each follower's style (Monkey See, Monkey Do).

    Every setting, input and output path is checked before any work starts: no output may be an input, two may not
    coincide, each must be writable."""
    if not (0 < length <= MAX_SECONDS):  # NaN fails too
        raise typer.BadParameter(f"must be between 0 and {MAX_SECONDS:g} seconds", param_hint="--length")
    if manifest is None and (leader is None or not follower or out is None):
        raise typer.BadParameter("give --leader, --follower and -o (or --manifest)")
    layer_range, step_range = parse_range(layers, "--layers"), parse_range(steps, "--steps")
    if transfer_steps is not None and runtime.sampling_steps is not None:
        raise typer.BadParameter("give --transfer-steps or --sampling-steps, not both", param_hint="--transfer-steps")
    if manifest is not None and steer.follower_weight:
        raise typer.BadParameter("a manifest line gives its own follower_weight", param_hint="--follower-weight")
    shared = reading.load_options()
    roles = {role: members.of(role, shared) for role in ("leader", "follower")}
    from momo_tools.io.motion_in import check_member_file  # after the usage errors, which need none of it

    with reported("transfer", quiet):
        if manifest is None:  # before the heavy imports: a missing file is named at once
            for source in [leader] + list(follower or []):
                check_member_file(source)
        from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

        method = TransferMethod(
            guidance=guidance,
            direction=direction,
            bend_rates=bending.bend_rates(),  # type: ignore[arg-type]
            followers_per_prompt=followers_per_prompt,
            plant=plant,
            lock_by=lock_by,
            smooth=smooth,
            transfer_steps=transfer_steps,
        )
        settings = TransferSettings(method, extras.files(), shared, caching.folder(), batch)
        window_given = (layers, steps) != ("1:-1", "10:-10")
        steering = steer.steering(seed, window_given)
    from dataclasses import replace

    from momo_tools.pipeline.transfer.jobs import share_of, single_job, with_takes
    from momo_tools.pipeline.transfer.manifest import read_manifest
    from momo_tools.pipeline.transfer.outputs import check_outputs
    from momo_tools.pipeline.transfer.run import run_transfer_jobs
    from momo_tools.transfer.mixing_window import MixingWindow

    frames = frames_of(length)
    with reported("transfer", quiet):
        if manifest is not None:
            jobs = read_manifest(manifest, frames, seed, shared, steering, steer.takes)
            check_outputs(
                jobs,
                extras=settings.files.extras,
                extra_inputs=[manifest],
                within=None if rules.outputs_anywhere else manifest.parent,
                force=rules.force,
            )
            rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
            jobs = share_of(jobs, rank, world)
            if not jobs:
                print(f"momo transfer: rank {rank} of {world}: no job left for this process", file=sys.stderr)
                return
        else:
            job = single_job(
                leader,
                follower,
                out,
                seed,
                frames,
                leader_prompt,
                follower_prompt,
                prompt,
                roles["leader"],
                roles["follower"],
                steering,
            )
            jobs = with_takes(job, steer.takes, seed)
            check_outputs(jobs, extras=settings.files.extras, force=rules.force)
        opened = runtime.open()
        if window_given:  # else each job's steering picks its window (the published one, or the parts')
            window = MixingWindow.from_ranges(
                len(opened.model.denoiser.layers), opened.model.schedule.trained_step_count, *layer_range, *step_range
            )
            settings = replace(settings, method=replace(method, window=window))
        results = run_transfer_jobs(opened, jobs, settings)
        for result in results:
            for path in result.written:
                print(path)
        kept = sum(len(r.written) for r in results if r.kept)
        if kept and not quiet:
            print(f"momo transfer: kept {kept} current output(s) (same model, settings and members)", file=sys.stderr)
        failed = [r for r in results if r.error]
        if failed:
            print(f"momo transfer: {len(failed)} of {len(results)} job(s) failed", file=sys.stderr)
            raise typer.Exit(1)
