"""Outputs are never stale and never destroy anything: provenance decides what is up to date, an output that is an
input is refused naming both, outputs are checked before work starts, get a plain file's mode, and nothing of a
killed run stays behind. Runs on the repository's examples alone."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from momo_tools.errors import MomoError
from momo_tools.io.atomic import remove_stale_parts, save_npy

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
WALK, RUN = EXAMPLES / "cmu" / "walk.bvh", EXAMPLES / "cmu" / "run.bvh"


def momo(*args, cwd: Path | None = None, umask: int | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "momo_tools.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
        preexec_fn=(lambda: os.umask(umask)) if umask else None,
    )


def one_error_line(run: subprocess.CompletedProcess, *needles: str) -> None:
    assert run.returncode == 1, (run.returncode, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and all(n in lines[0] for n in needles), run.stderr


@pytest.mark.slow
def test_convert_redoes_what_another_input_or_option_would_change(tmp_path: Path) -> None:
    out = tmp_path / "x.npy"
    assert momo("convert", WALK, "-o", out).returncode == 0
    walk = np.load(out)
    assert momo("convert", RUN, "-o", out).returncode == 0  # x.npy is newer than run.bvh: still redone
    run = np.load(out)
    assert run.shape != walk.shape
    again = momo("convert", RUN, "-o", out)
    assert "up to date" in again.stderr and np.array_equal(np.load(out), run)
    slower = momo("convert", RUN, "-o", out, "--fps", "60")
    assert "up to date" not in slower.stderr and len(np.load(out)) > len(run)
    out.write_bytes(b"garbage")  # newer than the input, not what was written
    assert "up to date" not in momo("convert", RUN, "-o", out, "--fps", "60").stderr
    assert len(np.load(out)) > len(run)
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["options"]["fps"] == 60.0 and len(sidecar["source_sha256"]) == 64


@pytest.mark.slow
def test_folder_mode_redoes_an_input_edited_in_place_with_an_older_mtime(tmp_path: Path) -> None:
    inputs, out = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    shutil.copy(WALK, inputs / "clip.bvh")
    assert momo("convert", inputs, "-o", out).returncode == 0
    first = np.load(out / "new_joint_vecs" / "clip.npy")
    assert "up to date 1" in momo("convert", inputs, "-o", out).stderr
    shutil.copy(RUN, inputs / "clip.bvh")
    os.utime(inputs / "clip.bvh", (1_000_000, 1_000_000))  # 1970: older than every output
    redo = momo("convert", inputs, "-o", out)
    assert "converted 1" in redo.stderr
    assert np.load(out / "new_joint_vecs" / "clip.npy").shape != first.shape
    assert "clip" in json.loads((out / "momo-convert.json").read_text())["motions"]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["convert", "export", "transfer", "transfer --bvh", "render"])
def test_an_output_that_is_an_input_is_refused_naming_both(tmp_path: Path, case: str) -> None:
    shutil.copy(WALK, tmp_path / "walk.bvh")
    (tmp_path / "walk.txt").write_text("a person walks\n")
    np.save(tmp_path / "joints.npy", np.zeros((10, 22, 3)))
    assert momo("convert", tmp_path / "walk.bvh", "-o", tmp_path / "self.npy").returncode == 0
    commands = {
        "convert": (["convert", "joints.npy", "-o", "joints.npy"], "joints.npy", "joints.npy"),
        "export": (["export", "self.npy", "-o", "walk.bvh", "--skeleton", "walk.bvh"], "walk.bvh", "walk.bvh"),
        "transfer": (
            ["transfer", "--leader", "self.npy", "--follower", "walk.bvh", "-o", "self.npy"],
            "self.npy",
            "self.npy",
        ),
        "transfer --bvh": (
            ["transfer", "--leader", "walk.bvh", "--follower", "self.npy", "-o", "walk.npy", "--bvh"],
            "walk.bvh",
            "walk.bvh",
        ),
        "render": (["render", "walk.bvh", "self.npy", "-o", "self.npy"], "self.npy", "self.npy"),
    }
    args, output, source = commands[case]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    run = momo(*args, cwd=tmp_path)
    one_error_line(run, output, f"is also an input ({source})")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def _manifest(folder: Path, jobs: list[dict]) -> Path:
    path = folder / "jobs.jsonl"
    path.write_text("".join(json.dumps(job) + "\n" for job in jobs))
    return path


@pytest.mark.parametrize(
    "case, problem",
    [
        ("same out", "two transfer outputs write this same file"),
        ("out escapes", "outside the manifest's folder"),
        ("absolute out", "outside the manifest's folder"),
        ("out is an input", "is also an input"),
        ("out is a folder", "is a folder"),
        ("out in a file", "is a file, not a folder"),
    ],
)
@pytest.mark.slow
def test_manifest_outputs_are_checked_before_any_work(tmp_path: Path, case: str, problem: str) -> None:
    shutil.copy(WALK, tmp_path / "walk.bvh")
    (tmp_path / "walk.txt").write_text("a person walks\n")
    assert momo("convert", tmp_path / "walk.bvh", "-o", tmp_path / "walk.npy").returncode == 0
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "o.npy").mkdir()
    (tmp_path / "flat").write_text("a file\n")
    job = {"leader": "walk.bvh", "follower": "walk.npy"}
    jobs = {
        "same out": [job | {"out": "a.npy"}, job | {"out": "./a.npy"}],
        "out escapes": [job | {"out": "../escaped.npy"}],
        "absolute out": [job | {"out": str(tmp_path.parent / "abs.npy")}],
        "out is an input": [job | {"out": "walk.npy"}],
        "out is a folder": [job | {"out": "taken/o.npy"}],
        "out in a file": [job | {"out": "flat/o.npy"}],
    }[case]
    start = time.perf_counter()
    run = momo("transfer", "--manifest", _manifest(tmp_path, jobs))
    one_error_line(run, problem)
    assert time.perf_counter() - start < 60  # refused before the model is even loaded
    assert not list(tmp_path.rglob("a.npy")) and not (tmp_path.parent / "escaped.npy").exists()


def test_outputs_get_the_mode_a_plain_open_gives(tmp_path: Path) -> None:
    for umask, mode in ((0o022, 0o644), (0o002, 0o664)):
        out = tmp_path / f"walk{umask}.npy"
        assert momo("convert", WALK, "-o", out, umask=umask).returncode == 0
        assert out.stat().st_mode & 0o777 == mode and out.with_suffix(".json").stat().st_mode & 0o777 == mode


def test_stale_parts_of_dead_processes_are_removed(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / "new_joint_vecs" / f".clip.npy.{dead.stdout.strip()}.k3j2.part"
    live = tmp_path / "new_joint_vecs" / f".other.npy.{os.getpid()}.x9q1.part"
    stale.parent.mkdir()
    stale.write_bytes(b"half")
    live.write_bytes(b"being written")
    inputs = tmp_path / "in"
    inputs.mkdir()
    shutil.copy(RUN, inputs / "clip.bvh")
    assert momo("convert", inputs, "-o", tmp_path).returncode == 0
    assert not stale.exists() and live.exists()
    assert remove_stale_parts(tmp_path / "new_joint_vecs") == []


def test_nothing_non_finite_is_ever_written(tmp_path: Path) -> None:
    with pytest.raises(MomoError, match="NaN or inf"):
        save_npy(tmp_path / "x.npy", np.array([1.0, np.nan]))
    assert not list(tmp_path.iterdir())


def _processes_with(marker: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and marker in (entry / "cmdline").read_bytes().decode(errors="replace"):
                found.append(int(entry.name))
        except OSError:
            continue
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the worker processes")
def test_convert_workers_stop_when_their_parent_is_killed(tmp_path: Path) -> None:
    inputs = tmp_path / "killed-run-inputs"
    inputs.mkdir()
    for index in range(40):
        shutil.copy(WALK, inputs / f"clip{index:02d}.bvh")
    parent = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "momo_tools.cli.main",
            "convert",
            str(inputs),
            "-o",
            str(tmp_path / "out"),
            "--jobs",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    parent.stderr.readline()  # the first result: the workers are running
    workers = [pid for pid in _processes_with(str(inputs)) if pid != parent.pid]
    assert workers
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(
        Path(f"/proc/{pid}").exists() and "Z" not in Path(f"/proc/{pid}/stat").read_text().split()[2]
        for pid in workers
        if Path(f"/proc/{pid}").exists()
    ):
        time.sleep(0.1)
    alive = [
        pid
        for pid in workers
        if Path(f"/proc/{pid}").exists() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    ]
    assert not alive, f"workers {alive} outlived their parent"
    written = len(list((tmp_path / "out" / "new_joint_vecs").glob("*.npy")))
    time.sleep(1.0)
    assert len(list((tmp_path / "out" / "new_joint_vecs").glob("*.npy"))) == written  # nothing writes any more


def _limited_writes(limit: int):
    """A child process whose files cannot grow past `limit` bytes: writes fail as on a full disk (EFBIG)."""
    import resource

    def limit_file_size() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # fail the write instead of killing the process
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return limit_file_size


@pytest.mark.slow
@pytest.mark.parametrize("command", ["convert", "convert folder", "export", "render", "invert", "transfer"])
def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path: Path, small_published: Path, command: str) -> None:
    inputs = tmp_path / "in"
    inputs.mkdir()
    shutil.copy(WALK, inputs / "walk.bvh")
    out = tmp_path / "out"
    out.mkdir()
    model = [
        "--model",
        small_published / "model000000000.pt",
        "--text-features",
        small_published / "features.npz",
        "--no-cache",
        "--device",
        "cpu",
    ]
    prompts = ["--leader", "prompt:a person walks forward slowly", "--follower", "prompt:a person jumps up and down"]
    args, target = {
        "convert": (["convert", inputs / "walk.bvh", "-o", out / "walk.npy"], out / "walk.npy"),
        "convert folder": (["convert", inputs, "-o", out / "data"], out / "data"),
        "export": (["export", inputs / "walk.bvh", "-o", out / "walk.bvh"], out / "walk.bvh"),
        "render": (["render", inputs / "walk.bvh", "-o", out / "walk.gif"], out / "walk.gif"),
        "invert": (
            [
                "invert",
                inputs / "walk.bvh",
                "-o",
                out / "walk.h5",
                "--prompt",
                "a person walks forward slowly",
                "--no-check",
                *model,
            ],
            out / "walk.h5",
        ),
        "transfer": (["transfer", *prompts, "-o", out / "t.npy", "--length", "1", *model], out / "t.npy"),
    }[command]
    run = subprocess.run(
        [sys.executable, "-m", "momo_tools.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=_limited_writes(16384),
    )
    assert run.returncode == 1, run.stderr
    errors = [line for line in run.stderr.splitlines() if "error:" in line or "] failed " in line]  # folder mode
    assert len(errors) == 1 and str(target) in errors[0] and "Traceback" not in run.stderr, run.stderr  # adds a tally
    left = [p for p in out.rglob("*") if p.is_file() and p.name != "momo-convert.json"]
    assert left == [], left


def test_a_folder_written_in_place_is_old_or_new_never_half(tmp_path):
    """A model folder is swapped in whole: a write that fails leaves the old one as it was and no parts behind."""
    from momo_tools.io.atomic import write_folder_atomically

    folder = tmp_path / "model"
    write_folder_atomically(folder, lambda tmp: (tmp / "weights.pt").write_text("old"))

    def failing(tmp):
        (tmp / "weights.pt").write_text("new, half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_folder_atomically(folder, failing)
    assert (folder / "weights.pt").read_text() == "old"
    write_folder_atomically(folder, lambda tmp: (tmp / "weights.pt").write_text("new"))
    assert (folder / "weights.pt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]
    assert oct(folder.stat().st_mode & 0o777) == oct(0o777 & ~_umask()), "a folder gets mkdir's mode"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
