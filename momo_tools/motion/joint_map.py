"""Map a source skeleton's points onto the 22 SMPL joints HumanML3D uses.

A joint map (JSON, see `formats/README.md`) gives for each SMPL joint one of:
- a source joint name (`"LeftUpLeg"`), or an end site (`"lFoot/end"`);
- a list of names, whose mean is used (`["Spine", "Chest"]` for a spine joint between two source joints);
- null or absent: interpolated along its kinematic chain between the nearest mapped joints (a spine with fewer
  segments, a collar the source lacks). Chain ends (head, wrists, feet) and the hips cannot be interpolated.
Names match case-insensitively and ignore a namespace prefix (`mixamorig:Hips` matches `Hips`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.motion.skeleton import SMPL_JOINTS, humanml3d_skeleton

Target = str | list[str] | None

# Joints that must come from the source: interpolating them would invent the motion's ends or the hips' width.
_REQUIRED = frozenset(
    {"pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot",
     "right_foot", "head", "left_wrist", "right_wrist", "left_elbow", "right_elbow", "left_shoulder",
     "right_shoulder", "neck"}
)


@dataclass(frozen=True)
class JointMap:
    name: str
    joints: dict[str, Target]


def normalize_name(name: str) -> str:
    """Case-insensitive, namespace-free form of a joint name."""
    return name.rsplit(":", 1)[-1].strip().lower()


def preset_maps() -> list[JointMap]:
    """The skeleton presets shipped in `formats/joint_maps/`."""
    folder = resources.files("momo_tools.formats").joinpath("joint_maps")
    maps = []
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            data = json.loads(entry.read_text())
            maps.append(JointMap(data["name"], data["joints"]))
    return maps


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
        ok = target is None or isinstance(target, str) or (
            isinstance(target, list) and target and all(isinstance(t, str) for t in target))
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
        if not names and smpl in _REQUIRED:
            missing.append(smpl)
        elif any(normalize_name(n) not in available for n in names):
            missing.append(smpl)
    return missing


def detect_joint_map(point_names: tuple[str, ...], source: str | Path) -> JointMap:
    """The preset that maps every SMPL joint on this skeleton, the most specific first.

    Fails listing the SMPL joints that the closest preset could not find.
    """
    candidates = []
    for preset in preset_maps():
        missing = unresolved_joints(preset, point_names)
        mapped = sum(1 for t in preset.joints.values() if t is not None)
        candidates.append((len(missing), -mapped, preset.name, preset, missing))
    candidates.sort(key=lambda c: c[:3])
    best_missing, _, _, best, missing = candidates[0]
    if best_missing:
        raise InputError(
            source,
            f"cannot map the skeleton to the 22 SMPL joints: no joint found for {', '.join(missing)} "
            f"(closest preset: {best.name}); give a JSON map with --joint-map, e.g. "
            '{"joints": {"pelvis": "Hips", "left_hip": "LeftUpLeg", ...}} (see formats/README.md)',
        )
    return best


def apply_joint_map(points: np.ndarray, point_names: tuple[str, ...], joint_map: JointMap,
                    source: str | Path) -> np.ndarray:
    """SMPL-22 joints (F, 22, 3) from source points (F, P, 3) named `point_names`."""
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
    _interpolate_along_chains(joints, placed, source)
    return joints


def _interpolate_along_chains(joints: np.ndarray, placed: np.ndarray, source: str | Path) -> None:
    """Fill unplaced interior chain joints, evenly spaced between their nearest placed neighbours (in place); chains run root first."""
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
