"""Peak memory of `momo convert` on a long BVH: the bundled Bandai walk (22 joints, 132 channels) repeated forwards
and backwards to MINUTES of 120 fps, values rounded to 3 decimals, converted in a fresh process.

    python benchmarks/long_bvh_memory.py [--minutes 60] [-o DIR]

Measured (2 cores, 2026-12-20): an hour, 432,000 frames, 394 MB of text: 1.33 GB peak resident, 32 s (issue 39's
target: under 2 GB; before the parsing and cleanup worked in place and in chunks, 2.10 GB).
"""

from __future__ import annotations

import argparse
import gzip
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO / "examples" / "bandai" / "walk_giant.bvh.gz"


def write_long_bvh(path: Path, frames: int) -> None:
    """SOURCE's frames played forwards then backwards until `frames` at 120 fps."""
    text = gzip.decompress(SOURCE.read_bytes()).decode()
    head, motion = text.split("MOTION", 1)
    lines = [" ".join(f"{float(v):.3f}" for v in line.split()) for line in motion.strip().split("\n")[2:] if line]
    with open(path, "w") as out:
        out.write(f"{head}MOTION\nFrames: {frames}\nFrame Time: 0.008333\n")
        written = 0
        while written < frames:
            chunk = lines if (written // len(lines)) % 2 == 0 else lines[::-1]
            chunk = chunk[: frames - written]
            out.write("\n".join(chunk) + "\n")
            written += len(chunk)


_MEASURED = """
import sys
from momo_tools.cli.main import app
sys.argv = ["momo", "convert", sys.argv[1], "-o", sys.argv[2], "-q", "--force"]
try:
    app()
except SystemExit as exit:
    if exit.code:
        raise
print(next(line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM:")))
"""


def peak_of_convert(source: Path, out: Path) -> tuple[float, float]:
    """(peak resident GB, seconds) of `momo convert source -o out`, in a process of its own that reports its own
    peak: the high-water mark of its memory (`VmHWM`, reset by exec; `ru_maxrss` keeps the forking parent's)."""
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", _MEASURED, str(source), str(out)], check=True, capture_output=True, text=True
    )
    seconds = time.perf_counter() - start
    return int(done.stdout.split()[-1]) / 2**20, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("-o", "--out", type=Path, default=None)
    args = parser.parse_args()
    folder = args.out or Path(tempfile.mkdtemp(prefix="momo-long-bvh-"))
    folder.mkdir(parents=True, exist_ok=True)
    frames = int(args.minutes * 60 * 120)
    source = folder / "long.bvh"
    write_long_bvh(source, frames)
    peak, seconds = peak_of_convert(source, folder / "long.npy")
    print(f"{frames} frames ({source.stat().st_size / 1e6:.0f} MB): peak {peak:.2f} GB resident, {seconds:.1f} s")


if __name__ == "__main__":
    main()
