"""The rig matcher on the naming conventions animators meet: one real clip (examples/cmu/walk.bvh, exported onto
the SMPL skeleton) renamed into each convention, with the twist bones, fingers, face joints, IK targets and end
markers those rigs carry, converts to the features of the SMPL-named original; so do a copy whose names say nothing
and minimal rigs; a copy with left and right swapped is refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rigs import (
    read_rig,
    renamed,
    reparented,
    scaled,
    with_joint_between,
    with_leaf,
    with_root,
    without,
    write_rig,
)

from momo_tools.errors import InputError
from momo_tools.io.motion_in import LoadOptions, convert_file, load_motion
from momo_tools.motion.joint_names import LEFT, RIGHT, parse_name
from momo_tools.motion.skeleton import SMPL_JOINTS

REPO = Path(__file__).resolve().parents[1]


def _convention(names: dict[str, str], left: str, right: str, namespace: str = "") -> dict[str, str]:
    """SMPL joint -> the convention's name, from its name for each body part ("{s}": the side as it writes it)."""
    out = {}
    for smpl in SMPL_JOINTS:
        side, _, part = smpl.partition("_")
        if part and part in names:
            out[smpl] = namespace + names[part].format(s=left if side == "left" else right)
        else:
            out[smpl] = namespace + names[smpl]
    return out


