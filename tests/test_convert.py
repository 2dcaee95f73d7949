"""`momo convert` end to end: reference features from BVH, plausibility on every corpus file, the command."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rigs import read_rig, without, write_rig

from momo_tools.cli.common import describe
from momo_tools.errors import InputError
from momo_tools.io.bvh import read_bvh
from momo_tools.io.motion_in import LoadOptions, convert_file, load_motion
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.rotations import qrot, yaw_quat


def test_bandai_bvh_reproduces_the_reference_features(humanml3d_ref, bandai_cases_bvh):
    cases = json.loads((humanml3d_ref / "bandai_cases" / "cases.json").read_text())
    for name, case in cases.items():
        features, notes = convert_file(bandai_cases_bvh / case["source"])
        reference = np.load(humanml3d_ref / "bandai_cases" / f"{name}.vecs.npy")
        assert features.shape == reference.shape == (case["frames_out"], 263)
        assert np.abs(features - reference).max() < 1e-3
        assert np.array_equal(features[:, 259:], reference[:, 259:])
        assert "matched by names and hierarchy" in notes[0] and any("cm" in n for n in notes)


def _plausible(path, features, kept_frames, fps):
    assert np.all(np.isfinite(features)), path
    assert abs(len(features) - (kept_frames - 1) / fps * 20) <= 1, path
    joints = recover_from_ric(features)
    # facing +Z at frame 0: hips and shoulders point across -X (the body's left is +X)
    across = (joints[0, 2] - joints[0, 1]) + (joints[0, 17] - joints[0, 16])
    assert across[0] < 0 and abs(across[2]) < 0.2 * abs(across[0]), path
    lowest_foot = joints[:, [7, 8, 10, 11], 1].min(axis=1)
    assert abs(lowest_foot.min()) < 0.02, path  # on the floor
    starts = list(range(0, max(len(lowest_foot) - 20, 0) + 1, 20)) + [max(len(lowest_foot) - 20, 0)]
    for start in starts:  # ... in every second of the clip: no glitch frame set the floor
        assert lowest_foot[start : start + 20].min() < 0.05, (path, start)


def _corpus(zoo, bandai1):
    files = sorted(zoo.glob("*.bvh")) + sorted(bandai1.glob("*.bvh"))
    return [f for f in files if "first6frames" not in f.name]


@pytest.mark.slow
def test_every_corpus_file_converts_to_plausible_motion(zoo_corpus, bandai1):
    files = _corpus(zoo_corpus, bandai1)
    assert len(files) >= 26 + 174
    for path in files:
        motion = load_motion(path)
        dropped = sum(int(n.split()[1]) for n in motion.notes if n.startswith("dropped"))
        features, _ = convert_file(path)
        fps = read_bvh(path).fps
        _plausible(path, features, read_bvh(path).frame_count - dropped, fps)


def test_leading_reference_pose_and_jump_are_dropped(zoo):
    for name, least in (("cmu_daz_02_01.bvh", 1), ("cmu_daz_07_12.bvh", 2)):
        notes = load_motion(zoo / name).notes
        dropped = [int(n.split()[1]) for n in notes if n.startswith("dropped")]
        assert dropped and least <= dropped[0] <= 12, (name, notes)
    assert not any(n.startswith("dropped") for n in load_motion(zoo / "m21_walk.bvh").notes)


def test_too_short_clip_fails_clearly(zoo):
    with pytest.raises(InputError, match="too short.*at least 3 frames at 20 fps"):
        convert_file(zoo / "cmu_mb_45_01_first6frames.bvh")


def test_fps_override_resamples_by_the_true_rate(zoo):
    path = zoo / "cmu_daz_16_01.bvh"  # captured at 120 fps, the header says 30
    header, true = load_motion(path), load_motion(path, LoadOptions(fps=120))
    assert abs(len(header.joints) - 4 * (len(true.joints) - 1) - 1) <= 4
    assert len(true.joints) == int((322 - 1) / 120 * 20) + 1


def test_units_are_detected_and_scale_overrides(zoo):
    assert "units: cmu" in " ".join(load_motion(zoo / "cmu_max_131_03.bvh").notes)
    assert "units: m " in " ".join(load_motion(zoo / "cmu_max_scaled_m_131_03.bvh").notes)
    assert "units: cm" in " ".join(load_motion(zoo / "m21_walk.bvh").notes)
    detected = load_motion(zoo / "m21_walk.bvh").joints
    given = load_motion(zoo / "m21_walk.bvh", LoadOptions(scale=0.02)).joints
    assert np.allclose(given, 2 * detected)


def test_units_and_axes_change_positions_not_features(zoo, tmp_path):
    path = zoo / "m21_walk.bvh"
    reference, _ = convert_file(path)
    bvh_joints = load_motion(path).joints
    # the same motion as joints in mm, turned about the vertical, moved on the floor, and Z up
    moved = qrot(yaw_quat(np.array(1.1)), bvh_joints) + [5.0, 0.0, -2.0]
    z_up = np.stack([moved[..., 0], -moved[..., 2], moved[..., 1]], axis=-1) * 1000
    np.save(tmp_path / "walk.npy", z_up)
    features, _ = convert_file(tmp_path / "walk.npy", LoadOptions(up="z", scale=0.001))
    assert np.abs(features - reference).max() < 1e-3
    detected, notes = convert_file(tmp_path / "walk.npy", LoadOptions(up="auto", scale=0.001))
    assert np.abs(detected - reference).max() < 1e-3 and "up axis: z (detected)" in notes


def test_trim_selects_source_frames(zoo):
    motion = load_motion(zoo / "m21_walk.bvh", LoadOptions(trim=(30, 90)))
    assert len(motion.joints) == int(59 / 60 * 20) + 1


HAND_WRITTEN_MAPS = Path(__file__).parent / "data" / "joint_maps"
# The zoo's rigs and the maps written for them by hand (from before the matcher): it must find the same joints.
ZOO_RIGS = {
    "cmu_daz_02_01": "cmu-daz",
    "cmu_daz_16_01": "cmu-asf",
    "cmu_iclone_cc_002_01": "iclone-cc",
    "cmu_max_131_03": "cmu-max",
    "cmu_max_scaled_m_131_03": "cmu-max",
    "cmu_mb_45_01_first6frames": "cmu-mb",
    "m21_walk": "cmu-mb",
    "xia_angry_13_000": "cmu-mb",
}


@pytest.mark.parametrize("clip", sorted(ZOO_RIGS))
def test_the_matcher_finds_the_joints_a_hand_written_map_names(zoo, clip):
    from momo_tools.io.bvh import bvh_rig, read_bvh
    from momo_tools.motion.joint_map import load_joint_map, normalize_name
    from momo_tools.motion.rig_match import match_rig

    bvh = read_bvh(zoo / f"{clip}.bvh")
    by_hand = load_joint_map(HAND_WRITTEN_MAPS / f"{ZOO_RIGS[clip]}.json")
    matched = match_rig(bvh_rig(bvh), bvh.path)

    def spelled(target):
        return (
            None if target is None else [normalize_name(t) for t in ([target] if isinstance(target, str) else target)]
        )

    assert {k: spelled(v) for k, v in matched.joints.items()} == {k: spelled(v) for k, v in by_hand.joints.items()}


def test_bandai_rigs_match_as_their_hand_written_map(bandai_cases_bvh):
    from momo_tools.motion.joint_map import load_joint_map

    by_hand = LoadOptions(joint_map=HAND_WRITTEN_MAPS / "bandai-namco.json")
    for path in sorted(bandai_cases_bvh.glob("*.bvh")):
        assert np.array_equal(load_motion(path).joints, load_motion(path, by_hand).joints)
    assert load_joint_map(by_hand.joint_map).name == "bandai-namco"


def test_user_joint_map_and_interpolated_joints(zoo, tmp_path):
    """A map that leaves spine2 and the collars out gets them interpolated along their chains."""
    joints = json.loads((HAND_WRITTEN_MAPS / "cmu-mb.json").read_text())["joints"]
    joints["spine2"] = None
    user_map = tmp_path / "map.json"
    user_map.write_text(json.dumps({"name": "mine", "joints": joints}))
    mine = load_motion(zoo / "xia_angry_13_000.bvh", LoadOptions(joint_map=user_map))
    matched = load_motion(zoo / "xia_angry_13_000.bvh")
    assert "skeleton: mine" in mine.notes[0]
    assert np.allclose(mine.joints, matched.joints)  # the matcher's spine2 is the same midpoint
    joints.update(spine2="Spine", spine3=None, left_collar=None)  # spine3 interpolated, then a collar from it
    user_map.write_text(json.dumps({"joints": joints}))
    sparse = load_motion(zoo / "xia_angry_13_000.bvh", LoadOptions(joint_map=user_map)).joints
    assert np.allclose(sparse[:, 9], (sparse[:, 6] + sparse[:, 12]) / 2)
    assert np.allclose(sparse[:, 13], (sparse[:, 9] + sparse[:, 16]) / 2)


def test_a_map_that_fits_no_rig_is_named_and_a_map_for_another_rig_gives_way(tmp_path, zoo):
    """A joint map is used where it fits; elsewhere the matcher maps the file (and says so), and where neither
    can, both problems are named with what to give."""
    options = LoadOptions(joint_map=HAND_WRITTEN_MAPS / "cmu-daz.json")
    motion = load_motion(zoo / "m21_walk.bvh", options)
    assert "matched" in motion.notes[0] and "'cmu-daz' does not fit this rig (no pelvis)" in " ".join(motion.notes)
    assert np.array_equal(motion.joints, load_motion(zoo / "m21_walk.bvh").joints)
    rig = read_rig(zoo / "m21_walk.bvh")
    for joint in ("LeftHand", "LeftForeArm", "LeftArm", "LeftShoulder"):
        rig = without(rig, joint)
    with pytest.raises(InputError) as unmapped:
        convert_file(write_rig(rig, tmp_path / "one_arm.bvh"), options)
    assert "finds no source joint for pelvis" in str(unmapped.value)
    assert "give a JSON map with --joint-map" in describe(unmapped.value)


def _momo(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "momo_tools.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


@pytest.mark.slow
def test_command_writes_a_humanml3d_folder_and_skips_fresh_outputs(zoo, tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    for name in ("m21_walk.bvh", "xia_angry_13_000.bvh", "cmu_mb_45_01_first6frames.bvh"):
        (inputs / name).write_bytes((zoo / name).read_bytes())
    (inputs / "m21_walk.txt").write_text("a person walks to the left\n")
    out = tmp_path / "out"
    run = _momo("convert", inputs, "-o", out, "--mirror", "--jobs", "2")
    assert run.returncode == 1  # the 6-frame clip failed, the others are written
    assert "cmu_mb_45_01_first6frames" in run.stderr and "too short" in run.stderr
    assert run.stdout.strip() == str(out)
    for name in ("m21_walk", "Mm21_walk", "xia_angry_13_000", "Mxia_angry_13_000"):
        vecs = np.load(out / "new_joint_vecs" / f"{name}.npy")
        assert vecs.shape[1] == 263
        assert np.abs(np.load(out / "new_joints" / f"{name}.npy") - recover_from_ric(vecs)).max() < 1e-5
    assert (out / "texts" / "m21_walk.txt").read_text().strip() == "a person walks to the left"
    assert (out / "texts" / "Mm21_walk.txt").read_text().strip() == "a person walks to the right"
    assert not (out / "Mean.npy").exists()
    assert not list(out.rglob("*.part"))
    mtime = (out / "new_joint_vecs" / "m21_walk.npy").stat().st_mtime_ns
    again = _momo("convert", inputs / "m21_walk.bvh", inputs / "xia_angry_13_000.bvh", "-o", out, "--mirror")
    assert again.returncode == 0 and "up to date 2" in again.stderr
    assert (out / "new_joint_vecs" / "m21_walk.npy").stat().st_mtime_ns == mtime
    forced = _momo("convert", inputs / "m21_walk.bvh", "-o", out, "--force")
    assert forced.returncode == 0 and "converted 1" in forced.stderr


@pytest.mark.slow
def test_shards_split_the_inputs_between_processes(zoo, tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    names = ("m21_walk", "m21_kick", "xia_angry_13_000")
    for name in names:
        (inputs / f"{name}.bvh").write_bytes((zoo / f"{name}.bvh").read_bytes())
    for shard in ("0/2", "1/2"):
        assert _momo("convert", inputs, "-o", tmp_path / shard[0], "--shard", shard).returncode == 0
    first = {p.stem for p in (tmp_path / "0" / "new_joint_vecs").glob("*.npy")}
    second = {p.stem for p in (tmp_path / "1" / "new_joint_vecs").glob("*.npy")}
    assert first | second == set(names) and not first & second
    assert _momo("convert", inputs, "-o", tmp_path / "x", "--shard", "2/2").returncode == 2


def test_mirrored_features_mirror_the_motion(zoo):
    from momo_tools.motion.humanml3d import joints_to_features
    from momo_tools.motion.mirror import mirror_joints

    joints = load_motion(zoo / "m21_walk.bvh").joints
    twice = joints_to_features(mirror_joints(mirror_joints(joints)))
    assert np.array_equal(twice, joints_to_features(joints))
    mirrored = joints_to_features(mirror_joints(joints))
    assert np.allclose(mirrored[1:, 0], -joints_to_features(joints)[1:, 0], atol=1e-4)  # turning flips


@pytest.mark.slow
def test_command_single_file_and_errors(zoo, tmp_path):
    out = tmp_path / "walk.npy"
    run = _momo("convert", zoo / "m21_walk.bvh", "-o", out)
    assert run.returncode == 0 and run.stdout.strip() == str(out)
    assert np.load(out).shape == (53, 263)
    bad = _momo("convert", zoo / "cmu_mb_45_01_first6frames.bvh", "-o", tmp_path / "short.npy")
    assert bad.returncode == 1 and not (tmp_path / "short.npy").exists()
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "cmu_mb_45_01_first6frames.bvh" in lines[0]
    missing = _momo("convert", tmp_path / "nope.bvh", "-o", tmp_path / "x.npy")
    assert missing.returncode == 1 and "no such file" in missing.stderr
    usage = _momo("convert", zoo / "m21_walk.bvh", "-o", out, "--up", "w")
    assert usage.returncode == 2
    features = tmp_path / "features.npy"
    np.save(features, np.zeros((10, 263), np.float32))
    shaped = _momo("convert", features, "-o", tmp_path / "y.npy")
    assert shaped.returncode == 1 and "features file" in shaped.stderr


@pytest.mark.slow
def test_a_single_file_keeps_its_caption_where_the_model_commands_look(zoo, tmp_path):
    """`-o x.npy --text T` writes x.txt (the caption sidecar invert and transfer read); a new caption makes the
    output stale; a caption that would overwrite the input's own sidecar is refused."""
    out = tmp_path / "out" / "leader.npy"
    first = _momo("convert", zoo / "m21_walk.bvh", "-o", out, "--text", "a person walks")
    assert first.returncode == 0, first.stderr
    assert (tmp_path / "out" / "leader.txt").read_text() == "a person walks\n"
    assert json.loads((tmp_path / "out" / "leader.json").read_text())["caption"] == "a person walks"
    again = _momo("convert", zoo / "m21_walk.bvh", "-o", out, "--text", "a person walks slowly")
    assert (
        "up to date" not in again.stderr and (tmp_path / "out" / "leader.txt").read_text() == "a person walks slowly\n"
    )
    beside = tmp_path / "walk.bvh"
    beside.write_bytes((zoo / "m21_walk.bvh").read_bytes())
    (tmp_path / "walk.txt").write_text("a person strolls\n")
    inherited = _momo("convert", beside, "-o", tmp_path / "walk.npy")  # the source's sidecar is already the caption
    assert inherited.returncode == 0 and (tmp_path / "walk.txt").read_text() == "a person strolls\n"
    refused = _momo("convert", beside, "-o", tmp_path / "walk.npy", "--text", "a person runs")
    assert refused.returncode == 1 and "walk.txt" in refused.stderr and "overwrite" in refused.stderr
    assert (tmp_path / "walk.txt").read_text() == "a person strolls\n"


