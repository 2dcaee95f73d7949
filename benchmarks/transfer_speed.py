"""Speed of one MoMo transfer on the published architecture, our schedule against the published one.

12 decoder layers, 512 wide, random weights, T = 196, 100 DDIM steps; one leader, one follower, one output.
Cases: guidance 2.5 (everything generated) and guidance 1 (leader and follower inverted). Each case runs with our
schedule (one batched guidance pass, members dropped after the last mixing step) and with the published schedule
(two sequential guidance passes, every member through every step), in float32, ours again under bf16 autocast, and
ours on a respaced schedule of --respaced steps (the mixing window keeps its trained timesteps). Prints the median,
min and max of --repeats runs: seconds, sample-steps (one motion through the network at one timestep), GFLOP and
GFLOP/s, next to a 2048x2048 matmul measured in the same run, how far bf16 moves the results, and for each row the
load average before and after and the CPU time other processes took meanwhile (a quiet machine: under 5 % of the
row's wall time x cores). Last, --manifest-leaders transfers onto one follower as one manifest run against one by
one (`benchmarks/manifest_speed.py`, the default model's architecture; 0 skips it).

    python benchmarks/transfer_speed.py [--repeats 3] [--threads N] [--respaced 25] [--manifest-leaders 8]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from momo_tools.diffusion.ddim import ddim_invert, ddim_sample
from momo_tools.diffusion.predictors import RowPredictor, autocast, every_row, mixing
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.schedule import cosine_schedule
from momo_tools.model.text_features import TextFeatures
from momo_tools.pipeline.runtime import auto_dtype
from momo_tools.transfer.mixing_window import MixingWindow
from momo_tools.transfer.sampling import (
    OutputRows,
    mixed_attention,
    sample_transfer,
    with_outputs,
)

FRAMES = 196
SAMPLE = (
    Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "humanml3d" / "new_joint_vecs" / "012314.npy"
)


@dataclass
class Run:
    times: list[float]
    sample_steps: int
    gflop: float
    output: torch.Tensor
    load: tuple[float, float]  # 1-minute load average before and after
    others_cpu_s: float  # CPU seconds other processes used while it ran

    @property
    def seconds(self) -> float:
        return statistics.median(self.times)

    @property
    def quiet(self) -> bool:
        return is_quiet(self.others_cpu_s, sum(self.times))


def busy_cpu_seconds() -> float:
    """CPU seconds every process has used since boot (Linux /proc/stat; 0 elsewhere)."""
    try:
        fields = open("/proc/stat").readline().split()[1:]
    except OSError:
        return 0.0
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(v) for v in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def watch_machine() -> tuple[float, float, float]:
    """What `others_since` needs: the load average, every process's CPU seconds and this process's, now."""
    return os.getloadavg()[0], busy_cpu_seconds(), time.process_time()


def others_since(watch: tuple[float, float, float]) -> float:
    """CPU seconds other processes used since `watch_machine()` returned `watch`."""
    _, busy, own = watch
    return max(0.0, busy_cpu_seconds() - busy - (time.process_time() - own))


def is_quiet(others_cpu_s: float, wall_s: float) -> bool:
    """Quiet: other processes took under 5 % of the cores for the wall time measured."""
    return others_cpu_s < 0.05 * wall_s * (os.cpu_count() or 1)


def matmul_gflops(dtype: torch.dtype, size: int = 2048, repeats: int = 10) -> float:
    a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
    a @ b
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - start)
    return 2 * size**3 / statistics.median(times) / 1e9


def published_architecture() -> Denoiser:
    torch.manual_seed(0)
    config = DenoiserConfig(
        arch="decoder",
        width=512,
        layers=12,
        ff_size=1024,
        leading="tcond",
        memory="cond",
        token_dim=768,
        sentence_dim=512,
    )
    return Denoiser(config).eval()


def text_features(batch: int) -> TextFeatures:
    g = torch.Generator().manual_seed(1)
    return TextFeatures(
        torch.randn(batch, 10, 768, generator=g),
        torch.ones(batch, 10, dtype=torch.bool),
        torch.randn(batch, 512, generator=g),
    )


def published_guidance(
    model: Denoiser, text: TextFeatures, mask: torch.Tensor, guidance: float, dtype: torch.dtype | None
) -> RowPredictor:
    """The published schedule's predictor: a conditional pass, then an unconditional pass of every row."""

    def predict(x: torch.Tensor, t: int, rows: torch.Tensor, self_attention=None) -> torch.Tensor:
        timesteps = torch.full((len(x),), t)
        with autocast(x, dtype):
            cond = model(x, timesteps, text.rows(rows), mask[rows], self_attention).float()
            if guidance == 1.0:
                return cond
            uncond = model(x, timesteps, text.rows(rows).unconditional(), mask[rows]).float()
        return uncond + guidance * (cond - uncond)

    return predict