HUMANIK = dict(
    pelvis="Hips",
    spine1="Spine",
    spine2="Spine1",
    spine3="Spine2",
    neck="Neck",
    head="Head",
    hip="{s}UpLeg",
    knee="{s}Leg",
    ankle="{s}Foot",
    foot="{s}ToeBase",
    collar="{s}Shoulder",
    shoulder="{s}Arm",
    elbow="{s}ForeArm",
    wrist="{s}Hand",
)
CONVENTIONS = {
    "humanik": (
        _convention(HUMANIK, "Left", "Right"),
        [
            ("head", "HeadTop_End", (0, 0.18, 0.02)),
            ("head", "LeftEye", (0.03, 0.07, 0.09)),
            ("head", "RightEye", (-0.03, 0.07, 0.09)),
            ("left_wrist", "LeftHandIndex1", (0.09, -0.01, 0.02)),
            ("LeftHandIndex1", "LeftHandIndex2", (0.03, 0, 0)),
            ("left_wrist", "LeftHandThumb1", (0.03, -0.02, 0.03)),
            ("right_wrist", "RightHandIndex1", (-0.09, -0.01, 0.02)),
            ("left_foot", "LeftToe_End", (0, 0, 0.05)),
            ("left_elbow", "LeftForeArmRoll", (0.1, 0, 0)),
        ],
        None,
    ),
    "maya namespace": (_convention(HUMANIK, "Left", "Right", "char1:"), [], None),
    "mixamo": (
        _convention(HUMANIK, "Left", "Right", "mixamorig:"),
        [("head", "mixamorig:HeadTop_End", (0, 0.18, 0.02))],
        None,
    ),
    "unreal": (
        _convention(
            dict(
                pelvis="pelvis",
                spine1="spine_01",
                spine2="spine_02",
                spine3="spine_03",
                neck="neck_01",
                head="head",
                hip="thigh_{s}",
                knee="calf_{s}",
                ankle="foot_{s}",
                foot="ball_{s}",
                collar="clavicle_{s}",
                shoulder="upperarm_{s}",
                elbow="lowerarm_{s}",
                wrist="hand_{s}",
            ),
            "l",
            "r",
        ),
        [
            ("left_hip", "thigh_twist_01_l", (0.0, -0.2, 0)),
            ("left_knee", "calf_twist_01_l", (0, -0.2, 0)),
            ("left_shoulder", "upperarm_twist_01_l", (0.12, 0, 0)),
            ("right_elbow", "lowerarm_twist_01_r", (-0.12, 0, 0)),
            ("left_wrist", "index_01_l", (0.09, 0, 0.02)),
            ("index_01_l", "index_02_l", (0.04, 0, 0)),
            ("right_wrist", "thumb_01_r", (-0.03, -0.02, 0.03)),
            ("root", "ik_foot_root", (0, 0, 0)),
            ("ik_foot_root", "ik_foot_l", (0.1, 0.1, 0)),
            ("ik_foot_root", "ik_foot_r", (-0.1, 0.1, 0)),
            ("root", "ik_hand_root", (0, 0, 0)),
            ("ik_hand_root", "ik_hand_gun", (-0.5, 1.0, 0.2)),
            ("ik_hand_gun", "ik_hand_r", (0, 0, 0)),
            ("ik_hand_gun", "ik_hand_l", (1.0, 0, 0)),
        ],
        "root",
    ),
    "unity": (
        _convention(
            dict(
                pelvis="Hips",
                spine1="Spine",
                spine2="Chest",
                spine3="UpperChest",
                neck="Neck",
                head="Head",
                hip="{s}UpperLeg",
                knee="{s}LowerLeg",
                ankle="{s}Foot",
                foot="{s}Toes",
                collar="{s}Shoulder",
                shoulder="{s}UpperArm",
                elbow="{s}LowerArm",
                wrist="{s}Hand",
            ),
            "Left",
            "Right",
        ),
        [
            ("head", "LeftEye", (0.03, 0.07, 0.09)),
            ("head", "RightEye", (-0.03, 0.07, 0.09)),
            ("head", "Jaw", (0, 0.02, 0.05)),
            ("left_wrist", "LeftIndexProximal", (0.09, 0, 0.02)),
            ("LeftIndexProximal", "LeftIndexIntermediate", (0.03, 0, 0)),
            ("right_wrist", "RightThumbProximal", (-0.03, -0.02, 0.03)),
        ],
        None,
    ),
    "rigify": (
        _convention(
            dict(
                pelvis="DEF-spine",
                spine1="DEF-spine.001",
                spine2="DEF-spine.002",
                spine3="DEF-spine.003",
                neck="DEF-spine.004",
                head="DEF-spine.006",
                hip="DEF-thigh.{s}",
                knee="DEF-shin.{s}",
                ankle="DEF-foot.{s}",
                foot="DEF-toe.{s}",
                collar="DEF-shoulder.{s}",
                shoulder="DEF-upper_arm.{s}",
                elbow="DEF-forearm.{s}",
                wrist="DEF-hand.{s}",
            ),
            "L",
            "R",
        ),
        [
            ("pelvis", "DEF-pelvis.L", (0.08, -0.02, 0.04)),
            ("pelvis", "DEF-pelvis.R", (-0.08, -0.02, 0.04)),
            ("spine3", "DEF-breast.L", (0.1, 0.05, 0.08)),
            ("spine3", "DEF-breast.R", (-0.1, 0.05, 0.08)),
            ("left_wrist", "DEF-f_index.01.L", (0.09, 0, 0.02)),
            ("DEF-f_index.01.L", "DEF-f_index.02.L", (0.03, 0, 0)),
            ("right_wrist", "DEF-thumb.01.R", (-0.03, -0.02, 0.03)),
            ("head", "DEF-jaw", (0, 0.0, 0.06)),
        ],
        None,
    ),
    "3ds max biped": (
        _convention(
            dict(
                pelvis="Bip01_Pelvis",
                spine1="Bip01_Spine",
                spine2="Bip01_Spine1",
                spine3="Bip01_Spine2",
                neck="Bip01_Neck",
                head="Bip01_Head",
                hip="Bip01_{s}_Thigh",
                knee="Bip01_{s}_Calf",
                ankle="Bip01_{s}_Foot",
                foot="Bip01_{s}_Toe0",
                collar="Bip01_{s}_Clavicle",
                shoulder="Bip01_{s}_UpperArm",
                elbow="Bip01_{s}_Forearm",
                wrist="Bip01_{s}_Hand",
            ),
            "L",
            "R",
        ),
        [
            ("head", "Bip01_HeadNub", (0, 0.18, 0)),
            ("left_foot", "Bip01_L_Toe0Nub", (0, 0, 0.05)),
            ("left_wrist", "Bip01_L_Finger0", (0.03, -0.02, 0.03)),
            ("Bip01_L_Finger0", "Bip01_L_Finger01", (0.03, 0, 0)),
            ("right_elbow", "Bip01_R_ForeTwist", (-0.1, 0, 0)),
        ],
        "Bip01",
    ),
    "xsens mvn": (
        _convention(
            dict(
                pelvis="Pelvis",
                spine1="L5",
                spine2="L3",
                spine3="T8",
                neck="Neck",
                head="Head",
                hip="{s}UpperLeg",
                knee="{s}LowerLeg",
                ankle="{s}Foot",
                foot="{s}Toe",
                collar="{s}Shoulder",
                shoulder="{s}UpperArm",
                elbow="{s}ForeArm",
                wrist="{s}Hand",
            ),
            "Left",
            "Right",
        ),
        [("right_wrist", "Prop1", (-0.1, 0, 0))],
        None,
    ),
    "vrm": (
        _convention(
            dict(
                pelvis="J_Bip_C_Hips",
                spine1="J_Bip_C_Spine",
                spine2="J_Bip_C_Chest",
                spine3="J_Bip_C_UpperChest",
                neck="J_Bip_C_Neck",
                head="J_Bip_C_Head",
                hip="J_Bip_{s}_UpperLeg",
                knee="J_Bip_{s}_LowerLeg",
                ankle="J_Bip_{s}_Foot",
                foot="J_Bip_{s}_ToeBase",
                collar="J_Bip_{s}_Shoulder",
                shoulder="J_Bip_{s}_UpperArm",
                elbow="J_Bip_{s}_LowerArm",
                wrist="J_Bip_{s}_Hand",
            ),
            "L",
            "R",
        ),
        [
            ("head", "J_Adj_L_FaceEye", (0.03, 0.07, 0.09)),
            ("head", "J_Sec_Hair1_01", (0, 0.15, -0.05)),
            ("J_Sec_Hair1_01", "J_Sec_Hair2_01", (0, -0.2, -0.05)),
            ("left_wrist", "J_Bip_L_Index1", (0.09, 0, 0.02)),
            ("J_Bip_L_Index1", "J_Bip_L_Index2", (0.03, 0, 0)),
        ],
        None,
    ),
    "daz": (
        _convention(
            dict(
                pelvis="hip",
                spine1="abdomenLower",
                spine2="abdomenUpper",
                spine3="chestUpper",
                neck="neckLower",
                head="head",
                hip="{s}Thigh",
                knee="{s}Shin",
                ankle="{s}Foot",
                foot="{s}Toe",
                collar="{s}Collar",
                shoulder="{s}Shldr",
                elbow="{s}ForeArm",
                wrist="{s}Hand",
            ),
            "l",
            "r",
        ),
        [("head", "lEye", (0.03, 0.07, 0.09)), ("head", "rEye", (-0.03, 0.07, 0.09))],
        None,
    ),
    "cmu asf": (
        _convention(
            dict(
                pelvis="hip",
                spine1="lowerback",
                spine2="upperback",
                spine3="thorax",
                neck="lowerneck",
                head="head",
                hip="{s}femur",
                knee="{s}tibia",
                ankle="{s}foot",
                foot="{s}toes",
                collar="{s}clavicle",
                shoulder="{s}humerus",
                elbow="{s}radius",
                wrist="{s}wrist",
            ),
            "l",
            "r",
        ),
        [("left_wrist", "lhand", (0.02, 0, 0)), ("lhand", "lfingers", (0.05, 0, 0))],
        None,
    ),
}