def test_convert_never_imports_torch(zoo, tmp_path):
    code = (
        "import sys; from momo_tools.cli.main import app\n"
        "try:\n app(['convert', sys.argv[1], '-o', sys.argv[2]])\n"
        "except SystemExit as e:\n assert not e.code, e.code\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code, str(zoo / "m21_walk.bvh"), str(tmp_path / "w.npy")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr


def test_interrupted_write_leaves_no_output(tmp_path, monkeypatch):
    from momo_tools.io import atomic

    target = tmp_path / "x.npy"

    def explode(handle, array):
        handle.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.np, "save", explode)
    with pytest.raises(KeyboardInterrupt):
        atomic.save_npy(target, np.zeros(3))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "cannot read the joint map"),
        ('{"joints": {"tail": "Hips"}}', "unknown SMPL joints"),
        ('{"pelvis": 3}', "a target is a joint name"),
    ],
)
def test_bad_joint_map_files_are_named(zoo, tmp_path, content, message):
    path = tmp_path / "map.json"
    path.write_text(content)
    with pytest.raises(InputError, match=message) as error:
        load_motion(zoo / "m21_walk.bvh", LoadOptions(joint_map=path))
    assert str(path) in str(error.value)


def test_corrupt_gzip_is_reported(zoo, tmp_path):
    import gzip

    path = tmp_path / "walk.bvh.gz"
    path.write_bytes(gzip.compress((zoo / "m21_walk.bvh").read_bytes())[:5000])
    with pytest.raises(InputError, match="corrupt gzip"):
        load_motion(path)


