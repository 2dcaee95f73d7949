"""`momo transfer --leader L --follower F -o OUT`: MoMo motion transfer, one output per follower."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from momo_tools.cli.common import (CacheOption, ClipOption, DeviceOption, DistilbertOption, DtypeOption, ModelOption,
                                   NoCacheOption, TextFeaturesOption, cache_folder, open_runtime_from, reported)
from momo_tools.cli.invert import parse_rates


def parse_range(text: str, option: str) -> tuple[int, int]:
    """'A:B' inclusive; a negative end counts from the end (the published -1 / -10)."""
    first, sep, last = text.partition(":")
    try:
        return int(first), int(last)
    except ValueError:
        raise typer.BadParameter(f"takes START:END, got {text!r}", param_hint=option) from None


def transfer(
    out: Annotated[Optional[Path], typer.Option("-o", "--out", help="Output .npy (one follower) or folder.")] = None,
    leader: Annotated[Optional[str], typer.Option(help="Noise cache .h5, motion file, or prompt:TEXT.")] = None,
    follower: Annotated[Optional[list[str]], typer.Option(help="Noise cache, motion file or prompt:TEXT; repeat for "
                                                              "several (one output each).")] = None,
    manifest: Annotated[Optional[Path], typer.Option(help="JSON lines {leader, follower, out[, prompt, seed]}: many "
                                                          "transfers, batched; under torchrun each rank takes its share.")] = None,
    prompt: Annotated[Optional[str], typer.Option(help="The outputs' prompt (default: each follower's).")] = None,
    layers: Annotated[str, typer.Option(help="Mixing layers START:END, 0-based, inclusive (published 1:-1).")] = "1:-1",
    steps: Annotated[str, typer.Option(help="Mixing timesteps START:END, inclusive (published 10:-10).")] = "10:-10",
    guidance: Annotated[float, typer.Option(help="Scale for generated members (inverted ones and their outputs use 1).")] = 2.5,
    followers_per_prompt: Annotated[int, typer.Option(min=1, help="Seeds of a generated follower, concatenated.")] = 1,
    rotations: Annotated[bool, typer.Option(help="Inverted followers also lend their bent copies (see momo invert).")] = False,
    rates: Annotated[str, typer.Option(help="Turning rates for --rotations, degrees per second.")] = "-45,-22.5,22.5,45",
    direction: Annotated[str, typer.Option(help="copy: the leader's root yaw velocity onto the output; none.")] = "copy",
    seed: Annotated[int, typer.Option(help="Seed of generated members.")] = 0,
    length: Annotated[float, typer.Option(help="Seconds of generated members.")] = 6.0,
    batch: Annotated[int, typer.Option(min=2, help="Most motions per network pass (members + outputs).")] = 64,
    bvh: Annotated[bool, typer.Option(help="Also write each output as BVH (<out>.bvh, see momo export).")] = False,
    gif: Annotated[bool, typer.Option(help="Also write <out>.gif: leader | follower | output (see momo render).")] = False,
    model: ModelOption = None, text_features: TextFeaturesOption = None, distilbert: DistilbertOption = None,
    clip: ClipOption = None, device: DeviceOption = "auto", dtype: DtypeOption = "float32",
    cache: CacheOption = None, no_cache: NoCacheOption = False,
) -> None:
    """Transfer the leader's outline onto each follower's style (Monkey See, Monkey Do)."""
    from momo_tools.errors import InputError
    from momo_tools.transfer.jobs import MemberSpec, TransferJob, TransferSettings, run_transfer_jobs, share_of
    from momo_tools.transfer.window import TransferWindow

    if direction not in ("copy", "none"):
        raise typer.BadParameter("copy or none", param_hint="--direction")
    frames = max(2, round(length * 20))
    with reported("transfer"):
        if manifest is not None:
            jobs = read_manifest(manifest, frames, seed)
            rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
            jobs = share_of(jobs, rank, world)
            if not jobs:
                print(f"momo transfer: rank {rank} of {world}: no job left for this process", file=sys.stderr)
                return
        else:
            if leader is None or not follower or out is None:
                raise typer.BadParameter("give --leader, --follower and -o (or --manifest)")
            followers = tuple(MemberSpec(f, seed, frames) for f in follower)
            if len(followers) == 1:
                if out.suffix != ".npy":
                    raise typer.BadParameter("one follower writes a .npy", param_hint="--out")
                outputs = (out,)
            else:
                outputs = tuple(out / f"{i:02d}_{_member_name(f)}.npy" for i, f in enumerate(follower))
            jobs = [TransferJob(MemberSpec(leader, seed, frames), followers, outputs, prompt)]
        runtime = open_runtime_from(model, text_features, distilbert, clip, device, dtype)
        n_layers, n_steps = len(runtime.model.denoiser.layers), runtime.model.schedule.steps
        window = TransferWindow.from_ranges(n_layers, n_steps, *parse_range(layers, "--layers"),
                                            *parse_range(steps, "--steps"))
        settings = TransferSettings(guidance=guidance, window=window, direction=direction,
                                    rotations=(0.0,) + parse_rates(rates) if rotations else (),
                                    followers_per_prompt=followers_per_prompt, cache_dir=cache_folder(cache, no_cache),
                                    batch_rows=batch, bvh=bvh, gif=gif)
        results = run_transfer_jobs(runtime, jobs, settings)
        for result in results:
            for path in result.written:
                print(path)
        failed = [r for r in results if r.error]
        if failed:
            print(f"momo transfer: {len(failed)} of {len(results)} job(s) failed", file=sys.stderr)
            raise typer.Exit(1)
        if not results:
            raise InputError(manifest or Path("."), "no transfer job to run")


def _member_name(text: str) -> str:
    if text.startswith("prompt:"):
        return "prompt"
    return Path(text).name.split(".")[0]


def read_manifest(path: Path, frames: int, seed: int):
    from momo_tools.errors import InputError
    from momo_tools.transfer.jobs import MemberSpec, TransferJob

    jobs = []
    base = path.parent
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        raise InputError(path, f"unreadable ({error})") from None
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            followers = entry["follower"] if isinstance(entry["follower"], list) else [entry["follower"]]
            outs = entry["out"] if isinstance(entry["out"], list) else [entry["out"]]
            job_seed = int(entry.get("seed", seed))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
            raise InputError(path, f"line {number}: not a job {{leader, follower, out}} ({error})") from None
        if len(outs) != len(followers):
            raise InputError(path, f"line {number}: {len(followers)} follower(s) but {len(outs)} out path(s)")

        def resolve(text: str) -> str:
            return text if text.startswith("prompt:") or Path(text).is_absolute() else str(base / text)

        jobs.append(TransferJob(MemberSpec(resolve(entry["leader"]), job_seed, frames),
                                tuple(MemberSpec(resolve(f), job_seed, frames) for f in followers),
                                tuple(Path(resolve(o)) for o in outs), entry.get("prompt")))
    return jobs
