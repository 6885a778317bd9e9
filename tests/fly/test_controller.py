"""The yaw controller on hand-made depth maps (sign conventions, the formula, the limit) and the in-flight
depth check."""

import math

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.fly.controller import ControllerConfig, bin_inverse_depth, yaw_rate_command, yaw_rate_from_bins
from evdepth.fly.simulator import check_depth

FAR = 100.0  # m


def wall_with_obstacle(columns: slice, depth: float, width: int = 80) -> np.ndarray:
    """A (16, width) depth map at FAR with an obstacle at ``depth`` in ``columns``."""
    d = np.full((16, width), FAR)
    d[:, columns] = depth
    return d


def test_obstacle_left_turns_right_and_right_turns_left():
    cfg = ControllerConfig()
    left = yaw_rate_command(wall_with_obstacle(slice(0, 20), 1.0), cfg)
    right = yaw_rate_command(wall_with_obstacle(slice(60, 80), 1.0), cfg)
    assert left > 0  # right is positive
    assert right < 0
    assert left == pytest.approx(-right)  # mirror symmetry


def test_uniform_view_commands_nothing():
    assert yaw_rate_command(np.full((16, 80), 3.0), ControllerConfig()) == pytest.approx(0.0)
    assert yaw_rate_command(np.zeros((16, 80)), ControllerConfig()) == pytest.approx(0.0)  # nothing valid


def test_formula_against_hand_computation():
    # K = 4, k_c = 1.5; d = (1, 0.5, 0.25, 0.25): the minimum is shared by bins 2 and 3 -> goal bin 2.5.
    cfg = ControllerConfig(n_bins=4, goal_gain=0.2, avoid_gain=1.0, alpha=0.5, sigma=12.0, max_yaw_rate=10.0)
    d = [1.0, 0.5, 0.25, 0.25]
    goal = 0.2 * (2.5 - 1.5)
    g = [math.exp(-((k - 1.5) ** 2) / (2 * 144.0)) for k in range(4)]
    avoid = sum((1.5 - k) * math.exp(-0.5 / d[k]) * g[k] for k in range(4))
    assert yaw_rate_from_bins(np.array(d), cfg) == pytest.approx(goal + avoid, rel=1e-12)


def test_bins_average_valid_inverse_depth_only():
    depth = np.array([[1.0, 2.0, 0.0, np.inf], [4.0, 0.5, 0.0, -1.0]])  # bins: columns {0,1} and {2,3}
    np.testing.assert_allclose(bin_inverse_depth(depth, 2), [(1 + 0.5 + 0.25 + 2) / 4, 0.0])


def test_yaw_rate_limited():
    cfg = ControllerConfig(avoid_gain=100.0, max_yaw_rate=0.7)
    assert yaw_rate_command(wall_with_obstacle(slice(0, 40), 0.2), cfg) == pytest.approx(0.7)


def test_bad_config_and_depth_named():
    with pytest.raises(EvdepthInputError, match="sigma"):
        ControllerConfig(sigma=0)
    with pytest.raises(EvdepthInputError, match="n_bins"):
        bin_inverse_depth(np.ones((4, 5)), 8)


def test_depth_check_against_hand_computation():
    gt = np.array([[2.0, 4.0], [0.0, 8.0]])  # 0: no GT
    pred = np.array([[1.0, 1.0], [5.0, 2.0]])
    check = check_depth(7, pred, gt, depth_scale=2.0)
    # Valid pixels: GT (2, 4, 8), prediction (1, 1, 2): median scale 4 / 1 = 4.
    assert check.bin == 7 and check.scale == pytest.approx(4.0)
    assert check.abs_rel == pytest.approx(np.mean([2 / 2, 0 / 4, 0 / 8]))
    assert check.abs_rel_flown == pytest.approx(np.mean([0 / 2, 2 / 4, 4 / 8]))
    assert check.abs_rel_constant == pytest.approx(np.mean([2 / 2, 0 / 4, 4 / 8]))  # median GT 4
    assert check_depth(0, pred, np.zeros_like(gt), 1.0) is None