def run_transfer(
    model: Denoiser, noise: torch.Tensor, guidance: float, published: bool, dtype: torch.dtype | None, steps: int = 100
) -> torch.Tensor:
    """One leader (row 0), one follower (row 1), one output with the follower's prompt; DDIM on `steps` of the
    100 trained steps."""
    schedule = cosine_schedule(100) if steps == 100 else cosine_schedule(100).respaced(steps)
    window = MixingWindow.default(12, 100)
    outputs = [OutputRows(0, (1,))]
    text = text_features(2).rows([0, 1, 1])
    mask = torch.ones(2, FRAMES, dtype=torch.bool)
    if not published:
        return sample_transfer(
            model,
            schedule,
            noise,
            mask,
            text,
            torch.full((3,), guidance),
            outputs,
            window,
            keep_members=False,
            dtype=dtype,
        )[-1]
    x, mask = with_outputs(noise, mask, outputs)
    predict = mixing(
        published_guidance(model, text, mask, guidance, dtype),
        mixed_attention(outputs, 2),
        window.layers,
        window.timesteps,
        12,
    )
    with torch.no_grad():
        return ddim_sample(every_row(predict), x, schedule)[-1]


def measure(
    model: Denoiser,
    noise: torch.Tensor,
    guidance: float,
    published: bool,
    dtype: torch.dtype | None,
    repeats: int,
    steps: int = 100,
) -> Run:
    rows = []
    hook = model.register_forward_pre_hook(lambda module, args: rows.append(args[0].shape[0]))
    times, output = [], None
    watch = watch_machine()
    for _ in range(repeats):
        rows.clear()
        start = time.perf_counter()
        output = run_transfer(model, noise, guidance, published, dtype, steps)
        times.append(time.perf_counter() - start)
    others = others_since(watch)
    load_after = os.getloadavg()[0]
    hook.remove()
    sample_steps = sum(rows)
    with FlopCounterMode(display=False) as counter:
        run_transfer(model, noise, guidance, published, dtype, steps)
    return Run(times, sample_steps, counter.get_total_flops() / 1e9, output, (watch[0], load_after), others)


