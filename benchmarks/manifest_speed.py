"""8 leaders x 1 follower: one `--manifest` run (shared follower passes, one batch) against 8 separate transfers.

Random weights on the default model's architecture (4 x 256 decoder, MiniLM-sized text features), T = 120 frames,
100 steps, inverted members (guidance 1) as after `momo invert`. Prints seconds and sample-steps (one motion through
the network at one timestep) and the ratios; the target is at least 1.35x fewer sample-steps and 1.3x less time.

    python benchmarks/manifest_speed.py [--leaders 8]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from momo_tools import __version__
from momo_tools.io.noise_cache import NoiseRecord, write_noise_cache
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.motion_model import (
    MotionModel,
    TextEncoderSpec,
    humanml3d_normaliser,
)
from momo_tools.model.schedule import cosine_schedule
from momo_tools.model.text_encoders import PromptEncoder
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_transfer_jobs
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings

FRAMES = 120


def random_runtime() -> Runtime:
    torch.manual_seed(0)
    denoiser = Denoiser(DenoiserConfig(width=256, layers=4, ff_size=1024, token_dim=384, sentence_dim=384)).eval()
    model = MotionModel(
        denoiser,
        cosine_schedule(100),
        humanml3d_normaliser(),
        TextEncoderSpec("minilm", "minilm"),
        True,
        "random-weights",
        Path("random"),
    )

    def tokens(prompt: str) -> torch.Tensor:
        return torch.randn(8, 384, generator=torch.Generator().manual_seed(len(prompt)))

    def sentence(prompt: str) -> torch.Tensor:
        return torch.randn(384, generator=torch.Generator().manual_seed(len(prompt) + 1))

    return Runtime(model, PromptEncoder(tokens, sentence, "random"), torch.device("cpu"), None)


def manifest_against_separate(leaders: int) -> dict[str, tuple[float, int]]:
    """Seconds and sample-steps of `leaders` transfers onto one follower: run one by one ("separate") and as one
    manifest ("manifest")."""
    runtime = random_runtime()
    rows: list[int] = []
    runtime.model.denoiser.register_forward_pre_hook(lambda module, inputs: rows.append(inputs[0].shape[0]))
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        for index in range(leaders + 1):
            noise = torch.randn(FRAMES, 263, generator=torch.Generator().manual_seed(index)).numpy()
            record = NoiseRecord(noise, FRAMES, f"motion number {index}", runtime.provenance)
            write_noise_cache(folder / f"m{index}.h5", record, __version__)
        follower = MemberSpec(str(folder / f"m{leaders}.h5"))
        jobs = [
            TransferJob(MemberSpec(str(folder / f"m{i}.h5")), (follower,), (folder / f"out{i}.npy",))
            for i in range(leaders)
        ]
        settings = TransferSettings(TransferMethod(direction="none", plant=False, smooth=0.0), batch_rows=64)
        figures = {}
        for name, batches in (("separate", [[job] for job in jobs]), ("manifest", [jobs])):
            rows.clear()
            start = time.perf_counter()
            for batch in batches:
                run_transfer_jobs(runtime, batch, settings)
            figures[name] = (time.perf_counter() - start, sum(rows))
    return figures


def report_lines(leaders: int, figures: dict[str, tuple[float, int]]) -> list[str]:
    (t_sep, s_sep), (t_man, s_man) = figures["separate"], figures["manifest"]
    return [
        f"{leaders} leaders x 1 follower, T = {FRAMES}, 100 steps, {torch.get_num_threads()} threads",
        f"  separate transfers: {t_sep:7.2f} s, {s_sep:6d} sample-steps",
        f"  one manifest run:   {t_man:7.2f} s, {s_man:6d} sample-steps",
        f"  manifest saves {s_sep / s_man:.2f}x sample-steps and {t_sep / t_man:.2f}x time",
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaders", type=int, default=8)
    args = parser.parse_args(argv)
    print("\n".join(report_lines(args.leaders, manifest_against_separate(args.leaders))))


if __name__ == "__main__":
    main()
