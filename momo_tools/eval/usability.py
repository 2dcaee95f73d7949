"""What an animator checks in a transfer output, on unnormalised 263-d features at 20 fps.

Each function's docstring is its definition (DESIGN.md's "Path and pace", made precise): how far and how fast the
output walks against its leader, how many steps it takes, how still its feet are while planted, and whether
overlapping windows left a seam.
"""

from __future__ import annotations

import numpy as np

from momo_tools.motion.features import CONTACTS, FPS, Joint
from momo_tools.motion.humanml3d import frame_contacts, recover_from_ric

PATH_SAMPLE_FRAMES = (
    int(FPS) // 2
)  # the path is measured every 0.5 s, so that the body's sway does not count as distance
FOOT_COLUMNS = ((Joint.LEFT_ANKLE, 0), (Joint.LEFT_FOOT, 1), (Joint.RIGHT_ANKLE, 2), (Joint.RIGHT_FOOT, 3))
SEAM_FRAMES = 4  # frames either side of a window edge in which the seam's jitter is measured


def _root_path(features: np.ndarray) -> np.ndarray:
    return recover_from_ric(features.astype(np.float64))[:, 0, [0, 2]]


def path_length(features: np.ndarray) -> float:
    """Length (m) of the root's path on the floor, sampled every 0.5 s (and at the last frame)."""
    path = _root_path(features)
    samples = path[np.unique(np.r_[np.arange(0, len(path), PATH_SAMPLE_FRAMES), len(path) - 1])]
    return float(np.linalg.norm(np.diff(samples, axis=0), axis=-1).sum())


def path_length_ratio(output: np.ndarray, leader: np.ndarray) -> float:
    """The output's path length over the leader's (1 = as far; nan where the leader stands still)."""
    n = min(len(output), len(leader))
    walked = path_length(leader[:n])
    return path_length(output[:n]) / walked if walked > 0.05 else float("nan")


def speed_ratio(output: np.ndarray, leader: np.ndarray) -> float:
    """Mean planar root speed of the output over the leader's (1 = the leader's pace; nan where the leader stands)."""
    n = min(len(output), len(leader))

    def mean_speed(features: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(_root_path(features[:n]), axis=0), axis=-1).mean()) * FPS

    walked = mean_speed(leader)
    return mean_speed(output) / walked if walked > 0.01 else float("nan")


MOTION_STEP_FRAMES = 2  # the feet's motion: a lift or landing of a single frame (0.05 s) is a flicker, not a step


def motion_contacts(features: np.ndarray) -> np.ndarray:
    """[T, 4] contact labels re-derived from the features' own joints by the rule that labels a clip (HumanML3D's:
    a foot joint moving less than sqrt(0.002) m to the next frame; the last frame repeats the one before). A model's
    contact channels are its guess: these say what the feet do."""
    return frame_contacts(recover_from_ric(features.astype(np.float64)))


def _without_flickers(flags: np.ndarray, shortest: int) -> np.ndarray:
    """`flags` with every run shorter than `shortest` frames between two runs of the other value flipped to it."""
    flags = flags.copy()
    edges = np.flatnonzero(np.diff(flags.astype(int))) + 1
    starts, stops = np.r_[0, edges], np.r_[edges, len(flags)]
    for start, stop in zip(starts[1:-1], stops[1:-1]):
        if stop - start < shortest:
            flags[start:stop] = not flags[start]
    return flags


def step_count(features: np.ndarray, contacts: np.ndarray | None = None, shortest: int = 1) -> int:
    """Swing phases of both feet: a foot's contact label (its ankle or toe channel > 0.5; of `contacts` [T, 4] when
    given, else the features' channels) going 1 -> 0 -> 1. With `shortest` > 1, a lift or landing of fewer frames
    inside a stance or swing is taken for a flicker of the label, not a step."""
    contacts = (features[:, CONTACTS] if contacts is None else contacts) > 0.5
    steps = 0
    for foot in (contacts[:, :2].any(axis=1), contacts[:, 2:].any(axis=1)):
        edges = np.diff(_without_flickers(foot, shortest).astype(int))
        lifts, lands = np.nonzero(edges == -1)[0], np.nonzero(edges == 1)[0]
        steps += int(sum(bool((lands > lift).any()) for lift in lifts))
    return steps


def contact_foot_speed(joints: np.ndarray, contacts: np.ndarray) -> float:
    """Mean horizontal speed (m/s) of each ankle and toe from frame to frame while its contact channel marks it planted
    in both (joints [F, 22, 3] at 20 fps, contacts [F, 4] > 0.5); 0 where nothing is planted."""
    speeds = []
    frames = min(len(joints), len(contacts))
    for joint, column in FOOT_COLUMNS:
        moved = np.linalg.norm(np.diff(joints[:frames, joint][:, [0, 2]], axis=0), axis=-1) * FPS
        planted = contacts[:frames, column] > 0.5
        speeds.append(moved[planted[:-1] & planted[1:]])
    planted_speeds = np.concatenate(speeds)
    return float(planted_speeds.mean()) if planted_speeds.size else 0.0


def feature_contact_foot_speed(features: np.ndarray) -> float:
    """`contact_foot_speed` of the features' own joints and contact channels."""
    return contact_foot_speed(recover_from_ric(features.astype(np.float64)), features[:, CONTACTS])


def _jerk(joints: np.ndarray) -> np.ndarray:
    """Per frame, the mean over joints of the third difference's norm (m/s^3)."""
    return np.linalg.norm(np.diff(joints, n=3, axis=0), axis=-1).mean(axis=1) * FPS**3


def seam_jitter_ratio(features: np.ndarray, edges: list[int]) -> float:
    """Jitter within 4 frames of a window edge (a frame where one window starts or ends inside the clip), averaged
    over the edges, over the clip's own mean jitter; nan without edges. About 1: no seam. (Real motion jerks too:
    compare with the same figure of the leader at the same frames.)"""
    jerk = _jerk(recover_from_ric(features.astype(np.float64)))
    near = [jerk[max(0, edge - SEAM_FRAMES) : edge + SEAM_FRAMES].mean() for edge in edges if 0 < edge < len(features)]
    return float(np.mean(near) / jerk.mean()) if near and jerk.mean() > 0 else float("nan")
