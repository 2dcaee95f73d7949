"""The HumanML3D target skeleton (the 22 SMPL body joints), read from `formats/humanml3d_skeleton.json`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from momo_tools.motion.features import Joint


@dataclass(frozen=True)
class Skeleton:
    """Joint names, parents (parent index < child index), unit rest directions and bone lengths in metres."""

    joints: tuple[str, ...]
    parents: np.ndarray
    kinematic_chains: tuple[tuple[int, ...], ...]
    raw_offsets: np.ndarray
    bone_lengths: np.ndarray

    @property
    def offsets(self) -> np.ndarray:
        """Rest offsets (22, 3): each bone along its raw direction with its target length."""
        return self.raw_offsets * self.bone_lengths[:, None]


@cache
def humanml3d_skeleton() -> Skeleton:
    text = resources.files("momo_tools.formats").joinpath("humanml3d_skeleton.json").read_text()
    data = json.loads(text)
    return Skeleton(
        joints=tuple(data["joints"]),
        parents=np.array(data["parents"]),
        kinematic_chains=tuple(tuple(c) for c in data["kinematic_chains"]),
        raw_offsets=np.array(data["raw_offsets"], dtype=np.float64),
        bone_lengths=np.array(data["bone_lengths"], dtype=np.float64),
    )


SMPL_JOINTS: tuple[str, ...] = tuple(joint.name.lower() for joint in Joint)  # "pelvis", "left_hip", ...
LEFT_JOINTS = tuple(joint for joint in Joint if joint.name.startswith("LEFT_"))
RIGHT_JOINTS = tuple(Joint[joint.name.replace("LEFT_", "RIGHT_")] for joint in LEFT_JOINTS)  # each left's twin
