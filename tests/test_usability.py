"""The usability figures of a transfer (eval/usability.py) on hand-made motions whose answers are known, the foot
lock's pivot about a planted toe, and the direction modes' root channels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from momo_tools.eval import usability
from momo_tools.motion.features import CONTACTS, ROOT_VELOCITY, ROOT_YAW_VELOCITY, Joint
from momo_tools.motion.foot_lock import ankle_strides, lock_feet
from momo_tools.transfer.direction import apply_direction

DATA = Path(__file__).resolve().parent / "data"


def walk(speed: float, rows: int = 100) -> np.ndarray:
    """A real pose (HumanML3D 012314's first row) carried straight ahead at `speed` m/s: root velocity only."""
    pose = np.load(DATA / "humanml3d" / "new_joint_vecs" / "012314.npy")[0]
    features = np.repeat(pose[None], rows, axis=0).astype(np.float64)
    features[:, ROOT_YAW_VELOCITY] = 0
    features[:, ROOT_VELOCITY] = [0, speed / 20]
    features[:, CONTACTS] = 0
    return features


def test_path_and_speed_of_a_straight_walk() -> None:
    leader, output = walk(1.2), walk(0.6)
    assert usability.path_length(leader) == pytest.approx(1.2 * 99 / 20, rel=1e-6)
    assert usability.path_length_ratio(output, leader) == pytest.approx(0.5, rel=1e-6)
    assert usability.speed_ratio(output, leader) == pytest.approx(0.5, rel=1e-6)
    assert np.isnan(usability.path_length_ratio(leader, walk(0.0)))


def test_steps_are_swings_between_contacts() -> None:
    features = walk(1.0, rows=40)
    left = [1] * 5 + [0] * 5 + [1] * 5 + [0] * 5 + [1] * 20  # two swings, each landed
    right = [0] * 3 + [1] * 30 + [0] * 7  # lifts at the end without landing: no step
    features[:, CONTACTS] = np.array([left, left, right, right]).T
    assert usability.step_count(features) == 2
    features[:, CONTACTS.start + 1] = 1  # the left toe stays down: that foot never swings
    assert usability.step_count(features) == 0


def test_planted_foot_speed_counts_only_frames_planted_on_both_sides() -> None:
    joints = np.zeros((6, 22, 3))
    joints[:, Joint.LEFT_ANKLE, 0] = [0, 0, 0, 0, 0.1, 0.2]  # still for 4 frames, then 2 m/s
    contacts = np.zeros((6, 4))
    contacts[:4, 0] = 1
    assert usability.contact_foot_speed(joints, contacts) == 0.0
    contacts[:5, 0] = 1
    assert usability.contact_foot_speed(joints, contacts) == pytest.approx(2.0 / 4)


def test_a_seam_shows_as_jitter_at_a_window_edge() -> None:
    features = walk(1.0, rows=80)
    features[:, 4:67] += np.random.default_rng(0).normal(0, 0.001, (80, 63))
    assert usability.seam_jitter_ratio(features, [40]) < 1.5
    features[40:, 4:67] += 0.05  # a 5 cm jump of every joint at frame 40
    assert usability.seam_jitter_ratio(features, [40]) > 3
    assert np.isnan(usability.seam_jitter_ratio(features, []))


def test_a_planted_toe_stays_put_while_the_heel_lifts() -> None:
    """Joints from a real frame, the left foot rolling forward over its toe: the heel lifts and the ankle travels
    while the toe is marked planted; the lock keeps the toe where it was and the foot its length."""
    from momo_tools.motion.humanml3d import recover_from_ric

    frame = recover_from_ric(np.load(DATA / "humanml3d" / "new_joint_vecs" / "012314.npy")[:1].astype(np.float64))[0]
    joints = np.repeat(frame[None], 10, axis=0)
    joints[:, Joint.LEFT_ANKLE] += np.linspace(0, 0.04, 10)[:, None] * [0, 1, 1]  # heel up and forward
    joints[:, Joint.LEFT_FOOT] += np.linspace(0, 0.06, 10)[:, None] * [0, 0, 1]  # toe dragged forward
    contacts = np.zeros((10, 4))
    contacts[:, 1] = 1  # left toe planted, left ankle not
    locked = lock_feet(joints, contacts)
    toe = locked[:, Joint.LEFT_FOOT]
    assert np.abs(toe[:, [0, 2]] - toe[:1, [0, 2]]).max() < 2e-3
    foot = np.linalg.norm(locked[:, Joint.LEFT_FOOT] - locked[:, Joint.LEFT_ANKLE], axis=-1)
    assert np.allclose(foot, np.linalg.norm(joints[:, Joint.LEFT_FOOT] - joints[:, Joint.LEFT_ANKLE], axis=-1))
    legs = [Joint.LEFT_KNEE, Joint.LEFT_ANKLE, Joint.LEFT_FOOT, Joint.RIGHT_KNEE, Joint.RIGHT_ANKLE, Joint.RIGHT_FOOT]
    others = [j for j in range(22) if j not in legs]
    assert np.array_equal(locked[:, others], joints[:, others])
    assert np.allclose(locked[:, legs[3:]], joints[:, legs[3:]], atol=1e-9)  # the right foot, not planted


def test_directions_take_the_leaders_root_channels() -> None:
    leader, output = walk(1.3), walk(0.4)
    leader[:, ROOT_YAW_VELOCITY] = 0.01
    assert np.array_equal(apply_direction(output, leader, "none"), output)
    copied = apply_direction(output, leader, "copy")
    assert np.array_equal(copied[:, 0], leader[:, 0]) and np.array_equal(copied[:, 1:], output[:, 1:])
    path = apply_direction(output, leader, "path")
    assert np.array_equal(path[:, :3], leader[:, :3]) and np.array_equal(path[:, 3:], output[:, 3:])
    assert usability.path_length_ratio(path, leader) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="direction must be one of none, copy, path"):
        apply_direction(output, leader, "follow")


