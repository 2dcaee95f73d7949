"""Reading BVH files: structure checks that fail fast, forward kinematics checked against bvhio's own."""

from __future__ import annotations

import gzip
import time

import bvhio
import numpy as np
import pytest

from momo_tools.errors import InputError
from momo_tools.io.bvh import read_bvh, world_positions


def test_every_zoo_file_parses(zoo):
    for path in sorted(zoo.glob("*.bvh")):
        bvh = read_bvh(path)
        assert bvh.frame_count == bvh.values.shape[0] > 0
        assert world_positions(bvh).shape == (bvh.frame_count, len(bvh.point_names), 3)


@pytest.mark.parametrize(
    "name, joints",
    [
        ("cmu_daz_02_01.bvh", ["lFoot", "rHand", "head"]),
        ("xia_angry_13_000.bvh", ["LeftToeBase", "RightHand", "Head"]),
        ("cmu_iclone_cc_002_01.bvh", ["CC_Base_L_Foot", "CC_Base_R_Hand"]),
    ],
)
def test_forward_kinematics_matches_bvhio(zoo, name, joints):
    path = zoo / name
    bvh = read_bvh(path)
    positions = world_positions(bvh)
    hierarchy = bvhio.readAsHierarchy(str(path))
    size = np.ptp(positions[..., 1])
    for frame in (0, bvh.frame_count // 2, bvh.frame_count - 1):
        hierarchy.loadPose(frame)
        for joint in joints:
            expected = np.array(hierarchy.filter(joint)[0].PositionWorld)
            assert np.abs(positions[frame, bvh.names.index(joint)] - expected).max() < 1e-5 * size


def test_gzip_reads_the_same(zoo, tmp_path):
    plain = zoo / "m21_walk.bvh"
    packed = tmp_path / "m21_walk.bvh.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    assert np.array_equal(world_positions(read_bvh(packed)), world_positions(read_bvh(plain)))


def _truncate(text: str, where: str) -> str:
    if where == "frames":  # declares more frames than it holds
        lines = text.splitlines()
        return "\n".join(lines[: len(lines) // 2]) + "\n"
    if where == "hierarchy":
        return text[: text.index("MOTION") // 2]
    if where == "line":  # the last frame cut mid-line
        return text[: len(text) - 40]
    raise AssertionError(where)


@pytest.mark.parametrize(
    "where, message",
    [("frames", "declares 162 frames"), ("hierarchy", "no MOTION"), ("line", "frame 162 holds [0-9]+ values")],
)
def test_truncated_files_fail_fast_naming_the_file(zoo, tmp_path, where, message):
    broken = tmp_path / f"broken_{where}.bvh"
    broken.write_text(_truncate((zoo / "m21_walk.bvh").read_text(), where))
    start = time.perf_counter()
    with pytest.raises(InputError, match=message) as error:
        read_bvh(broken)
    assert time.perf_counter() - start < 2.0
    assert str(broken) in str(error.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("hello\n", "not a BVH"),
        ("HIERARCHY\nROOT a\n{\nOFFSET 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n", "Offset"),
        (
            "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\n"
            "Frames: 2\nFrame Time: 0.1\n1\nx\n",
            "motion data",
        ),
        (
            "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: two\nFrame Time: 0.1\n",
            "frame count",
        ),
    ],
)
def test_malformed_files_fail_with_one_clear_message(tmp_path, text, message):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_bvh(path)


def test_frame_rate_snaps_to_whole_numbers(zoo):
    assert read_bvh(zoo / "xia_angry_13_000.bvh").fps == 120.0  # Frame Time: 0.008333
    assert read_bvh(zoo / "m21_walk.bvh").fps == 60.0  # 0.016667
