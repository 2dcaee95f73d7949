"""`momo export`: features -> BVH -> `momo convert` gives the features back, on HumanML3D's sample and on motions
converted from every skeleton family of the zoo; rotation orders, frame rates, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from momo_tools.cli.main import app
from momo_tools.eval.metrics import reconstruction_error_cm
from momo_tools.io.bvh import read_bvh, world_positions
from momo_tools.io.motion_in import convert_file
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.pipeline.export import export_bvh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ZOO_FAMILIES = [
    "cmu_daz_02_01.bvh",
    "cmu_iclone_cc_002_01.bvh",
    "cmu_max_131_03.bvh",
    "cmu_max_scaled_m_131_03.bvh",
    "m21_walk.bvh",
    "xia_neutral_01_000.bvh",
]


def round_trip(features: np.ndarray, tmp_path: Path, **options) -> np.ndarray:
    np.save(tmp_path / "motion.npy", features)
    export_bvh(tmp_path / "motion.npy", tmp_path / "motion.bvh", **options)
    again, _ = convert_file(tmp_path / "motion.bvh")
    return again


def assert_same_motion(again: np.ndarray, features: np.ndarray) -> None:
    assert again.shape == features.shape, "row for row, the last rows included"
    assert np.abs(again - features).max() < 1e-3
    assert np.abs(recover_from_ric(again) - recover_from_ric(features)).max() < 1e-3  # 1 mm


def test_humanml3d_sample_round_trips(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    assert_same_motion(round_trip(features, tmp_path), features)


@pytest.mark.parametrize("name", ZOO_FAMILIES)
def test_zoo_families_round_trip(zoo: Path, tmp_path: Path, name: str) -> None:
    features, _ = convert_file(zoo / name)
    assert_same_motion(round_trip(features, tmp_path), features)


@pytest.mark.parametrize("order", ["XYZ", "YXZ", "ZXY"])
def test_every_rotation_order_gives_the_same_positions(humanml3d_ref: Path, tmp_path: Path, order: str) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "m.npy", features)
    export_bvh(tmp_path / "m.npy", tmp_path / "m.bvh", order=order)
    bvh = read_bvh(tmp_path / "m.bvh")
    assert all(channels[-3:] == tuple(f"{a}rotation" for a in order) for channels in bvh.channels[1:])
    from momo_tools.motion.skeleton import SMPL_JOINTS

    positions = world_positions(bvh)[:, [bvh.names.index(name) for name in SMPL_JOINTS]]
    assert np.abs(positions[:-1] - recover_from_ric(features)).max() < 1e-4


def test_no_flip_when_the_character_faces_backwards(humanml3d_ref: Path, tmp_path: Path) -> None:
    """012314 spins through a full turn (up to 27 degrees of heading per 20 fps frame): no joint's rotation jumps by
    the half turn a flipped twist makes."""
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "m.npy", features)
    export_bvh(tmp_path / "m.npy", tmp_path / "m.bvh")
    from momo_tools.motion.body_ik import global_rotations

    rotation = global_rotations(recover_from_ric(features))
    step = np.einsum("fjab,fjac->fjbc", rotation[:-1], rotation[1:])
    angle = np.degrees(np.arccos(np.clip((np.trace(step, axis1=-2, axis2=-1) - 1) / 2, -1, 1)))
    assert angle.max() < 100.0, "a twist flipped between two frames"


def test_other_frame_rates_resample(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "m.npy", features)
    export_bvh(tmp_path / "m.npy", tmp_path / "m.bvh", fps=60)
    bvh = read_bvh(tmp_path / "m.bvh")
    assert abs(bvh.frame_time - 1 / 60) < 1e-6 and len(bvh.values) == 3 * (len(features)) + 1
    again, _ = convert_file(tmp_path / "m.bvh")
    assert again.shape == features.shape and np.abs(again - features)[:, 4:67].max() < 1e-2


@pytest.mark.parametrize(
    "array,problem",
    [
        (np.zeros((30, 251)), "shape (30, 251) is neither features"),
        (np.zeros((30, 21, 3)), "shape (30, 21, 3) is neither features"),
        (np.full((30, 263), np.nan), "holds NaN, inf"),
        (np.zeros((0, 263)), "0 row(s): a motion needs at least 2 feature rows"),
        (np.zeros((1, 263)), "1 row(s): a motion needs at least 2 feature rows"),
        (np.array(["a", "b"]), "holds <U1 data"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path, array: np.ndarray, problem: str) -> None:
    np.save(tmp_path / "bad.npy", array)
    result = CliRunner().invoke(app, ["export", str(tmp_path / "bad.npy"), "-o", str(tmp_path / "bad.bvh")])
    assert result.exit_code == 1
    assert result.stderr.strip().count("\n") == 0 and problem in result.stderr and "bad.npy" in result.stderr
    assert not (tmp_path / "bad.bvh").exists()


@pytest.mark.parametrize("name", ZOO_FAMILIES)
def test_export_onto_the_source_skeleton(zoo: Path, tmp_path: Path, name: str) -> None:
    features, _ = convert_file(zoo / name)
    np.save(tmp_path / "m.npy", features)
    result = CliRunner().invoke(
        app, ["export", str(tmp_path / "m.npy"), "-o", str(tmp_path / "m.bvh"), "--skeleton", str(zoo / name)]
    )
    assert result.exit_code == 0, result.output
    source, written = read_bvh(zoo / name), read_bvh(tmp_path / "m.bvh")
    assert written.names == source.names and written.channels == source.channels
    assert np.allclose(written.offsets, source.offsets, atol=1e-5)
    again, _ = convert_file(tmp_path / "m.bvh")
    assert again.shape == features.shape
    assert reconstruction_error_cm(again, features)[0] < 2.0, "root-relative cm"


LIMBS = ((16, 18), (18, 20), (17, 19), (19, 21), (1, 4), (4, 7), (2, 5), (5, 8))  # upper and lower arms and legs


def _limb_angle_degrees(a: np.ndarray, b: np.ndarray) -> float:
    """Mean angle between the limbs of two motions, after turning b about the vertical to face like a (convert
    finds the facing from the hips and shoulders, which sit differently on another skeleton)."""
    ja, jb = recover_from_ric(a), recover_from_ric(b)
    ra, rb = (ja - ja[:, :1])[..., [0, 2]].reshape(-1, 2), (jb - jb[:, :1])[..., [0, 2]].reshape(-1, 2)
    yaw = np.arctan2(np.sum(rb[:, 0] * ra[:, 1] - rb[:, 1] * ra[:, 0]), np.sum(rb * ra))
    c, s = np.cos(yaw), np.sin(yaw)
    jb = np.stack([c * jb[..., 0] - s * jb[..., 2], jb[..., 1], s * jb[..., 0] + c * jb[..., 2]], axis=-1)
    da = np.stack([ja[:, c] - ja[:, p] for p, c in LIMBS], axis=1)
    db = np.stack([jb[:, c] - jb[:, p] for p, c in LIMBS], axis=1)
    cos = np.sum(da * db, axis=-1) / np.linalg.norm(da, axis=-1) / np.linalg.norm(db, axis=-1)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


def test_export_onto_other_skeletons_keeps_unmapped_joints_at_rest(
    humanml3d_ref: Path, zoo: Path, bandai_cases_bvh: Path, tmp_path: Path
) -> None:
    """Onto another skeleton the spine and limbs point as in the motion; the pelvis-to-hip and spine-to-collar
    directions are the target skeleton's own (HumanML3D features keep each subject's), so positions differ by them."""
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "m.npy", features)
    for skeleton in (zoo / "cmu_iclone_cc_002_01.bvh", bandai_cases_bvh / "dataset-1_walk_happy_001.bvh"):
        out = tmp_path / f"{skeleton.stem}.bvh"
        export_onto = CliRunner().invoke(
            app, ["export", str(tmp_path / "m.npy"), "-o", str(out), "--skeleton", str(skeleton)]
        )
        assert export_onto.exit_code == 0, export_onto.output
        again, _ = convert_file(out)
        assert again.shape == features.shape and _limb_angle_degrees(again, features) < 3.0, skeleton.name
    bvh = read_bvh(tmp_path / "cmu_iclone_cc_002_01.bvh")
    finger = bvh.names.index(next(n for n in bvh.names if "index" in n.lower()))
    column = sum(len(c) for c in bvh.channels[:finger])
    assert np.abs(bvh.values[:, column : column + len(bvh.channels[finger])]).max() < 1e-9, "fingers stay at rest"


def _skating(joints: np.ndarray, contacts: np.ndarray) -> float:
    """Mean horizontal speed (m/frame) of ankles and toes during the frames the features mark in contact."""
    moves = []
    for joint, column in ((7, 0), (10, 1), (8, 2), (11, 3)):
        step = np.linalg.norm(np.diff(joints[:, joint, [0, 2]], axis=0), axis=-1)
        held = (contacts[:-1, column] > 0.5) & (contacts[1:, column] > 0.5)
        moves.append(step[held])
    return float(np.concatenate(moves).mean())


def test_foot_lock_holds_planted_feet_and_keeps_bone_lengths(zoo: Path, tmp_path: Path) -> None:
    from momo_tools.pipeline.export import read_export_input

    features, _ = convert_file(zoo / "cmu_daz_09_01.bvh")  # a run: feet slide a little within contacts
    np.save(tmp_path / "m.npy", features)
    plain = read_export_input(tmp_path / "m.npy")
    locked = export_bvh(tmp_path / "m.npy", tmp_path / "locked.bvh", foot_lock=True)
    assert _skating(locked.joints, plain.contacts) < 0.3 * _skating(plain.joints, plain.contacts)
    for parent, child in ((1, 4), (4, 7), (7, 10), (2, 5), (5, 8), (8, 11)):
        before = np.linalg.norm(plain.joints[:, child] - plain.joints[:, parent], axis=-1)
        after = np.linalg.norm(locked.joints[:, child] - locked.joints[:, parent], axis=-1)
        assert np.abs(before - after).max() < 1e-6
    again, _ = convert_file(tmp_path / "locked.bvh")
    assert again.shape == features.shape


def test_an_unreadable_skeleton_is_named(humanml3d_ref: Path, tmp_path: Path) -> None:
    np.save(tmp_path / "m.npy", np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy"))
    (tmp_path / "rig.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    result = CliRunner().invoke(
        app, ["export", str(tmp_path / "m.npy"), "-o", str(tmp_path / "o.bvh"), "--skeleton", str(tmp_path / "rig.bvh")]
    )
    assert result.exit_code == 1 and "rig.bvh" in result.stderr and result.stderr.count("\n") == 1
    assert not (tmp_path / "o.bvh").exists()


def lowest_foot_in_contact(bvh_path: Path, features: np.ndarray) -> np.ndarray:
    """Height (m) of the lowest point of the written feet (ankles and all below them, end sites included) in each
    frame where the features mark a foot in contact (Y up)."""
    from momo_tools.io.bvh import bvh_rig
    from momo_tools.motion.joint_map import apply_joint_map, normalize_name, target_names
    from momo_tools.motion.rig_match import match_rig
    from momo_tools.motion.units import detect_unit

    bvh = read_bvh(bvh_path)
    names = [normalize_name(n) for n in bvh.point_names]
    mapping = match_rig(bvh_rig(bvh), bvh_path)
    ankles = [
        names.index(normalize_name(target_names(mapping.joints[f"{side}_ankle"])[0])) for side in ("left", "right")
    ]

    def below(point: int) -> bool:
        joint = point if point < len(bvh.names) else list(bvh.end_sites)[point - len(bvh.names)]
        while joint >= 0:
            if joint in ankles:
                return True
            joint = int(bvh.parents[joint])
        return False

    feet = [p for p in range(len(names)) if below(p)]
    points = world_positions(bvh)
    _, metres = detect_unit(apply_joint_map(points, bvh.point_names, mapping, bvh_path))
    heights = points[:, feet, 1].min(axis=1) * metres
    contact = np.concatenate([features[:, 259:263], features[-1:, 259:263]]).max(axis=1) > 0.5
    return heights[contact]


def test_exported_feet_stand_on_the_floor_of_every_foreign_rig(shared: Path, tmp_path: Path) -> None:
    """Onto each rig of the foreign set (held out, evaluated only), the lowest foot point is on the floor (within
    1 cm) in every frame with a foot in contact, whatever the rig's foot geometry."""
    features, _ = convert_file(EXAMPLES / "cmu" / "walk.bvh")
    np.save(tmp_path / "walk.npy", features)
    for rig in sorted((shared / "data" / "foreign").glob("*.bvh")):
        out = tmp_path / f"{rig.stem}.bvh"
        run = CliRunner().invoke(
            app, ["export", str(tmp_path / "walk.npy"), "-o", str(out), "--skeleton", str(rig), "--fps", "20"]
        )  # the features' frames, beside which the contacts lie
        assert run.exit_code == 0, (rig.name, run.output)
        heights = lowest_foot_in_contact(out, features)
        assert len(heights) > 10 and np.abs(heights).max() < 0.01, (rig.name, np.abs(heights).max())