def test_missing_toes_are_derived_from_the_ankle_and_the_forward_direction(zoo, tmp_path):
    """With its toe joints gone (the ankles end the legs, with end sites of no length), a rig still converts: the
    toes are placed ahead of and below the ankles, within a few centimetres of where the real toes are, and the foot
    contacts barely change."""
    rig = without(without(read_rig(zoo / "m21_walk.bvh"), "LeftToeBase"), "RightToeBase")
    ankles = {rig.index("LeftFoot"), rig.index("RightFoot")}
    write_rig(
        replace(rig, end_sites={j: np.zeros(3) if j in ankles else e for j, e in rig.end_sites.items()}),
        tmp_path / "toeless.bvh",
    )
    motion = load_motion(tmp_path / "toeless.bvh")
    assert "matched" in motion.notes[0]
    real = load_motion(zoo / "m21_walk.bvh").joints
    error = np.linalg.norm(motion.joints[:, [10, 11]] - real[:, [10, 11]], axis=-1)
    assert np.median(error) < 0.05 and np.abs(motion.joints[:, :10] - real[:, :10]).max() < 1e-9
    contacts = convert_file(tmp_path / "toeless.bvh")[0][:, 259:263] > 0.5
    assert (contacts == (convert_file(zoo / "m21_walk.bvh")[0][:, 259:263] > 0.5)).mean() > 0.85


