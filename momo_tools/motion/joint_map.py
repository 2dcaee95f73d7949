"""Map a source skeleton's points onto the 22 SMPL joints HumanML3D uses.

A joint map (JSON, see `formats/README.md`) gives for each SMPL joint one of:
- a source joint name (`"LeftUpLeg"`), or an end site (`"lFoot/end"`);
- a list of names, whose mean is used (`["Spine", "Chest"]` for a spine joint between two source joints);
- null or absent: interpolated along its kinematic chain between the nearest mapped joints (a spine with fewer
  segments, a collar the source lacks). Chain ends (head, wrists, feet) and the hips cannot be interpolated.
Names match case-insensitively and ignore a namespace prefix (`mixamorig:Hips` matches `Hips`).

A map found by `rig_match.match_rig` may mark joints the rig lacks as derived: toes from the ankle and the foot's
forward direction, spine3 where collars that are one point on the spine branch off, the neck between spine3 and the
head. After any map, `check_sides` refuses a motion whose left hip lies on the character's right.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.motion.skeleton import SMPL_JOINTS, humanml3d_skeleton

Target = str | list[str] | None

# Joints that must come from the source: interpolating them would invent the motion's ends or the hips' width.
_REQUIRED = frozenset(
    {
        "pelvis",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
        "left_foot",
        "right_foot",
        "head",
        "left_wrist",
        "right_wrist",
        "left_elbow",
        "right_elbow",
        "left_shoulder",
        "right_shoulder",
        "neck",
    }
)


# Toes from the ankle, in leg lengths (hip to ankle): in HumanML3D's sample 012314 the toe joint lies a median 0.163
# legs ahead of the ankle and 0.059 below it.
_TOE_FORWARD, _TOE_DOWN = 0.163, 0.059


@dataclass(frozen=True)
class JointMap:
    name: str
    joints: dict[str, Target]
    derived: frozenset[str] = frozenset()  # SMPL joints computed from others (see derive_missing), not mapped


def normalize_name(name: str) -> str:
    """Case-insensitive, namespace-free form of a joint name."""
    return name.rsplit(":", 1)[-1].strip().lower()


def load_joint_map(path: str | Path) -> JointMap:
    """A user's joint map: `{"joints": {smpl_name: target}}` or the bare `{smpl_name: target}` object."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise InputError(path, f"cannot read the joint map: {error}") from None
    joints = data.get("joints", data) if isinstance(data, dict) else None
    if not isinstance(joints, dict):
        raise InputError(path, "a joint map is a JSON object from SMPL joint names to source joint names")
    unknown = sorted(set(joints) - set(SMPL_JOINTS))
    if unknown:
        raise InputError(path, f"unknown SMPL joints {unknown}; the names are: {', '.join(SMPL_JOINTS)}")
    for smpl, target in joints.items():
        ok = (
            target is None
            or isinstance(target, str)
            or (isinstance(target, list) and target and all(isinstance(t, str) for t in target))
        )
        if not ok:
            raise InputError(path, f"{smpl}: a target is a joint name, a list of names or null, not {target!r}")
    return JointMap(str(data.get("name", path.stem)), dict(joints))


def target_names(target: Target) -> list[str]:
    if target is None:
        return []
    return [target] if isinstance(target, str) else list(target)


def unresolved_joints(joint_map: JointMap, point_names: tuple[str, ...]) -> list[str]:
    """SMPL joints the map cannot place on a skeleton with these points (missing names or required joints)."""
    available = {normalize_name(n) for n in point_names}
    missing = []
    for smpl in SMPL_JOINTS:
        names = target_names(joint_map.joints.get(smpl))
        if not names and smpl in _REQUIRED and smpl not in joint_map.derived:
            missing.append(smpl)
        elif any(normalize_name(n) not in available for n in names):
            missing.append(smpl)
    return missing


def _derive_feet(joints: np.ndarray, derived: frozenset[str]) -> None:
    """Toes ahead of and below each ankle: ahead along the body's forward direction (across the hips, times the
    leg's mean up direction), scaled by the leg's length (in place)."""
    index = {name: j for j, name in enumerate(SMPL_JOINTS)}
    up = np.median(
        joints[:, [index["left_hip"], index["right_hip"]]].mean(axis=1)
        - joints[:, [index["left_ankle"], index["right_ankle"]]].mean(axis=1),
        axis=0,
    )
    up /= np.linalg.norm(up)
    across = joints[:, index["left_hip"]] - joints[:, index["right_hip"]]
    forward = np.cross(across, up)
    forward -= np.outer(forward @ up, up)
    forward /= np.maximum(np.linalg.norm(forward, axis=-1, keepdims=True), 1e-9)
    for side in ("left", "right"):
        if f"{side}_foot" not in derived:
            continue
        hip, knee, ankle = (joints[:, index[f"{side}_{part}"]] for part in ("hip", "knee", "ankle"))
        leg = np.median(np.linalg.norm(knee - hip, axis=-1) + np.linalg.norm(ankle - knee, axis=-1))
        joints[:, index[f"{side}_foot"]] = ankle + leg * (_TOE_FORWARD * forward - _TOE_DOWN * up)


