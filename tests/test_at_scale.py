"""Manifests at scale on a small model: SIGKILLed and resumed, run twice at once over one folder, shared by torchrun's
ranks (one killed); every way ends with the bytes one uninterrupted run writes, keeps what was complete, and leaves
no temporary file, folder or marker behind."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from momo_tools.io.atomic import write_folder_atomically
from momo_tools.io.noise_cache import read_noise_cache

pytestmark = pytest.mark.slow  # many processes over a manifest of 200 jobs

REPO = Path(__file__).resolve().parents[1]
PROMPTS = ("a person walks forward slowly", "a person walks like a chicken flapping arms", "a person jumps up and down")
MOTIONS = 15
JOBS = 200
MOMO = [sys.executable, "-m", "momo_tools.cli.main"]
ONE_THREAD = {"OMP_NUM_THREADS": "1"}  # torchrun's ranks run at one thread; the bytes depend on the thread count


def _folder(path: Path, jobs: range = range(JOBS)) -> Path:
    """`path` holding MOTIONS crops of the fixture clip with captions, and a manifest of `jobs` of the pairs."""
    path.mkdir(parents=True)
    clip = np.load(REPO / "tests" / "data" / "humanml3d" / "new_joint_vecs" / "012314.npy")
    for index in range(MOTIONS):
        np.save(path / f"m{index:02d}.npy", clip[7 * index : 7 * index + 24 + 4 * (index % 5)])
        (path / f"m{index:02d}.txt").write_text(PROMPTS[index % 3] + "\n")
    _manifest(path / "jobs.jsonl", jobs)
    return path


def _manifest(path: Path, jobs: range) -> None:
    """Jobs `jobs` of the pairs of distinct motions, as a manifest at `path`."""
    pairs = [(a, b) for a in range(MOTIONS) for b in range(MOTIONS) if a != b][:JOBS]
    lines = [
        json.dumps({"leader": f"m{a:02d}.npy", "follower": f"m{b:02d}.npy", "out": f"out/m{a:02d}__m{b:02d}.npy"})
        for a, b in (pairs[index] for index in jobs)
    ]
    path.write_text("\n".join(lines) + "\n")


def _command(small_published: Path, folder: Path, manifest: str = "jobs.jsonl") -> list[str]:
    model = ["--model", str(small_published / "model000000000.pt"), "--text-features"]
    model += [str(small_published / "features.npz"), "--device", "cpu", "--sampling-steps", "4"]
    return ["transfer", "--manifest", str(folder / manifest), "--cache", str(folder / "cache"), *model]


def _start(arguments: list[str], folder: Path, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        arguments, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ | (env or {})
    )


def _finish(process: subprocess.Popen) -> str:
    _, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stderr[-3000:]
    return stderr


def _outputs(folder: Path) -> dict[str, bytes]:
    """Every output file, the JSON sidecars with the folder's own path taken out (they name their members)."""
    return {
        path.name: path.read_bytes().replace(str(folder).encode(), b"<folder>")
        for path in sorted((folder / "out").glob("*"))
    }


def _complete(folder: Path) -> dict[Path, tuple[int, int]]:
    """The outputs whose features and sidecar are both there, with their files' inode and mtime."""
    found = {}
    for sidecar in (folder / "out").glob("*.json"):
        features = sidecar.with_suffix(".npy")
        if features.exists():
            found[features] = tuple((p.stat().st_ino, p.stat().st_mtime_ns) for p in (features, sidecar))
    return found


def _leftovers(folder: Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob(".*")
        if ".part" in p.name or p.name.endswith((".old", "-writing"))
    )


def _kill_when(process: subprocess.Popen, reached, rng: random.Random) -> bool:
    """SIGKILL `process` a few random milliseconds after `reached()` holds; False where it ended first."""
    while process.poll() is None:
        if reached():
            time.sleep(rng.uniform(0, 0.03))
            process.send_signal(signal.SIGKILL)
            process.communicate()
            return True
        time.sleep(0.002)
    process.communicate()
    return False


