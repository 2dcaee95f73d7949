"""The HumanML3D motion features: 263 numbers per row, 20 rows per second, and the slices that name them.

Row t describes frame t and the step t -> t+1:

    0        root rotation velocity about Y (half angle, radians per frame)
    1:3      root linear velocity (x, z) in the heading frame of frame t+1, m/frame
    3        root height, m
    4:67     root-relative positions of joints 1..21 in the heading frame (height not subtracted)
    67:193   6-D rotations of joints 1..21 (first two matrix columns of HumanML3D's IK rotations)
    193:259  velocities of joints 0..21 in the heading frame of frame t, m/frame
    259:263  foot contacts: left ankle, left foot, right ankle, right foot (0/1)
"""

from __future__ import annotations

from enum import IntEnum

FPS = 20.0
FEATURE_DIM = 263
NUM_JOINTS = 22

ROOT_YAW_VELOCITY = slice(0, 1)
ROOT_VELOCITY = slice(1, 3)
ROOT_HEIGHT = slice(3, 4)
POSITIONS = slice(4, 67)
ROTATIONS = slice(67, 193)
VELOCITIES = slice(193, 259)
CONTACTS = slice(259, 263)
POSE = slice(0, 259)  # everything but the foot contacts
GROUPS = (ROOT_YAW_VELOCITY, ROOT_VELOCITY, ROOT_HEIGHT, POSITIONS, ROTATIONS, VELOCITIES, CONTACTS)


class Joint(IntEnum):
    """The 22 SMPL body joints in HumanML3D's order (the joints the features describe)."""

    PELVIS = 0
    LEFT_HIP = 1
    RIGHT_HIP = 2
    SPINE1 = 3
    LEFT_KNEE = 4
    RIGHT_KNEE = 5
    SPINE2 = 6
    LEFT_ANKLE = 7
    RIGHT_ANKLE = 8
    SPINE3 = 9
    LEFT_FOOT = 10
    RIGHT_FOOT = 11
    NECK = 12
    LEFT_COLLAR = 13
    RIGHT_COLLAR = 14
    HEAD = 15
    LEFT_SHOULDER = 16
    RIGHT_SHOULDER = 17
    LEFT_ELBOW = 18
    RIGHT_ELBOW = 19
    LEFT_WRIST = 20
    RIGHT_WRIST = 21


FOOT_JOINTS = (Joint.LEFT_ANKLE, Joint.RIGHT_ANKLE, Joint.LEFT_FOOT, Joint.RIGHT_FOOT)


def frames_of(seconds: float) -> int:
    """Feature rows of a motion `seconds` long (at least 2)."""
    return max(2, round(seconds * FPS))