def test_every_foreign_rig_converts_without_a_map_and_stands_on_its_feet(shared):
    """The foreign set (held out: evaluated, never tuned on) holds rigs without toes and with a short spine."""
    for path in sorted((shared / "data" / "foreign").glob("*.bvh")):
        motion = load_motion(path)
        joints = motion.joints
        assert np.isfinite(joints).all(), path.name
        forward = np.cross(joints[:, 1] - joints[:, 2], [0.0, 1.0, 0.0])
        forward /= np.linalg.norm(forward, axis=-1, keepdims=True)
        toes_ahead = np.einsum("fi,fi->f", joints[:, 10] - joints[:, 7], forward)
        assert np.median(toes_ahead) > 0.05, path.name  # the toes point where the body faces
        assert np.median(joints[:, 10, 1] - joints[:, 7, 1]) < 0, path.name  # and lie below the ankles
        spine = [
            np.linalg.norm(joints[:, c] - joints[:, p], axis=-1).min()
            for p, c in ((0, 3), (3, 6), (6, 9), (9, 12), (12, 15))
        ]
        assert min(spine) > 0.01, (path.name, spine)  # no spine bone collapses
        features, _ = convert_file(path)
        assert len(features) > 10 and np.isfinite(features).all(), path.name


@pytest.mark.slow
def test_debug_shows_the_traceback_of_a_failure(tmp_path):
    """A failure is one line; with `momo --debug` (or MOMO_DEBUG=1) it is its traceback, for a bug report."""
    plain = _momo("convert", tmp_path / "gone.bvh", "-o", tmp_path / "x.npy")
    assert plain.returncode == 1 and plain.stderr.count("\n") == 1 and "Traceback" not in plain.stderr
    for run in (
        _momo("--debug", "convert", tmp_path / "gone.bvh", "-o", tmp_path / "x.npy"),
        subprocess.run(
            [
                sys.executable,
                "-m",
                "momo_tools.cli.main",
                "convert",
                str(tmp_path / "gone.bvh"),
                "-o",
                str(tmp_path / "x.npy"),
            ],
            capture_output=True,
            text=True,
            timeout=300,
            env=os.environ | {"MOMO_DEBUG": "1"},
        ),
    ):
        assert run.returncode == 1 and "Traceback (most recent call last)" in run.stderr
        assert "InputError: " in run.stderr and "gone.bvh: no such file" in run.stderr
    assert not (tmp_path / "x.npy").exists()
