"""Fuzzing every reader with damaged copies of real files: each damaged file is either refused with an `InputError`
naming it (the one line the commands print) or read into finite values, within seconds; damage that breaks the
file's structure must be refused. The generator is seeded, so a failure names a case that can be replayed;
`MOMO_FUZZ_SEEDS=200 python -m pytest tests/test_fuzz.py` runs a longer campaign (8,000 BVH files)."""

from __future__ import annotations

import gzip
import json
import os
import random
import re
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from momo_tools.errors import InputError
from momo_tools.io.motion_files import read_motion
from momo_tools.io.motion_in import convert_file
from momo_tools.io.noise_cache import (
    NoiseRecord,
    Provenance,
    read_noise_cache,
    write_noise_cache,
)
from momo_tools.model.checkpoint import load_model, save_own_model
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.motion_model import Normaliser, TextEncoderSpec
from momo_tools.pipeline.export import read_export_input
from momo_tools.pipeline.transfer.manifest import read_manifest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SEEDS = int(os.environ.get("MOMO_FUZZ_SEEDS", "8"))  # 40 damaged BVH files each; raise it for a longer campaign
SECONDS = 10.0  # per case: generous, a guard against hangs and runaway allocations, not a timing
# A numpy warning on stderr would be a second line beside the one error line: damaged values are refused first.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def _motion_lines(text: str) -> tuple[int, int]:
    """Index range of the frame lines in a BVH's text split into lines."""
    lines = text.splitlines()
    first = next(i for i, line in enumerate(lines) if line.strip().startswith("Frame Time")) + 1
    return first, len(lines)


def _breaking(rng: random.Random, text: str) -> tuple[str, str]:
    """Damage that makes a BVH wrong: (name, damaged text). Every one must be refused."""
    lines = text.splitlines()
    first, last = _motion_lines(text)
    row = rng.randrange(first, last)
    values = lines[row].split()
    kind = rng.randrange(8)
    if kind == 0:
        del values[rng.randrange(len(values))]
        lines[row] = " ".join(values)
        return "row lost a value", "\n".join(lines) + "\n"
    if kind == 1:  # from a row before the last (on the last row itself the count would not change)
        row = rng.randrange(first, last - 1)
        values = lines[row].split()
        del values[rng.randrange(len(values))]
        lines[row] = " ".join(values)
        lines[-1] += " 0.5"
        return "a value moved to the last row", "\n".join(lines) + "\n"
    if kind == 2:
        values[rng.randrange(len(values))] = rng.choice(["nan", "inf", "-inf", "abc", "1e400"])
        lines[row] = " ".join(values)
        return "a non-finite value", "\n".join(lines) + "\n"
    if kind == 3:
        frame_time = rng.choice(["0", "-0.01", "1e6", "1e-320", "nan", "inf", "abc"])
        return f"Frame Time {frame_time}", re.sub(r"Frame Time:\s*\S+", f"Frame Time: {frame_time}", text)
    if kind == 4:
        frames = rng.choice(["-1", "1000000000000", "1.5", "x"])
        return f"Frames {frames}", re.sub(r"Frames:\s*\S+", f"Frames: {frames}", text)
    if kind == 5:
        braces = [m.start() for m in re.finditer(r"[{}]", text[: text.index("MOTION")])]
        where = rng.choice(braces)
        return "a brace removed", text[:where] + text[where + 1 :]
    if kind == 6:
        matches = list(re.finditer(r"CHANNELS (\d)", text))
        match = rng.choice(matches)
        count = rng.choice([c for c in ("0", "1", "2", "4", "9") if c != match.group(1)])
        return f"CHANNELS {match.group(1)} -> {count}", text[: match.start(1)] + count + text[match.end(1) :]
    cut = rng.randrange(text.index("MOTION") + 10, len(text) - 40)
    while text[cut] in " \n":
        cut += 1
    return "cut inside the data", text[:cut]