def test_contacts_from_the_feet_motion_reproduce_a_clips_labels() -> None:
    """The rule that labelled a real clip's contacts gives them back from its joints, so a step count of the feet's
    motion is the step count of its labels where the labels are honest."""
    features = np.load(DATA / "humanml3d" / "new_joint_vecs" / "012314.npy")
    feet = usability.motion_contacts(features)
    assert feet.shape == (len(features), 4)
    assert np.mean((feet > 0.5) == (features[:, CONTACTS] > 0.5)) > 0.98
    assert abs(usability.step_count(features, feet) - usability.step_count(features)) <= 1
    assert usability.step_count(features) >= 4
    frozen = features.copy()
    frozen[:, CONTACTS] = 1  # labels saying "planted" throughout do not stop the feet's motion from counting
    assert usability.step_count(frozen) == 0 and usability.step_count(frozen, usability.motion_contacts(frozen)) >= 4


def test_a_single_frame_flicker_is_not_a_step_when_asked() -> None:
    features = walk(1.0, rows=30)
    left = [1] * 8 + [0] * 6 + [1] * 8 + [0] + [1] * 7  # one real swing, then a one-frame lift
    right = [1] * 10 + [0] * 3 + [1] + [0] * 3 + [1] * 13  # one swing with a one-frame landing inside it
    features[:, CONTACTS] = np.array([left, left, right, right]).T
    assert usability.step_count(features) == 4
    assert usability.step_count(features, shortest=2) == 2


def _stalled(track: np.ndarray, start: int, stop: int) -> np.ndarray:
    """`track` [F, 3] whose frames start..stop-1 cover the same path with a stop halfway: half of it in the first
    third of the frames, none in the second, the rest in the last third."""
    frames = np.arange(start - 1, stop + 1, dtype=np.float64)
    u = (frames - frames[0]) / (frames[-1] - frames[0])
    progress = np.where(u < 1 / 3, 1.5 * u, np.where(u < 2 / 3, 0.5, 1.5 * u - 0.5))
    at = frames[0] + progress * (frames[-1] - frames[0])
    stalled = track.copy()
    for axis in range(3):
        stalled[start - 1 : stop + 1, axis] = np.interp(at, np.arange(len(track)), track[:, axis])
    return stalled


