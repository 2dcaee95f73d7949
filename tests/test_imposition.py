"""Channels imposed on a transfer output's x0 while it is denoised, and feet planted in features (`--plant`). The
command: test_model_commands.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from momo_tools.diffusion.predictors import imposing
from momo_tools.eval.usability import contact_foot_speed
from momo_tools.motion.features import CONTACTS, POSITIONS, ROOT_HEIGHT, ROOT_VELOCITY, VELOCITIES, Joint
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.planting import LEG_JOINTS, plant_feet
from momo_tools.transfer.direction import direction_channels
from momo_tools.transfer.sampling import Imposition, OutputRows


def test_imposing_sets_only_the_chosen_channels_of_the_chosen_rows() -> None:
    x = torch.randn(4, 10, 263)
    channels = direction_channels("path")
    assert channels.sum() == 3 and channels[ROOT_VELOCITY].all() and not channels[ROOT_HEIGHT].any()
    assert direction_channels("copy").sum() == 1 and not direction_channels("none").any()
    values = torch.full((1, 10, 263), 7.0)
    x0 = imposing(lambda x, t: x * 2, torch.tensor([3]), channels, values)(x, 5)
    assert torch.equal(x0[:3], x[:3] * 2) and torch.all(x0[3][:, channels] == 7)
    assert torch.equal(x0[3][:, ~channels], x[3][:, ~channels] * 2)
    led = Imposition(channels, {}).predictor(lambda x, t: x * 2, [OutputRows(leader=1, followers=(2,))], members=3)
    x0 = led(x, 5)  # no values given: the output takes its leader's x0 of the same step
    assert torch.equal(x0[3][:, channels], x[1][:, channels] * 2) and torch.equal(x0[:3], x[:3] * 2)


def test_late_channels_are_imposed_only_below_their_timestep() -> None:
    """Body parts: the leader's channels outside them are held at the last timesteps only, the path at every one."""
    x = torch.randn(4, 10, 263)
    path = direction_channels("path")
    late = torch.zeros(263, dtype=torch.bool)
    late[POSITIONS] = True
    imposition = Imposition(path, {}, late_channels=late, late_below=10)
    predict = imposition.predictor(lambda x, t: x * 2, [OutputRows(leader=1, followers=(2,))], members=3)
    assert imposition.follows_leader_rows(1)
    early, last = predict(x, 10), predict(x, 9)
    assert torch.equal(early[3][:, path], x[1][:, path] * 2) and torch.equal(last[3][:, path], x[1][:, path] * 2)
    assert torch.equal(early[3][:, late], x[3][:, late] * 2), "above the timestep the output's own"
    assert torch.equal(last[3][:, late], x[1][:, late] * 2), "below it the leader's"
    assert torch.equal(last[:3], x[:3] * 2)


def test_planting_holds_a_real_walks_feet_and_moves_nothing_but_the_legs() -> None:
    """HumanML3D 012314 (a walk whose feet slip a little while labelled planted): planted by its own labels, its
    ankles and toes hold still, the bones below the hips keep their lengths, and no channel outside the legs'
    positions and velocities changes."""
    features = np.load(Path(__file__).parent / "data" / "humanml3d" / "new_joint_vecs" / "012314.npy")
    contacts = features[:, CONTACTS]
    planted = plant_feet(features, contacts)
    before, after = (recover_from_ric(f.astype(np.float64)) for f in (features, planted))
    assert contact_foot_speed(before, contacts) > 0.05 and contact_foot_speed(after, contacts) < 0.02
    for upper, lower in ((Joint.LEFT_KNEE, Joint.LEFT_ANKLE), (Joint.RIGHT_HIP, Joint.RIGHT_KNEE)):
        lengths = [np.linalg.norm(j[:, upper] - j[:, lower], axis=-1) for j in (before, after)]
        assert np.allclose(lengths[0], lengths[1], atol=1e-4)
    changed = np.zeros(features.shape[1], dtype=bool)
    for joint in LEG_JOINTS:
        changed[POSITIONS.start + (joint - 1) * 3 : POSITIONS.start + joint * 3] = True
        changed[VELOCITIES.start + joint * 3 : VELOCITIES.start + (joint + 1) * 3] = True
    assert np.array_equal(planted[:, ~changed], features[:, ~changed])
    assert np.abs(planted[:, changed] - features[:, changed]).max() > 0.01
