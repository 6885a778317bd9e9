"""The safety pilot on a scripted head-on flight, and the drone's first-order yaw response."""

import math

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.fly.arena import ArenaConfig, build_arena
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.dynamics import DroneConfig, DroneState, Step, predicted_path
from evdepth.fly.pilot import PilotConfig
from evdepth.fly.simulator import FlightSetup, fly

# The drone starts 2 m in front of the x = 0 wall, heading straight at it (180 deg), 0.5 m/s.
HEAD_ON = ArenaConfig(start=(2.0, 2.0, 180.0))


def head_on_flight(sim, seconds: float):
    arena = build_arena(sim, HEAD_ON, height=16, width=20, seed=0)
    blind = ControllerConfig(goal_gain=0.0, avoid_gain=0.0)  # the controller never turns
    setup = FlightSetup(sim, blind, DroneConfig(), PilotConfig(), 0.02, round(seconds / 0.02))
    return arena, fly(arena, setup, None, mode="gt", seed=0, keep_data=False)


def test_pilot_prevents_head_on_collision(empty_arena_sim):
    arena, record = head_on_flight(empty_arena_sim, 6.0)
    # Without the pilot the straight path would touch the wall at t = (2 - 0.15) / 0.5 = 3.7 s < 6 s.
    assert arena.clearance(np.array([[2.0 - 0.5 * 3.7, 2.0]]))[0] == pytest.approx(0.15)
    assert record.collisions == 0
    assert record.min_clearance >= DroneConfig().radius
    first = record.interventions[0]
    # It takes over when the 1 s (0.5 m) prediction comes within 0.3 m: after about 2 - 0.8 = 1.2 m.
    assert first.distance == pytest.approx(1.2, abs=0.03)
    assert record.piloted.any() and not record.piloted[0]


def test_start_outside_the_arena_is_refused(empty_arena_sim):
    with pytest.raises(EvdepthInputError, match="cannot start"):
        build_arena(empty_arena_sim, ArenaConfig(start=(7.0, 2.0, 0.0)), height=16, width=20, seed=0)
    with pytest.raises(EvdepthInputError, match="cannot start"):
        build_arena(empty_arena_sim, ArenaConfig(start=(0.1, 2.0, 0.0)), height=16, width=20, seed=0)
    with pytest.raises(EvdepthInputError, match="start_margin"):
        build_arena(empty_arena_sim, ArenaConfig(start_margin=2.5), height=16, width=20, seed=0)


def test_first_order_yaw_response_and_straight_motion():
    drone = DroneConfig(speed=0.5, time_constant=0.1)
    start = DroneState(np.array([1.0, 2.0]), 0.0, 0.0)
    straight = Step(start, 0.0, 0.0, drone, 1.3).state(2.0)
    np.testing.assert_allclose(straight.xy, [2.0, 2.0], atol=1e-12)
    turning = Step(start, 0.0, 1.0, drone, 1.3).state(1.0)
    assert turning.yaw_rate == pytest.approx(1 - math.exp(-10))
    assert turning.heading == pytest.approx(1.0 - 0.1 * (1 - math.exp(-10)))
    # A steady turn at rate r traces a circle of radius v / r: after a quarter turn from rest...
    steady = DroneState(np.zeros(2), 0.0, 1.0)
    end = Step(steady, 0.0, 1.0, drone, 1.3).state(math.pi / 2)
    np.testing.assert_allclose(end.xy, [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(
        predicted_path(steady, math.pi / 2, math.pi / 2, 0.5)[-1], [0.5, 0.5], atol=1e-12
    )


def test_pilot_stops_turns_then_flies_out(empty_arena_sim):
    arena, record = head_on_flight(empty_arena_sim, 6.0)
    j = int(np.argmax(record.piloted))  # the first bin the pilot flies
    # It stops: the position holds over the first piloted bins while the heading turns ...
    np.testing.assert_allclose(record.xy[j + 1], record.xy[j + 20], atol=1e-12)
    assert abs(record.heading[j + 20] - record.heading[j + 1]) > 0.3
    # ... to the freest heading, away from the wall ahead (x = 0): it then flies towards +x.
    k = j + int(np.argmin(record.piloted[j:]))  # hand-back bin
    assert k > j and record.xy[k, 0] > record.xy[j, 0]
    assert math.cos(record.heading[k]) > 0.5


def test_warmup_bins_fly_straight_and_count_for_no_segment(empty_arena_sim):
    """In the warm-up the drone flies straight whatever the controller commands (here a controller that
    steers to the freest of its bins), and the autonomous distance starts counting at its end."""
    arena = build_arena(empty_arena_sim, ArenaConfig(start=(2.0, 1.0, 180.0)), height=16, width=20, seed=0)
    steering = ControllerConfig(goal_gain=1.0, avoid_gain=1.0)
    warmup = 20  # bins, 0.4 s
    setup = FlightSetup(
        empty_arena_sim, steering, DroneConfig(), PilotConfig(), 0.02, 150, warmup_bins=warmup
    )
    record = fly(arena, setup, None, mode="gt", seed=0, keep_data=False)
    assert np.any(np.abs(record.command[: warmup - 1]) > 0.05)  # the controller wanted to turn ...
    np.testing.assert_array_equal(record.heading[: warmup + 1], math.pi)  # ... and the drone flew straight
    assert np.ptp(record.heading[warmup + 1 :]) > 0.01  # then the controller steers
    assert not record.piloted.any()  # it turns away from the wall in time: one segment, to the end
    (segment,) = record.segments
    assert segment.t_start == pytest.approx(warmup * 0.02)
    assert segment.distance == pytest.approx(0.5 * 0.02 * (150 - warmup))
