"""`momo info`: motion files, features, noise caches, models and sidecars described from the repository's examples."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rigs import read_rig, without, write_rig

from momo_tools.io.motion_in import convert_file
from momo_tools.io.noise_cache import NoiseRecord, Provenance, write_noise_cache
from momo_tools.model.checkpoint import load_model
from momo_tools.pipeline.info import describe

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def momo(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "momo_tools.cli.main", *map(str, args)], capture_output=True, text=True, timeout=300
    )


def test_a_bvh_says_what_convert_would_make_of_it(tmp_path: Path) -> None:
    walk = describe(EXAMPLES / "cmu" / "walk.bvh")
    assert (walk["joints"], walk["frames"], walk["fps"]) == (43, 344, 120.0)
    assert walk["rig"].startswith("matched by names and hierarchy") and walk["joint_map"]["left_hip"] == "lThigh"
    assert walk["converts"] and walk["feature_rows"] == len(convert_file(EXAMPLES / "cmu" / "walk.bvh")[0])
    assert any("units: cm" in note for note in walk["convert"]) and any("dropped 5" in n for n in walk["convert"])
    rig = read_rig(EXAMPLES / "cmu" / "walk.bvh")
    for joint in ("lHand", "lForeArm", "lShldr", "lCollar"):
        rig = without(rig, joint)
    odd = describe(write_rig(rig, tmp_path / "odd.bvh"))
    assert odd["rig"] is None and not odd["converts"] and "cannot find two arms of one length" in odd["problem"]


def test_features_joints_and_sidecars(tmp_path: Path) -> None:
    run = momo("convert", EXAMPLES / "cmu" / "run.bvh", "-o", tmp_path / "run.npy")
    assert run.returncode == 0
    features = describe(tmp_path / "run.npy")
    assert features["kind"] == "features" and features["rows"] == len(np.load(tmp_path / "run.npy"))
    assert features["contacts_binary"] and features["contacts_plausible"]
    predicted = np.load(tmp_path / "run.npy")  # contacts as a model gives them: near 0 and 1, not on them
    predicted[:, 259:263] += np.random.default_rng(1).uniform(-0.2, 0.2, predicted[:, 259:263].shape)
    np.save(tmp_path / "predicted.npy", predicted)
    described = describe(tmp_path / "predicted.npy")
    assert not described["contacts_binary"] and described["contacts_plausible"]
    assert described["contacts"].startswith("predicted by the model")
    np.save(tmp_path / "noise.npy", np.random.default_rng(0).standard_normal((30, 263)))
    assert describe(tmp_path / "noise.npy")["contacts_plausible"] is False
    assert describe(tmp_path / "noise.npy")["contacts"].startswith("not contact labels")
    np.save(tmp_path / "joints.npy", np.zeros((11, 22, 3)))
    assert describe(tmp_path / "joints.npy") | {"path": ""} == {
        "kind": "joints",
        "path": "",
        "frames": 11,
        "seconds_at_20_fps": 0.5,
        "finite": True,
    }
    provenance = describe(tmp_path / "run.json")
    assert provenance["kind"] == "convert provenance" and provenance["outputs"] == ["run.npy", "run.txt"]


@pytest.mark.slow
def test_a_noise_cache_says_whether_it_fits_the_model(small_published: Path, tmp_path: Path) -> None:
    model = load_model(small_published / "model000000000.pt")
    fits = Provenance(model.content_hash, model.normaliser.content_hash, "distilbert+clip", model.schedule.step_count)
    for name, provenance in (("fits.h5", fits), ("other.h5", Provenance("x" * 64, "y" * 64, "minilm", 100))):
        write_noise_cache(
            tmp_path / name,
            NoiseRecord(np.zeros((20, 263), np.float32), 20, "a person walks", provenance, kind="generated"),
            "test",
        )
    assert describe(tmp_path / "fits.h5", model=model)["matches_model"] is True
    other = describe(tmp_path / "other.h5", model=model)
    assert other["matches_model"] is False and other["prompt"] == "a person walks" and other["length"] == 20
    run = momo("info", tmp_path / "other.h5", "--json", "--model", small_published / "model000000000.pt")
    assert run.returncode == 0 and json.loads(run.stdout)[0]["matches_model"] is False


@pytest.mark.slow
def test_a_model_and_bad_files(small_published: Path, tmp_path: Path) -> None:
    model = describe(small_published / "model000000000.pt")
    assert (model["architecture"], model["layers"], model["width"], model["diffusion_steps"]) == ("decoder", 4, 64, 100)
    assert model["text_encoder"] == {"tokens": "distilbert", "sentence": "clip"} and len(model["content_hash"]) == 64
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    run = momo("info", tmp_path / "junk.h5", "--model", small_published / "model000000000.pt")
    assert run.returncode == 1 and run.stderr.count("\n") == 1 and "junk.h5" in run.stderr


def test_cache_list_and_clean(tmp_path: Path) -> None:
    import os

    cache = tmp_path / "cache"
    provenance = Provenance("m" * 64, "n" * 64, "minilm", 100)
    for name in ("old", "new"):
        write_noise_cache(
            cache / f"{name}.h5", NoiseRecord(np.zeros((20, 263), np.float32), 20, f"a {name} walk", provenance), "test"
        )
    os.utime(cache / "old.h5", (1_000_000, 1_000_000))
    (cache / "damaged.h5").write_bytes(b"junk")
    listed = momo("cache", "list", "--cache", cache)
    assert listed.returncode == 0 and "a new walk" in listed.stdout and "damaged" in listed.stdout
    assert "3 entries" in listed.stderr
    damaged = momo("cache", "clean", "--damaged", "--cache", cache)
    assert damaged.stdout.split() == [str(cache / "damaged.h5")]
    old = momo("cache", "clean", "--older-than", "30", "--cache", cache)
    assert old.stdout.split() == [str(cache / "old.h5")] and (cache / "new.h5").exists()
    assert momo("cache", "clean", "--cache", cache).stdout.split() == [str(cache / "new.h5")]
    assert not list(cache.iterdir())
