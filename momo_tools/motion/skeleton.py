"""The HumanML3D target skeleton (the 22 SMPL body joints), read from `formats/humanml3d_skeleton.json`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np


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


SMPL_JOINTS: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle",
    "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
LEFT_JOINTS = (1, 4, 7, 10, 13, 16, 18, 20)
RIGHT_JOINTS = (2, 5, 8, 11, 14, 17, 19, 21)