def _any_damage(rng: random.Random, text: str) -> str:
    """Damage that may or may not leave a valid file: byte flips, odd numbers, renamed channels and joints."""
    kind = rng.randrange(5)
    if kind == 0:
        data = bytearray(text.encode())
        for _ in range(rng.randrange(1, 30)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return data.decode("latin-1")
    if kind == 1:
        return re.sub(
            r"OFFSET \S+",
            lambda m: "OFFSET " + rng.choice(["nan", "1e300", "0", "abc", "-5"]),
            text,
            count=rng.randrange(1, 6),
        )
    if kind == 2:
        return text.replace(
            rng.choice(["Zrotation", "Xrotation", "Yposition"]),
            rng.choice(["Wrotation", "Zposition", "Xrotation", ""]),
            rng.randrange(1, 4),
        )
    if kind == 3:
        names = re.findall(r"JOINT (\S+)", text)
        first, second = rng.sample(names, 2)
        return text.replace(f"JOINT {first}\n", f"JOINT {second}\n", 1)
    first, last = _motion_lines(text)
    lines = text.splitlines()
    row = rng.randrange(first, last)
    values = lines[row].split()
    values[rng.randrange(len(values))] = rng.choice(["1e300", "-1e300", "1e-320", "0", "99999"])
    lines[row] = " ".join(values)
    return "\n".join(lines) + "\n"


def _assert_refused_or_finite(read, path: Path, must_fail: bool, case: str) -> None:
    start = time.perf_counter()
    try:
        result = read(path)
    except InputError as error:
        assert str(path) in str(error) or path.name in str(error), (case, str(error))
        assert "\n" not in str(error), (case, str(error))
    else:
        assert not must_fail, f"{case}: accepted"
        values = (
            result[0] if isinstance(result, tuple) else getattr(result, "features", getattr(result, "joints", result))
        )
        assert np.isfinite(values).all(), f"{case}: non-finite result"
    assert time.perf_counter() - start < SECONDS, f"{case}: took {time.perf_counter() - start:.1f} s"


@pytest.mark.parametrize("seed", range(SEEDS))
def test_damaged_bvh_files_are_refused_or_read_finite(tmp_path: Path, seed: int) -> None:
    rng = random.Random(seed)
    text = (EXAMPLES / "cmu" / "run.bvh").read_text()
    for number in range(40):
        if number % 2 == 0:
            name, damaged = _breaking(rng, text)
            must_fail = True
        else:
            name, damaged, must_fail = "random damage", _any_damage(rng, text), False
        path = tmp_path / f"case{number}.bvh"
        if rng.random() < 0.25:
            data = gzip.compress(damaged.encode("latin-1", "replace"))
            if rng.random() < 0.5:  # a corrupt stream
                flipped = bytearray(data)
                flipped[rng.randrange(10, len(flipped))] ^= 0xFF
                data, must_fail, name = bytes(flipped), False, name + ", corrupt gzip"
            path = path.with_suffix(".bvh.gz")
            path.write_bytes(data)
        else:
            path.write_text(damaged, encoding="latin-1", errors="replace")
        _assert_refused_or_finite(convert_file, path, must_fail, f"seed {seed} case {number}: {name}")


def test_hostile_bvh_files_cost_neither_memory_nor_time(tmp_path: Path, monkeypatch) -> None:
    """A 500-level hierarchy, 20,000 joints, and a gzip bomb (its cap lowered to 4 MiB so the test stays small)."""
    monkeypatch.setattr("momo_tools.io.bvh.MAX_TEXT_BYTES", 4 << 20)
    text = (EXAMPLES / "cmu" / "run.bvh").read_text()
    deep = (
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
        + "".join(f"JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\n" for i in range(500))
        + "End Site\n{\nOFFSET 0 1 0\n}\n"
        + "}\n" * 501
        + "MOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n"
    )
    wide = (
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
        + "".join(
            f"JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 0\nEnd Site\n{{\nOFFSET 0 1 0\n}}\n}}\n" for i in range(20000)
        )
        + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n"
    )
    cases = {"deep.bvh": deep, "wide.bvh": wide}
    for name, body in cases.items():
        (tmp_path / name).write_text(body)
    bomb = tmp_path / "bomb.bvh.gz"
    bomb.write_bytes(gzip.compress(text.encode() + b" 0" * (3 << 20)))
    for name, problem in (("deep.bvh", "nests"), ("wide.bvh", "joints"), ("bomb.bvh.gz", "MiB")):
        with pytest.raises(InputError, match=problem):
            start = time.perf_counter()
            convert_file(tmp_path / name)
        assert time.perf_counter() - start < SECONDS


def _npy_cases(features: np.ndarray) -> dict[str, np.ndarray | bytes]:
    header = bytearray()
    buffer = __import__("io").BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f4", "fortran_order": False, "shape": (10**12, 263)})
    header = buffer.getvalue() + b"\0" * 4096
    return {
        "strings": np.array(["walk"] * 10),
        "bytes": np.array([b"walk"] * 10),
        "structured": np.zeros(10, dtype=[("x", "f4"), ("y", "f4")]),
        "objects": np.array([{}, {}], dtype=object),
        "a row": features[:1],
        "no rows": features[:0],
        "wrong width": features[:, :200],
        "nan": np.where(np.arange(263) == 7, np.nan, features),
        "huge": features * 1e300,
        "claims 10^12 rows": header,
        "truncated": None,
    }


def test_damaged_feature_files_are_refused(tmp_path: Path) -> None:
    features, _ = convert_file(EXAMPLES / "cmu" / "walk.bvh")
    for name, case in _npy_cases(features.astype(np.float64)).items():
        path = tmp_path / f"{name.replace(' ', '_')}.npy"
        if case is None:
            np.save(path, features)
            path.write_bytes(path.read_bytes()[:-1000])
        elif isinstance(case, bytes):
            path.write_bytes(case)
        else:
            np.save(path, case, allow_pickle=True)
        for read in (read_motion, read_export_input):
            _assert_refused_or_finite(read, path, True, f"{name} through {read.__name__}")


PROVENANCE = Provenance("m" * 64, "n" * 64, "minilm+minilm", 100)


def _cache(path: Path, length: int = 40) -> None:
    noise = np.random.default_rng(0).standard_normal((length, 263)).astype(np.float32)
    write_noise_cache(path, NoiseRecord(noise, length, "a person walks", PROVENANCE, source_hash="s" * 64), "test")


def _damage_cache(path: Path, name: str, value) -> None:
    with h5py.File(path, "a") as h5:
        if name == "noise":
            del h5["noise"]
            if isinstance(value, str) and value == "group":
                h5.create_group("noise")
            else:
                h5.create_dataset("noise", data=value)
        elif value is None:
            del h5.attrs[name]
        else:
            h5.attrs[name] = value


CACHE_DAMAGE = [
    (attribute, None)
    for attribute in (
        "schema_version",
        "length",
        "model_hash",
        "normaliser_hash",
        "text_encoder",
        "prompt",
        "steps",
        "guidance",
        "kind",
        "source_hash",
    )
] + [
    ("length", -5),
    ("length", 0),
    ("length", 57),
    ("length", 10**9),
    ("length", 40.5),
    ("length", "40"),
    ("kind", "bogus"),
    ("guidance", np.nan),
    ("guidance", "high"),
    ("steps", 100.7),
    ("steps", 0),
    ("steps", -1),
    ("noise", np.zeros(40, dtype=np.float32)),
    ("noise", np.array([b"x"] * 40)),
    ("noise", "group"),
    ("noise", np.zeros((0, 263), dtype=np.float32)),
    ("noise", np.zeros((1, 263), dtype=np.float32)),
    ("noise", np.full((40, 263), np.nan, dtype=np.float32)),
    ("noise", np.full((40, 263), np.inf, dtype=np.float32)),
]


@pytest.mark.parametrize(
    "name, value", CACHE_DAMAGE, ids=[f"{n}={v if np.ndim(v) == 0 else 'array'}" for n, v in CACHE_DAMAGE]
)
def test_damaged_noise_caches_are_refused(tmp_path: Path, name: str, value) -> None:
    path = tmp_path / "walk.h5"
    _cache(path)
    read_noise_cache(path, PROVENANCE, 263)  # intact, it reads
    _damage_cache(path, name, value)
    with pytest.raises(InputError, match="walk.h5"):
        read_noise_cache(path, PROVENANCE, 263)


@pytest.mark.parametrize(
    "line, problem",
    [
        ('{"follower": "a.npy", "out": "o.npy"}', "no leader"),
        ('{"leader": null, "follower": "a.npy", "out": "o.npy"}', "leader must be"),
        ('{"leader": 3, "follower": "a.npy", "out": "o.npy"}', "leader must be"),
        ('{"leader": "a.npy", "follower": [], "out": []}', "follower must be"),
        ('{"leader": "a.npy", "follower": "b.npy", "out": "o.h5"}', "must end in .npy"),
        ('{"leader": "a.npy", "follower": "b.npy", "out": "o.npy", "seed": "x"}', "seed must be"),
        ('{"leader": "a.npy", "follower": "b.npy", "out": "o.npy", "prompt": 5}', "prompt must be"),
        ('["a.npy", "b.npy"]', "JSON object"),
        ("not json", "not JSON"),
        ("", "holds no job"),
    ],
)
def test_malformed_manifests_are_refused(tmp_path: Path, line: str, problem: str) -> None:
    path = tmp_path / "jobs.jsonl"
    path.write_text(line + "\n")
    with pytest.raises(InputError, match=problem):
        read_manifest(path, 120, 0)


def _model_folder(folder: Path) -> None:
    config = DenoiserConfig(width=32, layers=2, heads=2, ff_size=64, token_dim=384, sentence_dim=384)
    save_own_model(
        folder,
        Denoiser(config),
        100,
        "cosine",
        Normaliser(np.zeros(263, np.float32), np.ones(263, np.float32)),
        TextEncoderSpec("minilm", "minilm"),
    )


def _set(description: dict, path: str, value) -> dict:
    *parents, leaf = path.split(".")
    node = description
    for key in parents:
        node = node[key]
    node[leaf] = value
    return description


MODEL_DAMAGE = [
    ("denoiser.heads", 0),
    ("denoiser.layers", 10000),
    ("denoiser.width", 10**9),
    ("diffusion.steps", 1e10),
    ("diffusion.steps", 10**9),
    ("diffusion.steps", 0),
    ("diffusion.schedule", "wobbly"),
    ("text_encoder.tokens", "gpt"),
    ("denoiser.dropout", 2.0),
    ("denoiser", [1, 2]),
    ("whole", [1, 2]),
    ("weights", "nan weights"),
    ("weights", "nan mean"),
    ("weights", "zero std"),
]


@pytest.mark.parametrize("where, value", MODEL_DAMAGE, ids=[f"{w}={v}" for w, v in MODEL_DAMAGE])
def test_damaged_model_folders_are_refused_quickly(tmp_path: Path, where: str, value) -> None:
    folder = tmp_path / "model"
    _model_folder(folder)
    load_model(folder)  # intact, it loads
    if where == "weights":
        weights = torch.load(folder / "weights.pt", weights_only=True)
        if value == "nan weights":
            next(iter(weights["state_dict"].values())).fill_(float("nan"))
        else:
            weights["mean" if value == "nan mean" else "std"][3] = float("nan") if value == "nan mean" else 0.0
        torch.save(weights, folder / "weights.pt")
    else:
        description = json.loads((folder / "model.json").read_text())
        description = value if where == "whole" else _set(description, where, value)
        (folder / "model.json").write_text(json.dumps(description))
    start = time.perf_counter()
    with pytest.raises(InputError, match="model"):
        load_model(folder)
    assert time.perf_counter() - start < SECONDS
