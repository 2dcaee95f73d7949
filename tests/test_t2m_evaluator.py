"""The T2M evaluator and its metrics against what the published evaluation computes on a random-weight checkpoint
in the published layout (../shared/reference/t2m_evaluator_tiny; tolerances from its README: embeddings atol 2e-5,
metrics rtol 1e-6, R-precision and index draws exact)."""

from __future__ import annotations

import json
import pickle
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from momo_tools.errors import InputError
from momo_tools.eval import t2m_metrics as metrics
from momo_tools.eval.t2m_evaluator import (
    caption_inputs,
    draw_item,
    load_evaluator,
    motion_input,
    published_order,
)
from momo_tools.io.word_vectors import load_word_vectors


@pytest.fixture(scope="module")
def reference(shared: Path) -> tuple[Path, dict, dict]:
    folder = shared / "reference" / "t2m_evaluator_tiny"
    return folder, json.loads((folder / "cases.json").read_text()), dict(np.load(folder / "cases.npz"))


def _captions(cases: dict, vectors):
    return zip(*[caption_inputs(case["line"].split("#")[1].split(" "), vectors) for case in cases["cases"]])


def test_caption_and_motion_inputs_are_the_published_ones(reference) -> None:
    folder, cases, arrays = reference
    words, pos, lengths = _captions(cases, load_word_vectors(folder))
    assert np.array_equal(np.stack(words), arrays["text_word_emb"])
    assert np.array_equal(np.stack(pos), arrays["text_pos_ohot"])
    assert list(lengths) == list(arrays["text_sent_len"])
    for index, case in enumerate(cases["cases"]):
        start, length = case["crop_start"], case["m_length"]
        crop = arrays[f"motion_raw_{index}"][start : start + length]
        assert np.array_equal(motion_input(crop, arrays["eval_mean"], arrays["eval_std"]), arrays["motion_norm"][index])


def test_crops_are_drawn_as_the_published_loader_draws_them(reference) -> None:
    _, cases, _ = reference
    numpy_rng, python_rng = np.random.RandomState(2030), random.Random(2030)
    for case in cases["cases"]:
        caption, start, length = draw_item([case["caption"]], case["raw_motion_len"], numpy_rng, python_rng)
        assert (caption, start, length) == (case["caption"], case["crop_start"], case["m_length"])


def test_the_returned_order_is_the_published_one(reference) -> None:
    _, _, arrays = reference
    order = published_order(arrays["text_sent_len"].tolist(), arrays["motion_m_length"].tolist())
    assert order.tolist() == arrays["returned_case_ids"].tolist()


def test_embeddings_match_the_published_evaluator(reference) -> None:
    folder, cases, arrays = reference
    evaluator = load_evaluator(folder)
    words, pos, lengths = _captions(cases, load_word_vectors(folder))
    text = evaluator.text_embeddings(torch.from_numpy(np.stack(words)), torch.from_numpy(np.stack(pos)), lengths)
    motion = evaluator.motion_embeddings(torch.from_numpy(arrays["motion_norm"]), arrays["motion_m_length"].tolist())
    assert np.abs(text.numpy() - arrays["text_emb_case_order"]).max() < 2e-5
    assert np.abs(motion.numpy() - arrays["motion_emb_case_order"]).max() < 2e-5
    long_captions = evaluator.text_embeddings(
        torch.from_numpy(np.stack(words)), torch.from_numpy(np.stack(pos)), [22] * len(lengths)
    )  # the transfer benchmark's caption length
    assert np.abs(long_captions.numpy() - arrays["text_emb_caplen22_case_order"]).max() < 2e-5
    generated = arrays["gen_motion_model_norm"] * arrays["model_std"] + arrays["model_mean"]
    converted = (generated - arrays["eval_mean"]) / arrays["eval_std"]  # padding included, as published
    assert np.array_equal(converted, arrays["gen_motion_eval_norm"])


def test_metrics_are_the_published_numbers(reference) -> None:
    _, cases, arrays = reference
    batch0 = metrics.matching(arrays["match_text_emb"][0], arrays["match_motion_emb"][0])
    both = metrics.matching(arrays["match_text_emb"].reshape(64, -1), arrays["match_motion_emb"].reshape(64, -1))
    for result, expected in ((batch0, cases["matching"]["batch0_only"]), (both, cases["matching"]["both_batches"])):
        assert result.score == pytest.approx(expected["matching_score"], rel=1e-6)
        assert list(result.r_precision) == expected["R_precision_top123"]
    assert np.allclose(
        metrics.distance_matrix(arrays["match_text_emb"][1], arrays["match_motion_emb"][1]),
        arrays["match_dist_mat_1"],
        rtol=1e-6,
    )
    assert metrics.fid(arrays["fid_set_a"], arrays["fid_set_b"]) == pytest.approx(cases["fid"]["fid_a_vs_b"], rel=1e-6)
    assert metrics.fid(arrays["fid_set_c"], arrays["fid_set_d"]) == pytest.approx(
        cases["fid"]["full_rank_case"]["fid_c_vs_d"], rel=1e-6
    )
    for name, key in (("a", "fid_set_a"), ("b", "fid_set_b")):
        draw = cases["diversity"][name]
        rng = np.random.RandomState(draw["np_random_seed"])
        assert (
            list(np.random.RandomState(draw["np_random_seed"]).choice(len(arrays[key]), 10, replace=False))
            == draw["first_indices"]
        )
        assert metrics.diversity(arrays[key], 10, rng) == pytest.approx(draw["diversity"], rel=1e-6)
    assert metrics.multimodality(arrays["mm_activations"], 10, np.random.RandomState(2033)) == pytest.approx(
        cases["multimodality"]["multimodality"], rel=1e-6
    )
    negative = metrics.matching_against_ground_truth(
        arrays["neg_gen_text_emb"], arrays["neg_gen_motion_emb"], arrays["neg_gt_motion_emb"]
    )
    assert negative.score == pytest.approx(cases["negative_samples"]["matching_score"], rel=1e-6)
    assert list(negative.r_precision) == cases["negative_samples"]["R_precision_top123"]


def test_word_lists_are_read_without_running_a_pickle(reference, tmp_path: Path) -> None:
    folder, _, _ = reference
    (tmp_path / "our_vab_data.npy").write_bytes((folder / "our_vab_data.npy").read_bytes())
    (tmp_path / "our_vab_idx.pkl").write_bytes((folder / "our_vab_idx.pkl").read_bytes())
    from_pickle = load_word_vectors(tmp_path)
    assert from_pickle.rows == load_word_vectors(folder).rows  # the .json copy and the plain pickle agree
    marker = tmp_path / "payload-ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    (tmp_path / "our_vab_idx.pkl").write_bytes(pickle.dumps({"sos": Payload()}))
    with pytest.raises(InputError, match="our_vab_idx.pkl: not a plain pickled word list"):
        load_word_vectors(tmp_path)
    assert not marker.exists()
