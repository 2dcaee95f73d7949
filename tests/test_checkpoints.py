"""Checkpoint layouts: published flat dicts and their args.json, EMA dicts, momo's own folders, and bad files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from momo_tools.errors import InputError
from momo_tools.model.checkpoint import load_model, save_own_model
from momo_tools.model.config import DenoiserConfig
from momo_tools.model.denoiser import Denoiser
from momo_tools.model.motion_model import TextEncoderSpec, humanml3d_normaliser
from momo_tools.model.schedule import make_schedule
from momo_tools.model.text_features import TextFeatures


@pytest.fixture()
def published(small_published: Path, tmp_path: Path) -> Path:
    """A writable copy of a small checkpoint folder in the published MoMo layout."""
    folder = tmp_path / "momo_small"
    folder.mkdir()
    for name in ("model000000000.pt", "args.json"):
        shutil.copy(small_published / name, folder / name)
    return folder / "model000000000.pt"


def random_input(model, batch: int = 2, frames: int = 12):
    generator = torch.Generator().manual_seed(0)
    config = model.denoiser.config
    x = torch.randn(batch, frames, config.n_features, generator=generator)
    tokens = torch.randn(batch, 5, config.token_dim, generator=generator) if config.token_dim else None
    mask = torch.ones(batch, 5, dtype=torch.bool) if config.token_dim else None
    sentence = torch.randn(batch, config.sentence_dim, generator=generator) if config.sentence_dim else None
    return x, torch.full((batch,), 7), TextFeatures(tokens, mask, sentence), torch.ones(batch, frames, dtype=torch.bool)


def test_ema_dict_loads_its_averaged_weights(published: Path) -> None:
    state = torch.load(published, weights_only=True)
    shifted = {k: v + 1.0 if k == "output_process.poseFinal.bias" else v for k, v in state.items()}
    torch.save({"model": state, "model_avg": shifted}, published)
    ema, raw = load_model(published), load_model(published, use_ema=False)
    assert torch.equal(ema.denoiser.output_proj.bias, state["output_process.poseFinal.bias"] + 1.0)
    assert torch.equal(raw.denoiser.output_proj.bias, state["output_process.poseFinal.bias"])


def test_unknown_keys_are_refused_by_name(published: Path) -> None:
    state = torch.load(published, weights_only=True)
    state["seqTransDecoder.layers.0.extra_gate.weight"] = torch.zeros(3)
    torch.save(state, published)
    with pytest.raises(InputError, match="unknown checkpoint keys: seqTransDecoder.layers.0.extra_gate.weight"):
        load_model(published)


def test_missing_weights_are_refused(published: Path) -> None:
    state = torch.load(published, weights_only=True)
    del state["seqTransDecoder.layers.3.norm3.bias"]
    torch.save(state, published)
    with pytest.raises(InputError, match="missing layers.3.norm3.bias"):
        load_model(published)


def test_frozen_encoder_copies_and_positions_are_ignored(published: Path) -> None:
    state = torch.load(published, weights_only=True)
    state["bert_model.text_model.embeddings.word_embeddings.weight"] = torch.zeros(4, 4)
    del state["sequence_pos_encoder.pe"]
    torch.save(state, published)
    assert load_model(published).denoiser.config.layers == 4


def test_args_json_is_required_and_must_parse(published: Path) -> None:
    (published.parent / "args.json").write_text("{not json")
    with pytest.raises(InputError, match="args.json: not valid JSON"):
        load_model(published)
    (published.parent / "args.json").unlink()
    with pytest.raises(InputError, match="no args.json beside the checkpoint"):
        load_model(published)


def test_a_file_that_is_not_a_checkpoint_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "model.pt"
    bad.write_text("hello")
    (tmp_path / "args.json").write_text("{}")
    with pytest.raises(InputError, match="model.pt: not a readable torch checkpoint"):
        load_model(bad)


def test_legacy_boolean_emb_trans_dec_maps_as_published(published: Path) -> None:
    args_path = published.parent / "args.json"
    args = json.loads(args_path.read_text())
    args["emb_trans_dec"] = True
    args_path.write_text(json.dumps(args))
    config = load_model(published).denoiser.config
    assert (config.leading, config.memory) == ("tcond", "tcond")
    assert config.mask_frames is False, "a boolean mode means an MDM checkpoint, which follows mask_frames (off)"
    args["emb_trans_dec"] = False
    args_path.write_text(json.dumps(args))
    with pytest.raises(InputError, match="weights do not fit the model: unexpected sentence_proj"):
        load_model(published)  # cls_none has no use for the CLIP projection this checkpoint carries


def test_own_format_round_trip_keeps_outputs_and_hash(tmp_path: Path) -> None:
    config = DenoiserConfig(width=32, layers=2, ff_size=64, token_dim=384, sentence_dim=384)
    denoiser = Denoiser(config).eval()
    normaliser = humanml3d_normaliser()
    save_own_model(tmp_path / "m", denoiser, 100, "cosine", normaliser, TextEncoderSpec("minilm", "minilm"))
    loaded = load_model(tmp_path / "m")
    inputs = random_input(loaded)
    with torch.no_grad():
        assert torch.equal(loaded.denoiser(*inputs), denoiser(*inputs))
    assert loaded.text_encoder == TextEncoderSpec("minilm", "minilm")
    assert loaded.content_hash == load_model(tmp_path / "m").content_hash
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"], "no temporary folder left behind"
    with torch.no_grad():
        denoiser.output_proj.bias += 1
    save_own_model(tmp_path / "m", denoiser, 100, "cosine", normaliser, TextEncoderSpec("minilm", "minilm"))
    assert load_model(tmp_path / "m").content_hash != loaded.content_hash


def test_a_v_prediction_model_round_trips_with_its_schedule(tmp_path: Path) -> None:
    schedule = make_schedule("cosine", 100)
    config = DenoiserConfig(width=32, layers=2, ff_size=64, token_dim=384, sentence_dim=384, prediction="v")
    denoiser = Denoiser(config, schedule.alphas_cumprod).eval()
    save_own_model(tmp_path / "m", denoiser, 100, "cosine", humanml3d_normaliser(), TextEncoderSpec("minilm", "minilm"))
    loaded = load_model(tmp_path / "m")
    assert loaded.denoiser.config.prediction == "v"
    inputs = random_input(loaded)
    with torch.no_grad():
        assert torch.equal(loaded.denoiser(*inputs), denoiser(*inputs))
    with pytest.raises(ValueError, match="needs the noise schedule"):
        Denoiser(config)


def test_own_format_with_a_bad_description_is_named(tmp_path: Path) -> None:
    folder = tmp_path / "m"
    save_own_model(
        folder,
        Denoiser(DenoiserConfig(width=32, layers=1, ff_size=64)),
        100,
        "cosine",
        humanml3d_normaliser(),
        TextEncoderSpec("distilbert", "clip"),
    )
    description = json.loads((folder / "model.json").read_text())
    description["denoiser"]["arch"] = "gru"
    (folder / "model.json").write_text(json.dumps(description))
    with pytest.raises(InputError, match="model.json: bad model description"):
        load_model(folder)