def test_export_takes_any_motion_file_convert_reads(tmp_path: Path) -> None:
    """A BVH goes through convert's reading and is exported as its features (T rows -> T + 1 frames)."""
    run = CliRunner().invoke(app, ["export", str(EXAMPLES / "cmu" / "walk.bvh"), "-o", str(tmp_path / "w.bvh")])
    assert run.exit_code == 0, run.output
    features, _ = convert_file(EXAMPLES / "cmu" / "walk.bvh")
    assert read_bvh(tmp_path / "w.bvh").frame_count == len(features) + 1


def test_many_motions_go_into_a_folder_as_one_by_one(humanml3d_ref: Path, tmp_path: Path) -> None:
    features = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    np.save(tmp_path / "first.npy", features[:40])
    np.save(tmp_path / "second.npy", features[40:90])
    many = CliRunner().invoke(
        app,
        [
            "export",
            str(tmp_path / "first.npy"),
            str(tmp_path / "second.npy"),
            str(EXAMPLES / "cmu" / "jump.bvh.gz"),
            "-o",
            str(tmp_path / "bvh"),
        ],
    )
    assert many.exit_code == 0, many.output
    assert many.stdout.split() == [str(tmp_path / "bvh" / f"{name}.bvh") for name in ("first", "second", "jump")]
    one = CliRunner().invoke(app, ["export", str(tmp_path / "second.npy"), "-o", str(tmp_path / "second.bvh")])
    assert one.exit_code == 0, one.output
    assert (tmp_path / "bvh" / "second.bvh").read_bytes() == (tmp_path / "second.bvh").read_bytes()
    (tmp_path / "other").mkdir()
    np.save(tmp_path / "other" / "first.npy", features[:30])
    clash = CliRunner().invoke(
        app,
        ["export", str(tmp_path / "first.npy"), str(tmp_path / "other" / "first.npy"), "-o", str(tmp_path / "clash")],
    )
    assert clash.exit_code == 1 and "first.bvh" in clash.stderr and not (tmp_path / "clash").exists()
    two_into_one = CliRunner().invoke(
        app, ["export", str(tmp_path / "first.npy"), str(tmp_path / "second.npy"), "-o", str(tmp_path / "both.bvh")]
    )
    assert two_into_one.exit_code == 1 and "give a folder" in two_into_one.stderr