def _derive_spine3(joints: np.ndarray, placed: np.ndarray, derived: frozenset[str]) -> None:
    """spine3 where the collars branch off the spine: the point of the segment from the lowest placed spine joint to
    the head nearest the collars' midpoint (median over frames), so the arms hang from the right height. A rig whose
    two "collars" are one point on the spine (its shoulder joint) has its spine3 there, and its collars are then
    interpolated half way to the shoulders."""
    index = {name: j for j, name in enumerate(SMPL_JOINTS)}
    collars = [index["left_collar"], index["right_collar"]]
    if "spine3" not in derived or not placed[collars].all():
        return
    low = next(index[n] for n in ("spine2", "spine1", "pelvis") if placed[index[n]])
    base, head = joints[:, low], joints[:, index["head"]]
    axis = head - base
    width = np.median(np.linalg.norm(joints[:, collars[0]] - joints[:, collars[1]], axis=-1))
    if width < 0.05 * np.median(np.linalg.norm(axis, axis=-1)):
        joints[:, index["spine3"]] = joints[:, collars].mean(axis=1)
        placed[index["spine3"]] = True
        placed[collars] = False
        return
    share = np.einsum("fi,fi->f", joints[:, collars].mean(axis=1) - base, axis) / np.einsum("fi,fi->f", axis, axis)
    joints[:, index["spine3"]] = base + np.clip(np.median(share), 0.2, 0.9) * axis
    placed[index["spine3"]] = True


def apply_joint_map(
    points: np.ndarray,
    point_names: tuple[str, ...],
    joint_map: JointMap,
    source: str | Path,
    sides_checked: bool = True,
) -> np.ndarray:
    """SMPL-22 joints (F, 22, 3) from source points (F, P, 3) named `point_names`; refused where the left hip lies on
    the character's right (`check_sides`; not `sides_checked`: a rest pose, which need not stand or face ahead)."""
    missing = unresolved_joints(joint_map, point_names)
    if missing:
        raise InputError(source, f"joint map {joint_map.name!r} finds no source joint for {', '.join(missing)}")
    index = {normalize_name(n): i for i, n in enumerate(point_names)}
    joints = np.full((points.shape[0], len(SMPL_JOINTS), 3), np.nan)
    placed = np.zeros(len(SMPL_JOINTS), dtype=bool)
    for j, smpl in enumerate(SMPL_JOINTS):
        names = target_names(joint_map.joints.get(smpl))
        if names:
            joints[:, j] = points[:, [index[normalize_name(n)] for n in names]].mean(axis=1)
            placed[j] = True
    _derive_spine3(joints, placed, joint_map.derived)
    feet = [SMPL_JOINTS.index(f) for f in ("left_foot", "right_foot") if f in joint_map.derived]
    if feet:
        _derive_feet(joints, joint_map.derived)
        placed[feet] = True
    _interpolate_along_chains(joints, placed, source)
    if sides_checked:
        check_sides(joints, joint_map, source)
    return joints


SIDES_SURE = 0.3  # the least |cosine| between the hips' axis and the character's left that tells the sides apart


def median_cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Median over frames of the cosine between two directions [F, 3] (0 where neither has a length)."""
    norms = np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
    valid = norms > 1e-12
    return float(np.median(np.einsum("fi,fi->f", a[valid], b[valid]) / norms[valid])) if valid.any() else 0.0


def side_agreement(axis: np.ndarray, up: np.ndarray, forward: np.ndarray) -> float:
    """Median cosine over frames between a left-minus-right `axis` and the character's left, up x forward (each
    [F, 3]): near 1 where the axis points to the character's left, near -1 where the sides are swapped."""
    return median_cosine(axis, np.cross(up, forward))


def facing(joints: np.ndarray, toes: bool = True) -> np.ndarray:
    """Which way SMPL-22 joints [F, 22, 3] face, per frame: the toes ahead of the ankles, or (`toes` False, where
    the toes were derived from the sides themselves) the knees, which bend forward."""
    index = {name: j for j, name in enumerate(SMPL_JOINTS)}
    if toes:
        return np.sum([joints[:, index[f"{s}_foot"]] - joints[:, index[f"{s}_ankle"]] for s in ("left", "right")], 0)
    return np.sum(
        [
            joints[:, index[f"{s}_knee"]] - (joints[:, index[f"{s}_hip"]] + joints[:, index[f"{s}_ankle"]]) / 2
            for s in ("left", "right")
        ],
        0,
    )


def check_sides(joints: np.ndarray, joint_map: JointMap, source: str | Path) -> None:
    """Refuse SMPL-22 joints whose left hip lies on the character's right: a map with left and right swapped, or a
    mirrored rig, would otherwise give a mirrored motion without a word."""
    index = {name: j for j, name in enumerate(SMPL_JOINTS)}
    up = joints[:, index["spine3"]] - joints[:, index["pelvis"]]
    forward = facing(joints, toes=not {"left_foot", "right_foot"} & joint_map.derived)
    hips = joints[:, index["left_hip"]] - joints[:, index["right_hip"]]
    if side_agreement(hips, up, forward) < -SIDES_SURE:
        raise InputError(
            source,
            f"joint map {joint_map.name!r} puts the left hip on the character's right (left and "
            "right swapped): refused rather than converted mirrored",
            needs="joint_map",
        )


def _interpolate_along_chains(joints: np.ndarray, placed: np.ndarray, source: str | Path) -> None:
    """Fill unplaced interior chain joints, evenly spaced between their nearest placed neighbours (in place); chains
    run root first."""
    for chain in humanml3d_skeleton().kinematic_chains:
        anchors = [k for k, j in enumerate(chain) if placed[j]]
        for k, j in enumerate(chain):
            if placed[j]:
                continue
            before = max((a for a in anchors if a < k), default=None)
            after = min((a for a in anchors if a > k), default=None)
            if before is None or after is None:
                raise InputError(source, f"cannot interpolate SMPL joint {SMPL_JOINTS[j]}: it ends its chain")
            weight = (k - before) / (after - before)
            joints[:, j] = (1 - weight) * joints[:, chain[before]] + weight * joints[:, chain[after]]
            placed[j] = True  # spine3, once interpolated, anchors the arm chains that start from it