@pytest.fixture(scope="session")
def smpl_walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    """examples/cmu/walk.bvh on the SMPL skeleton (momo export), and its features."""
    from momo_tools.pipeline.export import export_bvh

    folder = tmp_path_factory.mktemp("smpl")
    export_bvh(REPO / "examples" / "cmu" / "walk.bvh", folder / "smpl.bvh")
    return folder / "smpl.bvh", convert_file(folder / "smpl.bvh")[0]


def _twin(smpl: Path, names: dict[str, str], extras, root: str | None, path: Path, scale: float = 1.0) -> Path:
    rig = read_rig(smpl)
    if root:
        rig = with_root(rig, root)
    for parent, name, offset in extras:
        rig = with_leaf(rig, parent, name, offset)
    return write_rig(scaled(renamed(rig, names), scale), path)


@pytest.mark.parametrize("convention", sorted(CONVENTIONS))
@pytest.mark.parametrize("scale", [1.0, 100.0])
def test_every_convention_converts_to_the_features_of_its_smpl_twin(smpl_walk, tmp_path, convention, scale):
    smpl, expected = smpl_walk
    names, extras, root = CONVENTIONS[convention]
    path = _twin(smpl, names, extras, root, tmp_path / "twin.bvh", scale)
    features, notes = convert_file(path)
    assert features.shape == expected.shape
    assert np.abs(features - expected).max() < 1e-4, convention
    assert "matched by names and hierarchy (sides checked against the motion)" in notes[0]
    assert any(("cm" if scale == 100 else "m (") in note for note in notes)


