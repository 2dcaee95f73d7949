"""The evaluation metrics on real motions: their values where the answer is known."""

from __future__ import annotations

import numpy as np

from momo_tools.eval import metrics
from momo_tools.motion.features import POSITIONS, ROTATIONS


def test_metrics_on_a_real_clip(humanml3d_ref) -> None:
    walk = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    assert metrics.leader_contact_similarity(walk, walk) == 1.0
    assert metrics.reconstruction_error_cm(walk, walk) == (0.0, 0.0)
    first, second = walk[:80], walk[80:160]
    assert metrics.follower_similarity(first, second, first, ROTATIONS) == 1.0
    assert metrics.follower_similarity(second, second, first, POSITIONS) == 0.0
    assert 0.1 < metrics.foot_skating_ratio(walk) < 0.35, "feet landing and lifting: about a fifth of real walk frames"
    assert metrics.floor_penetration(walk) < 0.02
    noisy = walk.copy()
    noisy[:, 4:67] += np.random.default_rng(0).normal(0, 0.01, noisy[:, 4:67].shape)
    assert metrics.jitter(noisy) > 3 * metrics.jitter(walk)


def test_nearest_neighbour_baseline_copies_follower_frames(humanml3d_ref) -> None:
    walk = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    out = metrics.nearest_neighbour_baseline(walk[:50], walk[50:120])
    assert out.shape == (50, 263)
    assert all(any(np.array_equal(row[4:], f[4:]) for f in walk[50:120]) for row in out)
    assert metrics.follower_similarity(out, walk[:50], walk[50:120], POSITIONS) == 1.0


def test_leader_trajectory_distance_grows_with_turning() -> None:
    """A straight walk bent at 10 and 40 degrees per second, and the bent walk given the walk's turning back."""
    from pathlib import Path

    from momo_tools.io.motion_in import convert_file
    from momo_tools.motion.bend import bend_path

    walk, _ = convert_file(Path(__file__).resolve().parents[1] / "examples" / "bandai" / "walk_giant.bvh.gz")
    assert metrics.leader_trajectory_distance(walk, walk) == 0.0
    gentle, sharp = (metrics.leader_trajectory_distance(bend_path(walk, rate), walk) for rate in (10.0, 40.0))
    assert 0.5 < gentle < sharp, "a path bent further from the walk's lies further from it"
    turned_back = bend_path(walk, 40.0)
    turned_back[:, 0] = walk[:, 0]  # root copy: the walk's turning again
    assert metrics.leader_trajectory_distance(turned_back, walk) < 0.05 * sharp


def test_softmax_baseline_mixes_follower_frames(humanml3d_ref) -> None:
    """Convex mixtures of the follower's frames with the leader's root: a follower that holds one pose gives that
    pose back; any follower bounds every channel but the root's."""
    walk = np.load(humanml3d_ref / "new_joint_vecs" / "012314.npy")
    still = np.repeat(walk[60:61], 30, axis=0)
    out = metrics.softmax_baseline(walk[:50], still)
    assert np.allclose(out[:, 4:], still[0, 4:], atol=1e-6) and np.array_equal(out[:, :4], walk[:50, :4])
    mixed = metrics.softmax_baseline(walk[:50], walk[50:120])
    low, high = walk[50:120, 4:].min(axis=0), walk[50:120, 4:].max(axis=0)
    assert np.all(mixed[:, 4:] >= low - 1e-6) and np.all(mixed[:, 4:] <= high + 1e-6)
    assert not np.allclose(mixed, metrics.nearest_neighbour_baseline(walk[:50], walk[50:120]))
