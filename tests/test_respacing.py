"""--sampling-steps: DDIM on N of a model's trained steps (a respaced schedule), the network seeing the trained
timesteps and the mixing window kept in them; caches and outputs record the steps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.diffusion.ddim import ddim_invert, ddim_sample
from momo_tools.io.noise_cache import read_noise_cache
from momo_tools.model.schedule import cosine_schedule

WALK = "a person walks forward slowly"
CHICKEN = "a person walks like a chicken flapping arms"


def test_a_respaced_schedule_keeps_both_ends_and_the_trained_levels() -> None:
    trained = cosine_schedule(100)
    assert trained.respaced(100) is trained and trained.trained_step_count == 100
    fewer = trained.respaced(25)
    assert fewer.step_count == 25 and fewer.trained_step_count == 100
    assert fewer.timesteps[0] == 0 and fewer.timesteps[-1] == 99 and np.all(np.diff(fewer.timesteps) > 0)
    assert np.array_equal(fewer.alphas_cumprod, trained.alphas_cumprod[list(fewer.timesteps)])
    for bad in (1, 101, 2.5, True):
        with pytest.raises(ValueError):
            trained.respaced(bad)


def test_the_network_sees_trained_timesteps_and_a_perfect_predictor_is_exact() -> None:
    """DDIM with the true x0 lands on x0 from any noise and inverts to noise that samples back to x0; the predictor
    is asked at the trained timesteps, noisiest first when sampling."""
    schedule = cosine_schedule(100).respaced(10)
    x0 = torch.linspace(-1, 1, 24).reshape(1, 4, 6)
    seen: list[int] = []

    def predict(x: torch.Tensor, t: int) -> torch.Tensor:
        seen.append(t)
        return x0

    noise = ddim_invert(predict, x0, schedule)
    assert seen == list(schedule.timesteps)
    seen.clear()
    back = ddim_sample(predict, noise, schedule)
    assert seen == list(reversed(schedule.timesteps)) and torch.allclose(back, x0, atol=1e-6)


@pytest.fixture()
def work(tmp_path: Path, humanml3d_ref: Path, monkeypatch) -> Path:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "walk.npy", features[8:48])
    (tmp_path / "walk.txt").write_text(WALK + "\n")
    np.save(tmp_path / "chicken.npy", features[118:154])
    (tmp_path / "chicken.txt").write_text(CHICKEN + "\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_transfer_on_fewer_steps_records_them_and_keeps_its_own_cache(small_published: Path, work: Path) -> None:
    model = [
        "--model",
        str(small_published / "model000000000.pt"),
        "--text-features",
        str(small_published / "features.npz"),
        "--device",
        "cpu",
        "--cache",
        "cache",
    ]
    outputs = {}
    for steps in ("100", "25"):
        result = CliRunner().invoke(
            app,
            [
                "transfer",
                "--leader",
                "walk.npy",
                "--follower",
                "chicken.npy",
                "-o",
                f"out{steps}.npy",
                "--sampling-steps",
                steps,
                *model,
            ],
        )
        assert result.exit_code == 0, result.output
        assert f"inverting 2 motion(s), {steps} steps" in result.stderr
        sidecar = json.loads((work / f"out{steps}.json").read_text())
        assert sidecar["model"]["sampling_steps"] == int(steps)
        assert sidecar["window"]["steps"] == list(range(10, 91)), "the window stays in trained timesteps"
        outputs[steps] = np.load(work / f"out{steps}.npy")
        assert np.isfinite(outputs[steps]).all()
    caches = sorted((work / "cache").glob("*.h5"))
    assert sorted(read_noise_cache(path).provenance.steps for path in caches) == [25, 25, 100, 100]
    assert not np.allclose(outputs["25"][:, 4:], outputs["100"][:, 4:], atol=1e-4)
    refused = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            "walk.npy",
            "--follower",
            "chicken.npy",
            "-o",
            "x.npy",
            "--sampling-steps",
            "1",
            *model,
        ],
    )
    assert refused.exit_code == 1 and "--sampling-steps 1" in refused.stderr and not (work / "x.npy").exists()