def test_twist_and_roll_bones_inside_the_chains_are_passed_over(smpl_walk, tmp_path):
    """Twist and roll bones in the middle of a limb or the spine (as Daz's and MotionBuilder's rigs have them) are no
    joints of the body: the knee, elbow and spine are found around them."""
    smpl, expected = smpl_walk
    rig = read_rig(smpl)
    for child, name in (
        ("left_elbow", "LeftArmTwist"),
        ("right_knee", "RightUpLegRoll"),
        ("left_wrist", "LeftForeArmTwist"),
        ("spine2", "Spine1Twist"),
    ):
        rig = with_joint_between(rig, child, name)
    path = write_rig(renamed(rig, CONVENTIONS["humanik"][0]), tmp_path / "twisted.bvh")
    assert np.abs(convert_file(path)[0] - expected).max() < 1e-4


def test_biped_thighs_hanging_from_the_spine_keep_the_pelvis(smpl_walk, tmp_path):
    """3ds Max Biped hangs the thighs from `Bip01 Spine`, not from `Bip01 Pelvis`: the pelvis is still the joint
    named so, and the features are the SMPL twin's."""
    smpl, expected = smpl_walk
    rig = read_rig(smpl)
    for thigh in ("left_hip", "right_hip"):
        rig = reparented(rig, thigh, "spine1")
    names, extras, root = CONVENTIONS["3ds max biped"]
    rig = renamed(with_root(rig, root), names)
    assert np.abs(convert_file(write_rig(rig, tmp_path / "biped.bvh"))[0] - expected).max() < 1e-4


def test_names_that_say_nothing_map_by_structure(smpl_walk, tmp_path):
    smpl, expected = smpl_walk
    names = {smpl_name: f"joint{j:02d}" for j, smpl_name in enumerate(SMPL_JOINTS)}
    fingers = [
        (wrist, f"joint{30 + k:02d}", offset)
        for k, (wrist, offset) in enumerate(
            [
                ("left_wrist", (0.08, 0, 0.02)),
                ("left_wrist", (0.03, -0.02, 0.03)),
                ("right_wrist", (-0.08, 0, 0.02)),
                ("right_wrist", (-0.03, -0.02, 0.03)),
            ]
        )
    ]
    features, notes = convert_file(_twin(smpl, names, fingers, None, tmp_path / "plain.bvh"))
    assert np.abs(features - expected).max() < 1e-4
    assert "by hierarchy alone (sides from the motion" in notes[0]


