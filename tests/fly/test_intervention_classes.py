"""The safety pilot's intervention classes on scripted flights: a wall, a corner and an obstacle approach."""

import numpy as np
import pytest

import evdepth.sim.flight_arena
from evdepth.fly.arena import ArenaConfig, build_arena
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.dynamics import DroneConfig
from evdepth.fly.pilot import CAUSE_CORNER, CAUSE_OBSTACLE, CAUSE_WALL, PilotConfig
from evdepth.fly.report import segment_rows, summarise
from evdepth.fly.simulator import FlightSetup, fly
from evdepth.sim.placement import Obstacles, Pole

BLIND = ControllerConfig(goal_gain=0.0, avoid_gain=0.0)  # the controller never turns: straight approaches


def first_intervention(sim, start, seconds=3.0):
    """The first intervention of a straight flight from ``start`` = (x, y, heading deg)."""
    arena = build_arena(sim, ArenaConfig(start=start, start_clear=0.0), height=16, width=20, seed=0)
    setup = FlightSetup(sim, BLIND, DroneConfig(), PilotConfig(), 0.02, round(seconds / 0.02))
    record = fly(arena, setup, None, mode="gt", seed=0, keep_data=False)
    return arena, record, record.interventions[0]


def test_wall_approach_is_a_wall_intervention(empty_arena_sim):
    # Mid-wall of the 6 x 4 m arena: the side walls y = 0 and y = 4 are 2 m away from the x = 0 wall's point.
    _, record, first = first_intervention(empty_arena_sim, (2.0, 2.0, 180.0))
    assert first.cause == CAUSE_WALL
    assert summarise("gt", [record]).at_wall == len(record.interventions) >= 1
    assert segment_rows([record])[0]["cause"] == CAUSE_WALL


def test_corner_approach_is_a_corner_intervention(empty_arena_sim):
    # Along the y = 0.6 line into the x = 0 wall: the y = 0 wall is 0.6 m away (< corner_distance, 1 m).
    _, _, first = first_intervention(empty_arena_sim, (2.0, 0.6, 180.0))
    assert first.cause == CAUSE_CORNER
    # 1.2 m from the side wall is a wall, not a corner.
    _, _, first = first_intervention(empty_arena_sim, (2.0, 1.2, 180.0))
    assert first.cause == CAUSE_WALL


@pytest.fixture
def one_pole(monkeypatch):
    """The flight layout places one pole (radius 0.2 m, floor to ceiling) at (3, 2) in every arena."""

    def layout(cfg, path, rng, gap=0.0):
        return Obstacles([], [Pole(np.array([3.0, 2.0]), 0.2, cfg.room_height)], 0)

    monkeypatch.setattr(evdepth.sim.flight_arena, "flight_obstacles", layout)


def test_obstacle_approach_is_an_obstacle_intervention(empty_arena_sim, one_pole):
    # Heading +x at the pole from 1.5 m before its surface; the x = 6 wall lies 2.8 m behind the pole.
    arena, record, first = first_intervention(empty_arena_sim, (1.3, 2.0, 0.0))
    assert arena.obstacle_clearance(np.array([[1.3, 2.0]]))[0] == pytest.approx(1.5)
    assert first.cause == CAUSE_OBSTACLE
    # Taken over where the 0.5 m prediction comes within 0.3 m of the pole: after about 1.5 - 0.8 = 0.7 m.
    assert first.distance == pytest.approx(0.7, abs=0.03)
    assert record.collisions == 0
    summary = summarise("gt", [record])
    assert summary.by_obstacle >= 1 and summary.by_obstacle + summary.at_wall + summary.at_corner == len(
        record.interventions
    )


def test_obstacle_beside_the_path_does_not_trigger(empty_arena_sim, one_pole):
    # Flying +x along y = 1.0: the pole's surface passes 0.8 m to the side (> 0.3 m): the first
    # intervention is the wall ahead, not the pole.
    _, _, first = first_intervention(empty_arena_sim, (1.0, 1.0, 0.0), seconds=12.0)
    assert first.cause in (CAUSE_WALL, CAUSE_CORNER)
    assert first.distance > 3.0
