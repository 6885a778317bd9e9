"""The steering agreement of a depth source's yaw commands with GT's (evdepth.fly.steering)."""

import numpy as np
import pytest

from evdepth.fly.controller import ControllerConfig, yaw_rate_command
from evdepth.fly.steering import commands_of, steering_agreement

GT = np.array([0.5, -0.3, 0.05, -0.8, 0.2, 0.0])


def test_identical_commands_agree_fully():
    a = steering_agreement(GT, GT, min_rate=0.1)
    assert (a.bins, a.correlation, a.sign_agreement, a.mae) == (6, pytest.approx(1.0), 1.0, 0.0)
    assert a.constant_mae == pytest.approx(np.mean(np.abs(GT)))


def test_a_constant_depth_commands_nothing_and_agrees_with_no_turn():
    a = steering_agreement(np.zeros_like(GT), GT, min_rate=0.1)
    assert a.correlation == 0.0 and a.sign_agreement == 0.0
    assert a.mae == pytest.approx(a.constant_mae)


def test_opposite_turns_and_the_turn_threshold():
    a = steering_agreement(-GT, GT, min_rate=0.1)
    assert a.correlation == pytest.approx(-1.0) and a.sign_agreement == 0.0
    # Only |GT| >= 0.4 counts as a turn: bins 0 and 3; the network turns bin 0 the right way.
    net = np.array([0.1, 0.3, 0.3, 0.2, -0.2, 0.0])
    assert steering_agreement(net, GT, min_rate=0.4).sign_agreement == 0.5
    assert np.isnan(steering_agreement(net, GT, min_rate=1.0).sign_agreement)


def test_commands_of_scales_the_depth_as_flown():
    cfg = ControllerConfig()
    depth = np.full((2, 8, 16), 4.0)
    depth[0, :, :4] = 1.0  # near on the left: turn right
    depth[1, :, -4:] = 1.0  # near on the right: turn left
    cmd = commands_of(depth, cfg, scale=0.5)
    assert cmd == pytest.approx([yaw_rate_command(0.5 * d, cfg) for d in depth])
    assert cmd[0] > 0 > cmd[1]


def test_series_of_another_length_are_refused():
    with pytest.raises(ValueError, match="one length"):
        steering_agreement(GT[:3], GT, min_rate=0.1)