def test_a_swing_that_stops_halfway_is_retimed_to_the_leaders_pace() -> None:
    """A real walk's left foot made to stop halfway through its swings (the output's own step inside the leader's
    swing) takes as many steps as the walk itself once locked with the walk as its pace; without it, more."""
    from momo_tools.motion.humanml3d import frame_contacts, recover_from_ric

    features = np.load(DATA / "humanml3d" / "new_joint_vecs" / "012314.npy").astype(np.float64)
    leader = recover_from_ric(features)
    contacts = features[:, CONTACTS]
    output = leader.copy()
    swings = [(23, 29), (37, 45), (79, 88)]  # the left foot's swings by the clip's labels
    for start, stop in swings:
        for joint in (Joint.LEFT_ANKLE, Joint.LEFT_FOOT):
            output[:, joint] = _stalled(output[:, joint], start, stop)

    def steps(joints: np.ndarray) -> int:
        return usability.step_count(features, frame_contacts(joints), usability.MOTION_STEP_FRAMES)

    assert steps(lock_feet(output, contacts)) > steps(leader)
    retimed = lock_feet(output, contacts, pace=ankle_strides(leader))
    assert steps(retimed) == steps(leader)
    walk = lock_feet(leader, contacts, pace=ankle_strides(leader))
    for start, stop in swings:  # as the walk's own ankle goes: the same path at the same pace
        error = [
            np.abs(j[start:stop, Joint.LEFT_ANKLE] - walk[start:stop, Joint.LEFT_ANKLE]).max()
            for j in (retimed, output)
        ]
        assert error[0] < 0.4 * error[1]  # 2-7 cm from it against 22-27
    shin = [np.linalg.norm(j[:, Joint.LEFT_KNEE] - j[:, Joint.LEFT_ANKLE], axis=-1) for j in (retimed, output)]
    assert np.allclose(shin[0], shin[1])


def test_a_planted_walk_locked_again_at_its_pace_holds_its_feet_without_the_jerks_of_a_second_blend() -> None:
    """A transfer planted while denoising is locked once more as its BVH is written. Locked by the stances alone,
    each swing's ends are blended towards the stance a second time (jitter 125 -> 152 m/s³ on this real walk with
    stalled swings); locked at the leader's pace, as it was planted, the feet hold the same and the motion keeps its
    smoothness (129)."""
    from momo_tools.eval.metrics import joints_jitter
    from momo_tools.motion.humanml3d import recover_from_ric

    features = np.load(DATA / "humanml3d" / "new_joint_vecs" / "012314.npy").astype(np.float64)
    leader, contacts = recover_from_ric(features), features[:, CONTACTS]
    output = leader.copy()
    for start, stop in [(23, 29), (37, 45), (79, 88)]:
        for joint in (Joint.LEFT_ANKLE, Joint.LEFT_FOOT):
            output[:, joint] = _stalled(output[:, joint], start, stop)
    pace = ankle_strides(leader)
    planted = lock_feet(output, contacts, pace)
    by_stances, at_pace = lock_feet(planted, contacts), lock_feet(planted, contacts, pace)
    assert usability.contact_foot_speed(at_pace, contacts) == usability.contact_foot_speed(by_stances, contacts)
    assert usability.contact_foot_speed(at_pace, contacts) < 0.8 * usability.contact_foot_speed(planted, contacts)
    assert joints_jitter(at_pace) < 1.05 * joints_jitter(planted) < 0.9 * joints_jitter(by_stances)
    assert np.abs(at_pace - planted).max() < 0.3 * np.abs(by_stances - planted).max()
    with pytest.raises(ValueError, match=r"a pace of \(10, 2\) ankle strides for 170 frames"):
        lock_feet(leader, contacts, pace[:10])


def test_smoothing_the_body_takes_out_frame_to_frame_jerk_and_keeps_the_path_and_contacts() -> None:
    """A real walk with a jerk of a few millimetres from frame to frame (what mixed attention adds to transfers):
    smoothing over 0.75 frames takes most of the added jerk out, and the root channels (the path) and contact labels
    stay as they were."""
    from momo_tools.eval.metrics import jitter
    from momo_tools.io.motion_in import convert_file
    from momo_tools.motion.features import POSITIONS, VELOCITIES
    from momo_tools.motion.smoothing import smooth_body

    clean = convert_file(Path(__file__).resolve().parents[1] / "examples" / "cmu" / "walk.bvh")[0].astype(np.float64)
    jerky = clean.copy()
    jerky[:, POSITIONS] += np.random.default_rng(0).normal(0, 0.004, jerky[:, POSITIONS].shape)
    smoothed = smooth_body(jerky, 0.75)
    assert jitter(jerky) > 2 * jitter(clean)
    assert jitter(smoothed) < 0.5 * jitter(jerky) and abs(jitter(smoothed) - jitter(clean)) < 0.5 * jitter(clean)
    assert np.array_equal(smoothed[:, : POSITIONS.start], jerky[:, : POSITIONS.start])
    assert np.array_equal(smoothed[:, VELOCITIES.stop :], jerky[:, VELOCITIES.stop :])
    assert np.array_equal(smooth_body(jerky, 0), jerky)
    with pytest.raises(ValueError, match="a smoothing of -1 frames"):
        smooth_body(jerky, -1)
