"""Shared fixtures. Everything the tests need lives in tests/data/ (small copies, with their licences); only the
large corpora and the published implementations' reference numerics come from ../shared, and the tests that need
them skip when it is absent, summed up in one line at the end of the run."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"
SHARED = REPO.parent / "shared"
NO_SHARED = "../shared (large corpora, reference numerics of the published code) is not beside the checkout"


@pytest.fixture(scope="session")
def shared() -> Path:
    if not (SHARED / "reference").is_dir():
        pytest.skip(NO_SHARED)
    return SHARED


def _unpacked(folder: Path, into: Path) -> Path:
    """The `.bvh.gz` fixtures of `folder` as plain `.bvh` files in `into` (tests also read them as text)."""
    into.mkdir(parents=True, exist_ok=True)
    for packed in sorted(folder.glob("*.bvh.gz")):
        (into / packed.name[: -len(".gz")]).write_bytes(gzip.decompress(packed.read_bytes()))
    return into


@pytest.fixture(scope="session")
def humanml3d_ref() -> Path:
    return DATA / "humanml3d"


@pytest.fixture(scope="session")
def zoo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """12 BVH files of the zoo's 7 skeleton variants (tests/data/zoo)."""
    return _unpacked(DATA / "zoo", tmp_path_factory.mktemp("zoo"))


@pytest.fixture(scope="session")
def bandai_cases_bvh(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The three Bandai dataset-1 clips behind humanml3d/bandai_cases (tests/data/bandai)."""
    return _unpacked(DATA / "bandai", tmp_path_factory.mktemp("bandai"))


@pytest.fixture(scope="session")
def zoo_corpus(shared: Path) -> Path:
    return shared / "data" / "bvh-zoo"


@pytest.fixture(scope="session")
def bandai1(shared: Path) -> Path:
    return shared / "data" / "bandai-namco" / "dataset-1"


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    skipped = terminalreporter.stats.get("skipped", [])
    without_shared = [r for r in skipped if NO_SHARED in str(r.longrepr)]
    if without_shared:
        terminalreporter.write_line(f"{len(without_shared)} test(s) skipped: {NO_SHARED} (CI has it)")


PROMPTS = ("a person walks forward slowly", "a person walks like a chicken flapping arms", "a person jumps up and down")
_PUBLISHED_NAMES = {
    "input_proj": "input_process.poseEmbedding",
    "output_proj": "output_process.poseFinal",
    "time_mlp.0": "embed_timestep.time_embed.0",
    "time_mlp.2": "embed_timestep.time_embed.2",
    "token_proj": "embed_text",
    "sentence_proj": "embed_text_clip",
}
_PUBLISHED_LAYER_PARTS = {
    "cross_attn": "multihead_attn",
    "feed_forward.linear1": "linear1",
    "feed_forward.linear2": "linear2",
}


@pytest.fixture(scope="session")
def small_published(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small MoMo checkpoint in the published layout (`model000000000.pt` + `args.json`, seeded random weights,
    DistilBERT tokens + CLIP sentence as published) and `features.npz`, fixed text features for PROMPTS."""
    import json

    import numpy as np
    import torch

    from momo_tools.model.config import DenoiserConfig
    from momo_tools.model.denoiser import Denoiser

    folder = tmp_path_factory.mktemp("small_published")
    torch.manual_seed(0)
    width, positions = 64, 1000
    denoiser = Denoiser(
        DenoiserConfig(
            width=width, layers=4, heads=4, ff_size=128, token_dim=768, sentence_dim=512, max_positions=positions
        )
    )
    state = {}
    for key, value in denoiser.state_dict().items():
        module, _, leaf = key.rpartition(".")
        if module in _PUBLISHED_NAMES:
            state[f"{_PUBLISHED_NAMES[module]}.{leaf}"] = value
        else:
            _, index, part = module.split(".", 2)
            for ours, theirs in _PUBLISHED_LAYER_PARTS.items():
                if part == ours or part.startswith(ours + "."):
                    part = theirs + part[len(ours) :]
            state[f"seqTransDecoder.layers.{index}.{part}.{leaf}"] = value
    state["sequence_pos_encoder.pe"] = torch.zeros(positions, 1, width)
    torch.save(state, folder / "model000000000.pt")
    (folder / "args.json").write_text(
        json.dumps(
            {
                "arch": "trans_dec",
                "emb_trans_dec": "cls_tcond_cross_cond",
                "text_encoder_type": "bert",
                "diffusion_steps": 100,
                "noise_schedule": "cosine",
                "cond_mask_prob": 0.1,
                "latent_dim": width,
                "layers": 4,
                "dataset": "humanml",
            }
        )
    )
    rng = np.random.default_rng(0)
    np.savez(
        folder / "features.npz",
        **{
            key: value
            for prompt in PROMPTS
            for key, value in (
                (f"text/{prompt}/bert_tokens", rng.standard_normal((len(prompt.split()) + 2, 768)).astype(np.float32)),
                (f"text/{prompt}/clip_sentence", rng.standard_normal(512).astype(np.float32)),
            )
        },
    )
    return folder


@pytest.fixture()
def steering_clips(tmp_path: Path, humanml3d_ref: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Three captioned motions cut from HumanML3D 012314 (a walk, a chicken walk, a jump), a private noise cache,
    and the folder to work in."""
    from tests.test_model_commands import CHICKEN, JUMP, WALK

    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    for name, frames, caption in (
        ("walk", slice(8, 48), WALK),
        ("chicken", slice(118, 154), CHICKEN),
        ("jump", slice(60, 100), JUMP),
    ):
        np.save(tmp_path / f"{name}.npy", features[frames])
        (tmp_path / f"{name}.txt").write_text(caption + "\n")
    monkeypatch.setenv("MOMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    return tmp_path