@pytest.mark.parametrize("convention", ["smpl", "humanik"])
def test_a_copy_with_left_and_right_swapped_is_refused(smpl_walk, tmp_path, convention):
    smpl, _ = smpl_walk
    names = CONVENTIONS["humanik"][0] if convention == "humanik" else {n: n for n in SMPL_JOINTS}
    swap = {}
    for smpl_name, name in names.items():
        side, _, part = smpl_name.partition("_")
        if side in ("left", "right"):
            swap[smpl_name] = names[("right" if side == "left" else "left") + "_" + part]
        else:
            swap[smpl_name] = name
    path = _twin(smpl, swap, [], None, tmp_path / "mirrored.bvh")
    with pytest.raises(InputError, match="left and right swapped"):
        convert_file(path)


def test_a_joint_map_with_left_and_right_swapped_is_refused(smpl_walk, tmp_path):
    smpl, _ = smpl_walk
    swapped = {name: name.replace("left", "@").replace("right", "left").replace("@", "right") for name in SMPL_JOINTS}
    (tmp_path / "map.json").write_text(json.dumps({"name": "swapped", "joints": swapped}))
    with pytest.raises(InputError, match="puts the left hip on the character's right"):
        convert_file(smpl, LoadOptions(joint_map=tmp_path / "map.json"))


MINIMAL_15 = {
    "pelvis": "Hips",
    "spine1": "Spine",
    "spine3": "Chest",
    "neck": "Neck",
    "head": "Head",
    "left_shoulder": "LeftArm",
    "left_elbow": "LeftForeArm",
    "right_shoulder": "RightArm",
    "right_elbow": "RightForeArm",
    "left_hip": "LeftUpLeg",
    "left_knee": "LeftLeg",
    "left_ankle": "LeftFoot",
    "right_hip": "RightUpLeg",
    "right_knee": "RightLeg",
    "right_ankle": "RightFoot",
}


def minimal_rig(
    smpl: Path,
    path: Path,
    dropped=("spine2", "left_collar", "right_collar", "left_wrist", "right_wrist", "left_foot", "right_foot"),
    names: dict[str, str] = MINIMAL_15,
    scale: float = 100.0,
) -> Path:
    """The 15-joint rig of issue 34 (no hands, toes or collars; centimetres) carrying the SMPL clip's motion."""
    rig = read_rig(smpl)
    for joint in dropped:
        rig = without(rig, joint)
    return write_rig(scaled(renamed(rig, names), scale), path)


HAND_MAP_15 = {
    "pelvis": "Hips",
    "spine1": "Spine",
    "spine2": ["Spine", "Chest"],
    "spine3": "Chest",
    "neck": "Neck",
    "head": "Head",
    "left_collar": None,
    "right_collar": None,
    "left_shoulder": "LeftArm",
    "right_shoulder": "RightArm",
    "left_elbow": "LeftForeArm",
    "right_elbow": "RightForeArm",
    "left_wrist": "LeftForeArm/end",
    "right_wrist": "RightForeArm/end",
    "left_hip": "LeftUpLeg",
    "right_hip": "RightUpLeg",
    "left_knee": "LeftLeg",
    "right_knee": "RightLeg",
    "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot",
    "left_foot": "LeftFoot/end",
    "right_foot": "RightFoot/end",
}