@pytest.fixture(scope="module")
def uninterrupted(small_published: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    folder = _folder(tmp_path_factory.mktemp("scale") / "whole")
    _finish(_start(MOMO + _command(small_published, folder), folder, ONE_THREAD))
    outputs = _outputs(folder)
    assert len(outputs) == 2 * JOBS
    return outputs


def test_a_manifest_killed_five_times_and_resumed_writes_what_an_uninterrupted_run_writes(
    small_published: Path, tmp_path: Path, uninterrupted: dict[str, bytes]
) -> None:
    folder = _folder(tmp_path / "killed")
    rng = random.Random(0)
    # One kill while motions are inverted, four while outputs are written, at random counts of each.
    targets = [("cache", rng.randint(1, MOTIONS - 2))] + [("out", n) for n in sorted(rng.sample(range(5, JOBS - 5), 4))]
    kills = 0
    for where, count in targets:
        complete = _complete(folder)
        process = _start(MOMO + _command(small_published, folder), folder, ONE_THREAD)
        glob = "*.h5" if where == "cache" else "*.json"
        kills += _kill_when(process, lambda: len(list((folder / where).glob(glob))) >= count, rng)
        assert _complete(folder).items() >= complete.items(), "an output complete before was redone"
        partial = [p for p in (folder / "out").glob("*.npy") if not p.with_suffix(".json").exists()]
        assert len(partial) <= 1, partial  # one job at a time: a kill cuts one output at most
    assert kills == 5
    complete = _complete(folder)
    stderr = _finish(_start(MOMO + _command(small_published, folder), folder, ONE_THREAD))
    assert f"kept {len(complete)} current output(s)" in stderr
    assert _complete(folder).items() >= complete.items(), "an output complete before was redone"
    assert _outputs(folder) == uninterrupted, "the resumed outputs differ from an uninterrupted run's"
    assert _leftovers(folder) == []
    for entry in (folder / "cache").glob("*.h5"):
        read_noise_cache(entry)  # every entry whole and its checksum right


def test_two_runs_over_overlapping_manifests_write_what_a_serial_run_writes(
    small_published: Path, tmp_path: Path, uninterrupted: dict[str, bytes]
) -> None:
    """Jobs 0-119 and 80-199 of the manifest at once into one folder and cache: the 40 shared outputs are each
    written by one process, the other keeps or waits for them."""
    folder = _folder(tmp_path / "raced", range(0, 120))
    _manifest(folder / "b.jsonl", range(80, JOBS))
    runs = [
        _start(MOMO + _command(small_published, folder, name), folder, ONE_THREAD) for name in ("jobs.jsonl", "b.jsonl")
    ]
    logs = [_finish(run) for run in runs]
    wrote = [line.split("wrote ", 1)[1] for log in logs for line in log.splitlines() if ": wrote " in line]
    assert len(wrote) == len(set(wrote)) == JOBS, "an output was written twice, or not at all"
    assert _outputs(folder) == uninterrupted
    assert _leftovers(folder) == []
    for entry in (folder / "cache").glob("*.h5"):
        read_noise_cache(entry)


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (from /proc: each stat's fourth field)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # ended meanwhile
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def test_two_torchrun_ranks_write_what_one_process_writes_and_a_killed_rank_is_completed(
    small_published: Path, tmp_path: Path, uninterrupted: dict[str, bytes]
) -> None:
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "--no-python"]
    momo = str(Path(sys.executable).with_name("momo"))
    folder = _folder(tmp_path / "ranks")
    run = _start([*torchrun, momo, *_command(small_published, folder)], folder, ONE_THREAD)
    _finish(run)
    assert _outputs(folder) == uninterrupted, "two ranks' outputs differ from one process's"

    folder = _folder(tmp_path / "rank_killed")
    run = _start([*torchrun, momo, *_command(small_published, folder)], folder, ONE_THREAD)
    rng = random.Random(1)
    target = rng.randint(40, 120)
    while len(list((folder / "out").glob("*.json"))) < target:
        assert run.poll() is None, "the ranks ended before the kill"
        time.sleep(0.005)
    ranks = _children(run.pid)
    assert len(ranks) == 2, ranks
    os.kill(ranks[0], signal.SIGKILL)
    run.communicate(timeout=120)
    assert run.returncode != 0  # torchrun stops the other rank and reports the failure
    complete = _complete(folder)
    assert 0 < len(complete) < JOBS
    _finish(_start([*torchrun, momo, *_command(small_published, folder)], folder, ONE_THREAD))
    assert _complete(folder).items() >= complete.items()
    assert _outputs(folder) == uninterrupted
    assert _leftovers(folder) == []


def test_a_killed_folder_write_leaves_nothing_the_next_write_keeps(tmp_path: Path) -> None:
    """What a process killed inside `write_folder_atomically` leaves (its temporary folder, an old folder moved
    aside) is removed by the next write beside it; a live process's is left alone."""
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = [tmp_path / f".model.{dead.pid}.k3j2x9.part", tmp_path / f".model.{dead.pid}.q8w7e6.old"]
    for path in stale:
        path.mkdir()
        (path / "weights.pt").write_bytes(b"half")
    live = tmp_path / f".other.{os.getpid()}.a1b2c3.part"
    live.mkdir()
    write_folder_atomically(tmp_path / "model", lambda tmp: (tmp / "model.json").write_text("{}\n"))
    assert not any(path.exists() for path in stale) and live.is_dir()
    assert (tmp_path / "model" / "model.json").read_text() == "{}\n"
