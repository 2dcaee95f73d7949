"""pipelines/transfer.mk on a small model in the published layout: the whole chain from motion files and a pairs file
to BVH, GIF and HTML; make -j4 writes what make -j1 writes (the shared noise cache too), a second make has nothing to
do, and touching one input redoes only what depends on it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.slow  # the Makefile chain of every command

REPO = Path(__file__).resolve().parents[1]
CAPTIONS = {"walk": "a person walks forward", "run": "a person runs forward", "jump": "a person jumps forward"}


@pytest.fixture(scope="module")
def model(small_published: Path, tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    """The small checkpoint with fixed text features for the example clips' captions."""
    folder = tmp_path_factory.mktemp("pipeline_model")
    rng = np.random.default_rng(1)
    np.savez(
        folder / "features.npz",
        **{
            key: value
            for caption in CAPTIONS.values()
            for key, value in (
                (
                    f"text/{caption}/bert_tokens",
                    rng.standard_normal((len(caption.split()) + 2, 768)).astype(np.float32),
                ),
                (f"text/{caption}/clip_sentence", rng.standard_normal(512).astype(np.float32)),
            )
        },
    )
    return [
        "--model",
        str(small_published / "model000000000.pt"),
        "--text-features",
        str(folder / "features.npz"),
        "--device",
        "cpu",
    ]


def make(work: Path, model: list[str], *args: str) -> subprocess.CompletedProcess:
    momo = str(Path(sys.executable).with_name("momo"))
    command = [
        "make",
        "-f",
        str(REPO / "pipelines" / "transfer.mk"),
        "SRC=src",
        "PAIRS=pairs.txt",
        "OUT=out",
        f"MOMO={momo}",
        f"MODEL_FLAGS={' '.join(model)}",
        *args,
    ]
    return subprocess.run(
        command, cwd=work, capture_output=True, text=True, timeout=900, env=os.environ | {"OMP_NUM_THREADS": "1"}
    )


def chain(work: Path) -> Path:
    source = work / "src"
    source.mkdir(parents=True)
    for name in ("walk.bvh", "walk.txt", "run.bvh", "run.txt", "jump.bvh.gz", "jump.txt"):
        shutil.copy(REPO / "examples" / "cmu" / name, source / name)
    (work / "pairs.txt").write_text("# leader follower\nwalk run\njump run\nrun walk\nwalk jump\nrun jump\n")
    return work


def made_files(out: Path) -> dict[str, bytes]:
    """Every file the chain made, the shared noise cache's included, by path (noise caches by their noise: HDF5 files
    carry a creation time)."""
    files = {}
    for path in sorted(out.rglob("*")):
        if path.is_file():
            if path.suffix == ".h5":
                with h5py.File(path) as h5:
                    files[str(path.relative_to(out))] = h5["noise"][()].tobytes()
            else:
                files[str(path.relative_to(out))] = path.read_bytes()
    return files


def test_the_chain_in_parallel_equals_the_chain_in_order_and_is_incremental(model: list[str], tmp_path: Path) -> None:
    serial, parallel = chain(tmp_path / "serial"), chain(tmp_path / "parallel")
    first = make(serial, model, "-j1")
    assert first.returncode == 0, first.stderr
    second = make(parallel, model, "-j4")
    assert second.returncode == 0, second.stderr
    made = made_files(serial / "out")
    for pair in ("walk__run", "jump__run"):
        for suffix in (".npy", ".json", ".bvh", ".gif", ".html"):
            assert f"transfers/{pair}{suffix}" in made
    assert {f"noise/{name}.h5" for name in CAPTIONS} <= set(made)
    assert made == made_files(parallel / "out"), "make -j4 writes what make -j1 writes"
    assert make(parallel, model, "-q").returncode == 0, "after a run, everything is up to date"

    before = {path: path.stat().st_mtime_ns for path in (parallel / "out").rglob("*") if path.is_file()}
    time.sleep(1.1)
    (parallel / "src" / "walk.bvh").touch()
    assert make(parallel, model, "-q").returncode != 0
    again = make(parallel, model, "-j2")
    assert again.returncode == 0, again.stderr
    redone = {
        str(path.relative_to(parallel / "out"))
        for path, stamp in before.items()
        if path.stat().st_mtime_ns != stamp and "cache" not in path.parts
    }
    # The touched clip reads as before, so each transfer it is in is current: kept (its sidecar untouched), its
    # features touched for make, and what make derives from them redone.
    expected = {"features/walk.npy", "noise/walk.h5"} | {
        f"transfers/{pair}{s}"
        for pair in ("walk__run", "walk__jump", "run__walk")
        for s in (".npy", ".bvh", ".gif", ".html")
    }
    untouched = ("jump__run", "run__jump", "features/run", "features/jump", "noise/run", "noise/jump", ".json")
    assert expected <= redone and not any(part in name for name in redone for part in untouched), sorted(redone)
    assert make(parallel, model, "-q").returncode == 0