@pytest.mark.parametrize("variant", ["15 joints", "one spine joint", "toes and hands kept"])
def test_minimal_rigs_map_as_a_hand_written_map_does(smpl_walk, tmp_path, variant):
    smpl, _ = smpl_walk
    hand_map = dict(HAND_MAP_15)
    names, dropped = (
        dict(MINIMAL_15),
        ["spine2", "left_collar", "right_collar", "left_wrist", "right_wrist", "left_foot", "right_foot"],
    )
    if variant == "one spine joint":
        dropped.insert(0, "spine1")
        del names["spine1"]
        hand_map |= {"spine1": None, "spine2": None}
    if variant == "toes and hands kept":
        dropped = ["spine2", "left_collar", "right_collar"]
        names |= {
            "left_wrist": "LeftHand",
            "right_wrist": "RightHand",
            "left_foot": "LeftToe",
            "right_foot": "RightToe",
        }
        hand_map |= {
            "left_wrist": "LeftHand",
            "right_wrist": "RightHand",
            "left_foot": "LeftToe",
            "right_foot": "RightToe",
        }
    path = minimal_rig(smpl, tmp_path / "mine.bvh", dropped, names)
    (tmp_path / "map.json").write_text(json.dumps({"name": "by hand", "joints": hand_map}))
    by_hand = load_motion(path, LoadOptions(joint_map=tmp_path / "map.json"))
    auto = load_motion(path)
    assert "skeleton: by hand" in by_hand.notes[0] and "matched" in auto.notes[0]
    assert np.abs(auto.joints - by_hand.joints).max() < 1e-6


def test_a_rig_without_arms_is_refused_in_one_line(smpl_walk, tmp_path):
    smpl, _ = smpl_walk
    rig = read_rig(smpl)
    for joint in (
        "left_wrist",
        "left_elbow",
        "left_shoulder",
        "left_collar",
        "right_wrist",
        "right_elbow",
        "right_shoulder",
        "right_collar",
    ):
        rig = without(rig, joint)
    with pytest.raises(InputError, match="cannot find two legs, two arms and a head") as refused:
        convert_file(write_rig(rig, tmp_path / "armless.bvh"))
    assert "\n" not in str(refused.value)


@pytest.mark.parametrize(
    "name, side, words",
    [
        ("LeftUpLeg", LEFT, ("up", "leg")),
        ("mixamorig:RightHand", RIGHT, ("hand",)),
        ("thigh_l", LEFT, ("thigh",)),
        ("DEF-thigh.L", LEFT, ("thigh",)),
        ("Bip01_R_Calf", RIGHT, ("calf",)),
        ("Bip01 L Thigh", LEFT, ("thigh",)),
        ("J_Bip_L_UpperLeg", LEFT, ("upper", "leg")),
        ("J_Bip_C_Hips", None, ("hips",)),
        ("lFemur", LEFT, ("femur",)),
        ("rhumerus", RIGHT, ("humerus",)),
        ("lowerback", None, ("lowerback",)),
        ("L5", None, ("vertebra", "l5")),
        ("CC_Base_L_Forearm", LEFT, ("forearm",)),
        ("UpperLeg_R", RIGHT, ("upper", "leg")),
    ],
)
def test_joint_names_are_read_in_any_convention(name, side, words):
    parsed = parse_name(name)
    assert (parsed.side, parsed.words) == (side, words)


@pytest.mark.slow
def test_the_main_job_on_a_15_joint_rig_needs_no_map_prompt_or_conversion(tmp_path):
    """Issue 34's rig (15 joints, centimetres, 30 fps, no caption): one `momo transfer` with no map and no prompt;
    its BVH exported back onto the rig comes out at the rig's 30 fps."""
    from typer.testing import CliRunner

    from momo_tools.cli.main import app
    from momo_tools.io.bvh import read_bvh
    from momo_tools.pipeline.export import export_bvh

    export_bvh(REPO / "examples" / "cmu" / "walk.bvh", tmp_path / "smpl30.bvh", fps=30)
    mine = minimal_rig(tmp_path / "smpl30.bvh", tmp_path / "mywalk.bvh")
    assert read_bvh(mine).fps == 30 and len(read_bvh(mine).names) == 15
    run = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            str(mine),
            "--follower",
            str(REPO / "examples" / "bandai" / "walk_giant.bvh.gz"),
            "-o",
            str(tmp_path / "out.npy"),
            "--bvh",
            "--no-cache",
        ],
    )
    assert run.exit_code == 0, run.output
    assert "no prompt (no caption sidecar mywalk.txt beside it): inverted without text" in run.stderr
    assert json.loads((tmp_path / "out.json").read_text())["leader"]["prompt"] == ""
    run = CliRunner().invoke(
        app, ["export", str(tmp_path / "out.npy"), "-o", str(tmp_path / "onmine.bvh"), "--skeleton", str(mine)]
    )
    assert run.exit_code == 0, run.output
    onmine = read_bvh(tmp_path / "onmine.bvh")
    assert onmine.fps == 30 and onmine.names == read_bvh(mine).names
    frames = len(np.load(tmp_path / "out.npy")) + 1  # the frames of the features' joints, at 20 fps
    assert abs(onmine.frame_count - ((frames - 1) * 1.5 + 1)) <= 1


