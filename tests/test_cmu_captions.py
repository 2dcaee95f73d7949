"""Captions for the CMU clips of cmu-extra, from the descriptions in its real MANIFEST.tsv."""

from pathlib import Path

import numpy as np
import pytest

from momo_tools.train.cmu_captions import captions_for_description, read_descriptions, write_captions

MANIFEST = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu-extra" / "MANIFEST.tsv"


@pytest.mark.parametrize(
    ("description", "first", "gerund"),
    [
        ("walk", "a person walks", "a person walking"),
        ("run/jog", "a person runs", "a person running"),
        ("forward jump", "a person jumps forward", "a person jumping forward"),
        (
            "jump up to grab, reach for, tiptoe",
            "a person jumps up to grab, reaches for and tiptoes",
            "a person jumping up to grab, reaching for and tiptoeing",
        ),
        ("wash self", "a person washes themself", "a person washing themself"),
        (
            "basketball - forward dribble, 90-degree left turns",
            "a person plays basketball: forward dribble and 90-degree left turns",
            "a person playing basketball: forward dribble and 90-degree left turns",
        ),
        (
            "playground - forward jumps, turn around",
            "a person jumps forward and turns around on a playground",
            "a person jumping forward and turning around on a playground",
        ),
        ("salsa dance", "a person dances salsa", "a person dancing salsa"),
    ],
)
def test_descriptions_read_as_sentences(description: str, first: str, gerund: str) -> None:
    captions = captions_for_description(description)
    assert captions[0] == first and captions[2] == gerund and len(set(captions)) == 3


@pytest.mark.skipif(not MANIFEST.exists(), reason="needs ../shared/data/cmu-extra")
def test_every_clip_of_the_manifest_gets_captions_and_its_mirror_swaps_sides(tmp_path: Path) -> None:
    descriptions = read_descriptions(MANIFEST)
    assert len(descriptions) == 109 and descriptions["cmu_02_01"] == "walk"
    turning = next(name for name, text in descriptions.items() if "left turns" in text)
    (tmp_path / "new_joint_vecs").mkdir()
    for name in ("cmu_02_01", turning, "M" + turning, "dataset-2_walk_normal_001"):
        np.save(tmp_path / "new_joint_vecs" / f"{name}.npy", np.zeros((2, 263), np.float32))
    assert write_captions(tmp_path, MANIFEST) == 3
    assert (tmp_path / "texts" / "cmu_02_01.txt").read_text().splitlines()[0] == "a person walks"
    assert "left turns" in (tmp_path / "texts" / f"{turning}.txt").read_text()
    assert "right turns" in (tmp_path / "texts" / f"M{turning}.txt").read_text()
    assert not (tmp_path / "texts" / "dataset-2_walk_normal_001.txt").exists()
