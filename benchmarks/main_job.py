"""Where the README's main job spends its time, between the command and the files.

    python benchmarks/main_job.py [-o DIR]

Runs `momo transfer --leader examples/cmu/walk.bvh --follower examples/bandai/walk_giant.bvh.gz` three ways, each in
a fresh process: cold (an empty noise cache) with `--bvh --gif`, then cached with `--bvh --gif`, then cached with
neither (the README's `-o again.npy`); and `momo --help` and a usage error. For each run: the wall time from outside
(interpreter start included) and, measured inside, the phases: imports, model and text encoder load, reading and
converting the inputs, inversion (or reading the cache), sampling (with the planting done while denoising), smoothing
(and planting again), BVH export (IK), GIF, writes; nested in them the network's forwards and text encoding. The
network's forwards are then replayed bare (the same inputs, nothing around them): wall / bare network is the overhead
ratio. The machine's 1-minute load average before and after each run is printed beside it (a quiet machine: under
0.5 on 2 cores before a run).

Measured (2 cores, the bundled model, 2026-12-20, load 0.3-0.9 from the runs before): `--help` 0.18 s, a usage
error 0.27 s; cold with `--bvh --gif` 8.8 s (bare network 4.4 s: ratio 2.0); cached with `--bvh --gif` 6.6 s (ratio
2.6; the GIF 1.4 s: matplotlib's import 0.35 s, drawing, and Pillow's palette mapping); cached 4.8 s (sampling 3.1 s
of which network 2.7 and planting 0.2; bare network 2.4 s: ratio 2.0; torch's import alone 1.0 s). Before this
version the exit after torch took 0.4 s more (the entry point now ends the process once its output is flushed) and
the GIF 0.3 s more. Issue 40's targets for the runs (cached 4 s, ratio 1.5) are not met: torch's import and the
100 steps' network (2.4 s: 4 rows of 120 frames, the follower's 129 in two windows) leave 0.6 s for everything else.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LEADER, FOLLOWER = REPO / "examples" / "cmu" / "walk.bvh", REPO / "examples" / "bandai" / "walk_giant.bvh.gz"
CASES = {
    "cold, --bvh --gif": ("cold.npy", ["--bvh", "--gif"]),
    "cached, --bvh --gif": ("cached.npy", ["--bvh", "--gif"]),
    "cached": ("again.npy", []),
}
PHASES = (  # (phase, module, attribute): what each phase times, inclusive
    ("model and text encoder load", "momo_tools.cli.options", "open_runtime_from"),
    ("read and convert inputs", "momo_tools.pipeline.transfer.resolve", "read_motion"),
    ("inversion (or the cache)", "momo_tools.pipeline.transfer.resolve", "cached_inversions"),
    ("sampling", "momo_tools.pipeline.transfer.run", "sample_batch"),
    ("smoothing and planting again", "momo_tools.pipeline.transfer.write", "smooth_output"),
    ("BVH export (IK)", "momo_tools.pipeline.export", "export_bvh"),
    ("GIF", "momo_tools.pipeline.transfer.write", "_render_panels"),
    ("writes (.npy, .json)", "momo_tools.pipeline.transfer.write", "save_npy"),
    ("writes (.npy, .json)", "momo_tools.pipeline.transfer.record", "save_text"),
)
NESTED = (
    ("planting (in sampling and smoothing)", "momo_tools.pipeline.transfer.sample", "plant_feet"),
    ("planting (in sampling and smoothing)", "momo_tools.pipeline.transfer.write", "plant_feet"),
    ("text encoding", "momo_tools.model.text_encoders", "PromptEncoder.encode"),
)


def _timed(seconds: dict, phase: str, function):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            seconds[phase] += time.perf_counter() - start

    return wrapper


def _patch(seconds: dict, phase: str, module_name: str, attribute: str) -> None:
    import importlib

    owner = importlib.import_module(module_name)
    *path, name = attribute.split(".")
    for part in path:
        owner = getattr(owner, part)
    setattr(owner, name, _timed(seconds, phase, getattr(owner, name)))


def run_inside(out: Path, extras: list[str], cache: Path) -> dict:
    """One main job in this process, its phases timed (see the module note)."""
    started = time.perf_counter()
    from typer.testing import CliRunner

    from momo_tools.cli import options as cli_options
    from momo_tools.cli.main import app

    seconds: dict = defaultdict(float)
    seconds["imports"] = time.perf_counter() - started
    for phase, module, attribute in PHASES + NESTED:
        _patch(seconds, phase, module, attribute)
    calls: list = []  # every forward's inputs and start, to replay them bare
    watched: dict = {}
    opened = cli_options.open_runtime_from

    def open_and_watch(*args, **kwargs):
        runtime = opened(*args, **kwargs)
        network = runtime.model.denoiser

        def before(module, args, kwargs):
            calls.append((args, kwargs, time.perf_counter()))

        def after(module, args, kwargs, output):
            seconds["network forwards"] += time.perf_counter() - calls[-1][2]

        watched["hooks"] = (
            network.register_forward_pre_hook(before, with_kwargs=True),
            network.register_forward_hook(after, with_kwargs=True),
        )
        watched["network"] = network
        return runtime

    cli_options.open_runtime_from = open_and_watch
    result = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            str(LEADER),
            "--follower",
            str(FOLLOWER),
            "-o",
            str(out),
            "--cache",
            str(cache),
            *extras,
        ],
    )
    if result.exit_code != 0:
        raise SystemExit(result.output)
    seconds["inside"] = time.perf_counter() - started
    network = watched["network"]
    for hook in watched["hooks"]:
        hook.remove()  # the replay is not watched
    import torch

    with torch.no_grad():
        bare = time.perf_counter()
        for args, kwargs, _ in calls:
            network(*args, **kwargs)
        seconds["network bare (replayed)"] = time.perf_counter() - bare
    seconds["forwards"] = len(calls)
    return dict(seconds)


def _timed_process(command: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, timeout=900)
    return time.perf_counter() - start, done


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=Path, default=None, help="folder for the outputs (default: a temporary)")
    parser.add_argument("--inside", nargs=3, metavar=("OUT", "CACHE", "EXTRAS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.inside:
        out, cache, extras = args.inside
        print(json.dumps(run_inside(Path(out), json.loads(extras), Path(cache))), flush=True)
        os._exit(0)  # as the momo command ends (cli/main.py:run), without the interpreter's teardown
    folder = args.out or Path(tempfile.mkdtemp(prefix="momo-main-job-"))
    folder.mkdir(parents=True, exist_ok=True)
    cache = folder / "cache"
    momo = [sys.executable, "-m", "momo_tools.cli.main"]
    for label, command in (
        ("momo --help", momo + ["--help"]),
        (
            "usage error (--steps banana)",
            momo
            + [
                "transfer",
                "--leader",
                str(LEADER),
                "--follower",
                str(FOLLOWER),
                "-o",
                str(folder / "x.npy"),
                "--steps",
                "banana",
            ],
        ),
    ):
        wall, _ = _timed_process(command)
        print(f"{label}: {wall:.2f} s")
    for label, (name, extras) in CASES.items():
        load_before = os.getloadavg()[0]
        wall, done = _timed_process(
            [sys.executable, __file__, "--inside", str(folder / name), str(cache), json.dumps(extras)]
        )
        if done.returncode != 0:
            raise SystemExit(f"{label}: {done.stderr or done.stdout}")
        phases = json.loads(done.stdout.strip().splitlines()[-1])
        bare = phases["network bare (replayed)"]
        wall -= bare  # the replay ran in the same process, after the job
        print(
            f"\n{label}: {wall:.2f} s wall (load {load_before:.2f} -> {os.getloadavg()[0]:.2f}); "
            f"{phases['forwards']:.0f} network forwards; overhead ratio (wall / bare network) {wall / bare:.2f}"
        )
        for phase in ("imports",) + tuple(dict.fromkeys(p for p, _, _ in PHASES)):
            print(f"  {phase:32s} {phases.get(phase, 0.0):6.2f} s")
        for phase in (
            ("network forwards",) + tuple(dict.fromkeys(p for p, _, _ in NESTED)) + ("network bare (replayed)",)
        ):
            print(f"    {phase:36s} {phases.get(phase, 0.0):6.2f} s")
        timed = phases["imports"] + sum(phases.get(p, 0.0) for p in dict.fromkeys(p for p, _, _ in PHASES))
        print(
            f"  {'the rest of the command':32s} {phases['inside'] - timed:6.2f} s   (torch and the pipeline's "
            "imports, planning, the CLI)"
        )
        print(f"  {'interpreter start and exit':32s} {wall - phases['inside']:6.2f} s")


if __name__ == "__main__":
    main()