@pytest.mark.slow
def test_transfer_reads_each_member_with_its_own_options(smpl_walk, tmp_path):
    """--leader-joint-map applies to the leader alone; a member file that is not there is refused before any model
    loads; a reversed --steps is named so."""
    from typer.testing import CliRunner

    from momo_tools.cli.main import app

    smpl, _ = smpl_walk
    mine = minimal_rig(smpl, tmp_path / "mine.bvh")
    (tmp_path / "map.json").write_text(json.dumps({"name": "by hand", "joints": HAND_MAP_15}))
    follower = str(REPO / "examples" / "bandai" / "walk_giant.bvh.gz")
    run = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            str(mine),
            "--leader-joint-map",
            str(tmp_path / "map.json"),
            "--leader-prompt",
            "a person walks",
            "--follower",
            follower,
            "-o",
            str(tmp_path / "out.npy"),
            "--no-cache",
            "--sampling-steps",
            "10",
        ],
    )
    assert run.exit_code == 0, run.output
    jobs = tmp_path / "jobs.jsonl"
    job = {
        "leader": "mine.bvh",
        "follower": follower,
        "out": "m.npy",
        "leader_joint_map": "map.json",
        "leader_prompt": "a person walks",
    }
    jobs.write_text(json.dumps(job) + "\n" + json.dumps(job | {"out": "n.npy", "follower_up": "x"}) + "\n")
    run = CliRunner().invoke(app, ["transfer", "--manifest", str(jobs), "--outputs-anywhere"])
    assert run.exit_code == 1 and "line 2: follower_up 'x': must be y, z or auto" in run.stderr
    jobs.write_text(json.dumps(job) + "\n")
    run = CliRunner().invoke(app, ["transfer", "--manifest", str(jobs), "--no-cache", "--sampling-steps", "10"])
    assert run.exit_code == 0, run.output
    assert np.array_equal(np.load(tmp_path / "m.npy"), np.load(tmp_path / "out.npy"))
    run = CliRunner().invoke(
        app, ["transfer", "--leader", str(tmp_path / "gone.bvh"), "--follower", follower, "-o", str(tmp_path / "o.npy")]
    )
    assert run.exit_code == 1 and "gone.bvh: no such file" in run.stderr
    run = CliRunner().invoke(app, ["invert", str(tmp_path / "gone.bvh"), "-o", str(tmp_path / "gone.h5")])
    assert run.exit_code == 1 and "gone.bvh: no such file" in run.stderr and not (tmp_path / "gone.h5").exists()
    run = CliRunner().invoke(
        app,
        [
            "transfer",
            "--leader",
            str(REPO / "examples" / "cmu" / "walk.txt"),
            "--follower",
            follower,
            "-o",
            str(tmp_path / "o.npy"),
        ],
    )
    assert run.exit_code == 1 and ".h5, features .npy" in run.stderr and "prompt:TEXT" in run.stderr
    run = CliRunner().invoke(
        app,
        ["transfer", "--leader", str(mine), "--follower", follower, "-o", str(tmp_path / "o.npy"), "--steps", "90:10"],
    )
    assert run.exit_code == 2 and "the range is reversed" in run.output