def reconstruction(model: Denoiser, dtype: torch.dtype | None) -> tuple[torch.Tensor, np.ndarray]:
    """Invert then re-denoise a real clip (HumanML3D 012314, normalised) with guidance 1: the noise and the joints."""
    from momo_tools.model.motion_model import humanml3d_normaliser
    from momo_tools.motion.humanml3d import recover_from_ric

    normaliser = humanml3d_normaliser()
    x0 = normaliser.normalise(torch.tensor(np.load(SAMPLE), dtype=torch.float32)[None])
    text, schedule = text_features(1), cosine_schedule(100)
    mask = torch.ones(1, x0.shape[1], dtype=torch.bool)

    def predict(x: torch.Tensor, t: int) -> torch.Tensor:
        with autocast(x, dtype):
            return model(x, torch.full((1,), t), text, mask).float()

    noise = ddim_invert(predict, x0, schedule)
    again = ddim_sample(predict, noise, schedule)
    return noise, recover_from_ric(normaliser.denormalise(again)[0].numpy().astype(np.float64))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--respaced", type=int, default=25, help="steps of the respaced row")
    parser.add_argument("--manifest-leaders", type=int, default=8, help="leaders of the manifest rows (0: none)")
    parser.add_argument(
        "--bf16",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the bf16 rows (default: only where the CPU has bf16 units, as --dtype auto decides)",
    )
    args = parser.parse_args(argv)
    with_bf16 = args.bf16 if args.bf16 is not None else auto_dtype(torch.device("cpu")) == "bf16"
    if args.threads:
        torch.set_num_threads(args.threads)
    model = published_architecture()
    noise = torch.randn(2, FRAMES, 263, generator=torch.Generator().manual_seed(2))
    bf16_speed = (
        f"bf16 {matmul_gflops(torch.bfloat16):.0f} GFLOP/s"
        if with_bf16
        else "bf16 rows skipped (no bf16 units on this CPU, where bf16 is emulated; --bf16 forces them)"
    )
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; matmul 2048^2: "
        f"float32 {matmul_gflops(torch.float32):.0f} GFLOP/s, {bf16_speed}"
    )
    print(
        f"{'case':<34}{'seconds':>9}{'min-max':>14}{'sample-steps':>14}{'GFLOP':>9}{'GFLOP/s':>9}"
        f"{'vs published':>14}   load before/after, others' CPU s"
    )
    quiet = True
    for guidance, label in ((2.5, "guidance 2.5 (generated)"), (1.0, "guidance 1 (inverted)")):
        published = measure(model, noise, guidance, True, None, args.repeats)
        ours = measure(model, noise, guidance, False, None, args.repeats)
        bf16 = measure(model, noise, guidance, False, torch.bfloat16, args.repeats) if with_bf16 else None
        respaced = measure(model, noise, guidance, False, None, args.repeats, args.respaced)
        rows = (
            ("published schedule, float32", published),
            ("ours, float32", ours),
            ("ours, bf16", bf16),
            (f"ours, float32, {args.respaced} steps", respaced),
        )
        for name, run in ((name, run) for name, run in rows if run is not None):
            ratio = run.seconds / published.seconds
            quiet &= run.quiet
            print(f"  {label}, {name}")
            print(
                f"{'':<34}{run.seconds:>9.2f}{f'{min(run.times):.2f}-{max(run.times):.2f}':>14}"
                f"{run.sample_steps:>14d}{run.gflop:>9.0f}{run.gflop / run.seconds:>9.0f}{ratio:>13.2f}x"
                f"   {run.load[0]:.2f}/{run.load[1]:.2f}, {run.others_cpu_s:.1f}{'' if run.quiet else ' (busy)'}"
            )
        print(
            "  outputs, ours vs published (float32): max |diff| "
            f"{float((ours.output - published.output).abs().max()):.2e}"
            + (
                f"; bf16 vs float32: max |diff| {float((bf16.output - ours.output).abs().max()):.2e}, "
                f"mean {float((bf16.output - ours.output).abs().mean()):.2e}"
                if bf16 is not None
                else ""
            )
        )
    if SAMPLE.is_file() and with_bf16:
        noise32, joints32 = reconstruction(model, None)
        noise16, joints16 = reconstruction(model, torch.bfloat16)
        relative = float((noise16 - noise32).abs().max() / noise32.abs().max())
        moved = float(np.linalg.norm(joints16 - joints32, axis=-1).mean() * 100)
        print(
            f"invert-then-denoise of 012314 (random weights, guidance 1): bf16 inverted noise differs from float32 "
            f"by {relative:.2e} of its largest value; the bf16 reconstruction's joints lie {moved:.3f} cm (mean) "
            "from the float32 reconstruction's"
        )
    if args.manifest_leaders:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from manifest_speed import manifest_against_separate, report_lines

        watch = watch_machine()
        figures = manifest_against_separate(args.manifest_leaders)
        others = others_since(watch)
        manifest_quiet = is_quiet(others, sum(seconds for seconds, _ in figures.values()))
        quiet &= manifest_quiet
        lines = report_lines(args.manifest_leaders, figures)
        print(
            f"manifest against separate runs: {lines[0]}; load {watch[0]:.2f}/{os.getloadavg()[0]:.2f}, "
            f"others' CPU {others:.1f} s{'' if manifest_quiet else ' (busy)'}"
        )
        print("\n".join(lines[1:]))
    print(
        f"the machine was {'quiet' if quiet else 'NOT quiet'}: other processes took "
        f"{'under' if quiet else 'over'} 5 % of the cores during {'every' if quiet else 'some'} row"
    )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
