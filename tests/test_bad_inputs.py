"""The last bad inputs of issue 39's corpus: each is one clear error line or a correct success, nothing half-written.

A device or a pipe named as a motion file, an End Site that swallowed the joints after it, a transfer output that
no transfer wrote, training data without one usable clip, and a run folder whose saved state is something else."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.motion_model import TextEncoderSpec
from momo_tools.train.loop import TrainSettings
from tests.conftest import REPO

WALK, RUN = REPO / "examples" / "cmu" / "walk.bvh", REPO / "examples" / "cmu" / "run.bvh"


def _momo(*args: object):
    return CliRunner().invoke(app, [str(arg) for arg in args])


@pytest.fixture(params=["a link to /dev/zero", "a named pipe"])
def endless(request, tmp_path: Path) -> Path:
    path = tmp_path / "in.bvh"
    if request.param == "a named pipe":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    return path


def test_a_device_or_pipe_is_refused_not_read_forever(endless: Path, tmp_path: Path) -> None:
    run = subprocess.run(  # a process of its own: a regression hangs it, not the suite
        [sys.executable, "-m", "momo_tools.cli.main", "convert", str(endless), "-o", str(tmp_path / "out.npy")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1 and f"{endless}: not a regular file" in run.stderr, run.stderr
    for command in (
        ["render", endless, "-o", tmp_path / "o.gif"],
        ["view", endless, "-o", tmp_path / "o.html"],
        ["export", endless, "-o", tmp_path / "o.bvh"],
        ["info", endless],
        ["invert", endless, "-o", tmp_path / "o.h5"],
        ["transfer", "--leader", endless, "--follower", WALK, "-o", tmp_path / "t.npy"],
    ):
        result = _momo(*command)
        assert result.exit_code == 1 and "not a regular file" in result.output, (command[0], result.output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bvh"]


def test_an_end_site_that_swallowed_joints_is_a_broken_hierarchy(tmp_path: Path) -> None:
    """The first End Site loses its `}` and one is added before MOTION: the braces balance, but the joints after it
    would hang from the wrong parent."""
    text = WALK.read_text()
    site = text.index("End Site")
    closing = text.index("}", site)
    broken = text[:closing] + text[closing + 1 :]
    motion = broken.index("MOTION")
    (tmp_path / "broken.bvh").write_text(broken[:motion] + "}\n" + broken[motion:])
    result = _momo("convert", tmp_path / "broken.bvh", "-o", tmp_path / "out.npy")
    line = text[:site].count("\n") + 1
    assert result.exit_code == 1, result.output
    assert f"the End Site at line {line} is not an OFFSET that ends its joint" in result.output
    assert not (tmp_path / "out.npy").exists()
    assert _momo("convert", WALK, "-o", tmp_path / "whole.npy").exit_code == 0  # the file as it was converts


@pytest.mark.slow
def test_a_transfer_never_replaces_a_file_no_transfer_wrote(tmp_path: Path, small_published: Path) -> None:
    model = ["--model", small_published / "model000000000.pt", "--text-features", small_published / "features.npz"]
    for path, caption in ((WALK, "a person walks forward slowly"), (RUN, "a person jumps up and down")):
        (tmp_path / path.name).write_bytes(path.read_bytes())
        (tmp_path / path.with_suffix(".txt").name).write_text(caption + "\n")
    mine = np.arange(263 * 3, dtype=np.float32).reshape(3, 263)
    np.save(tmp_path / "mine.npy", mine)
    (tmp_path / "jobs.jsonl").write_text('{"leader": "walk.bvh", "follower": "run.bvh", "out": "mine.npy"}\n')
    common = ["--sampling-steps", "4", "--no-cache", "--device", "cpu", *model]
    for refused in (
        _momo("transfer", "--manifest", tmp_path / "jobs.jsonl", *common),
        _momo(
            "transfer",
            "--leader",
            tmp_path / "walk.bvh",
            "--follower",
            tmp_path / "run.bvh",
            "-o",
            tmp_path / "mine.npy",
            *common,
        ),
    ):
        assert refused.exit_code == 1 and "exists and no transfer wrote it" in refused.output, refused.output
        assert "--force" in refused.output and np.array_equal(np.load(tmp_path / "mine.npy"), mine)
    forced = _momo("transfer", "--manifest", tmp_path / "jobs.jsonl", "--force", *common)
    assert forced.exit_code == 0, forced.output
    assert (tmp_path / "mine.json").is_file() and not list(tmp_path.glob(".*momo-writing"))
    assert _momo("transfer", "--manifest", tmp_path / "jobs.jsonl", *common).exit_code == 0  # a transfer's own
    (tmp_path / "mine.json").unlink()  # a run killed after the features, before its sidecar, leaves its marker
    (tmp_path / ".mine.npy.momo-writing").touch()
    resumed = _momo("transfer", "--manifest", tmp_path / "jobs.jsonl", *common)
    assert resumed.exit_code == 0 and (tmp_path / "mine.json").is_file(), resumed.output
    assert not (tmp_path / ".mine.npy.momo-writing").exists()


def test_training_data_without_a_usable_clip_leaves_no_run_folder(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "new_joint_vecs").mkdir(parents=True)
    (data / "texts").mkdir()
    pickled = np.empty(2, dtype=object)
    np.save(data / "new_joint_vecs" / "a.npy", pickled, allow_pickle=True)
    (data / "texts" / "a.txt").write_text("a person walks#a/DET person/NOUN walks/VERB#0.0#0.0\n")
    result = _momo("train", data, "-o", tmp_path / "run", "--steps", "2")
    assert result.exit_code == 1 and "no usable training clip" in result.output, result.output
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("damage", ["a state of something else", "settings of something else", "no state at all"])
def test_a_resumed_run_whose_files_are_something_else_is_one_line(tmp_path: Path, damage: str) -> None:
    run = tmp_path / "run"
    run.mkdir()
    settings = {
        "model": DenoiserConfig(width=32, layers=2, ff_size=64, token_dim=384, sentence_dim=384).to_json(),
        "train": asdict(TrainSettings()),
        "text_encoder": asdict(TextEncoderSpec("minilm", "minilm")),
    }
    (run / "settings.json").write_text(json.dumps({"train": 1} if damage.startswith("settings") else settings))
    if damage != "no state at all":
        torch.save({"something": 1}, run / "state.pt")
    result = _momo("train", tmp_path, "-o", run, "--resume", "--steps", "4")
    assert result.exit_code == 1 and "Traceback" not in result.output, result.output
    expected = {
        "a state of something else": "state.pt: not a momo training state (no model, ema, optimiser, step)",
        "settings of something else": "settings.json: not the settings of a momo run",
        "no state at all": "no run to resume",
    }[damage]
    assert expected in result.output, result.output
    written = {"train": 1} if damage.startswith("settings") else settings
    assert json.loads((run / "settings.json").read_text()) == written  # left as it was


def _flipped(path: Path, offset: int, into: Path) -> Path:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x10
    into.write_bytes(bytes(data))
    return into


def test_a_flipped_byte_in_a_noise_cache_is_caught(tmp_path: Path) -> None:
    """Every array byte of a cache, flipped one at a time at 64 random places, is caught on reading (the checksum of
    the arrays is stored with them); the whole file reads back as written."""
    import h5py

    from momo_tools.errors import InputError
    from momo_tools.io.noise_cache import BentCopy, NoiseRecord, Provenance, read_noise_cache, write_noise_cache

    rng = np.random.default_rng(0)
    record = NoiseRecord(
        noise=rng.standard_normal((40, 263)).astype(np.float32),
        length=40,
        prompt="a person walks",
        provenance=Provenance("m" * 64, "n" * 64, "minilm+minilm", 100),
        source_hash="s" * 64,
        bent_copies=(BentCopy(45.0, rng.standard_normal((40, 263)).astype(np.float32), 40),),
    )
    path = tmp_path / "entry.h5"
    write_noise_cache(path, record, "test")
    assert np.array_equal(read_noise_cache(path).noise, record.noise)
    with h5py.File(path) as h5:
        spans = [(h5[name].id.get_offset(), h5[name].id.get_storage_size()) for name in ("noise", "rotations/copy0")]
    places = [start + int(rng.integers(size)) for start, size in spans for _ in range(32)]
    for number, offset in enumerate(places):
        with pytest.raises(InputError, match="damaged|NaN or inf"):
            read_noise_cache(_flipped(path, offset, tmp_path / f"flipped{number}.h5"))


@pytest.mark.slow
def test_a_damaged_cache_entry_is_said_and_inverted_again(tmp_path: Path, small_published: Path) -> None:
    import h5py

    model = ["--model", small_published / "model000000000.pt", "--text-features", small_published / "features.npz"]
    common = ["--sampling-steps", "4", "--device", "cpu", "--cache", tmp_path / "cache", *model]
    features = np.load(REPO / "tests" / "data" / "humanml3d" / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "walk.npy", features[8:48])
    (tmp_path / "walk.txt").write_text("a person walks forward slowly\n")
    np.save(tmp_path / "jump.npy", features[118:154])
    (tmp_path / "jump.txt").write_text("a person jumps up and down\n")
    members = ["--leader", tmp_path / "walk.npy", "--follower", tmp_path / "jump.npy"]
    first = _momo("transfer", *members, "-o", tmp_path / "first.npy", *common)
    assert first.exit_code == 0, first.output
    entry = sorted((tmp_path / "cache").glob("*.h5"))[0]
    with h5py.File(entry) as h5:
        offset = h5["noise"].id.get_offset() + 1001
    _flipped(entry, offset, entry)
    again = _momo("transfer", *members, "-o", tmp_path / "again.npy", *common)
    assert again.exit_code == 0, again.output
    assert "damaged: its arrays do not match the checksum" in again.output and "inverting 1 motion(s)" in again.output
    # A motion is inverted alone, so inverted again it is the same noise, and the output the same bytes.
    assert np.load(tmp_path / "again.npy").tobytes() == np.load(tmp_path / "first.npy").tobytes()


@pytest.mark.slow
def test_a_long_take_converts_in_memory_that_keeps_an_hour_under_2_gb(tmp_path: Path) -> None:
    """A quarter of an hour at 120 fps (108,000 frames, 98 MB of text) converts under 0.6 GB peak; memory grows
    linearly with the frames from about 0.2 GB, so an hour stays under 2 GB (`benchmarks/long_bvh_memory.py`: 1.33 GB
    for the hour, 0.50 GB for this quarter)."""
    from benchmarks.long_bvh_memory import peak_of_convert, write_long_bvh

    write_long_bvh(tmp_path / "long.bvh", 108_000)
    peak, _ = peak_of_convert(tmp_path / "long.bvh", tmp_path / "long.npy")
    assert peak < 0.6, f"{peak:.2f} GB"
    assert np.load(tmp_path / "long.npy").shape == (17999, 263)
