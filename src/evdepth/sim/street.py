"""Street layout: a straight street along world x with buildings, parked cars and poles (MVSEC-like).

Cross-section (world y; the street axis at y = room_width / 2): the building lines at street_width / 2
either side of the axis, sidewalks of sidewalk_width inside them with poles (lamp posts, tree trunks)
along their middle, the road between the curbs with cars parked against both curbs. Buildings are boxes
from their facade (the building line plus a random setback) back to the room's side wall, tiling the
whole street with random gaps through which the side walls show as the next row of buildings.

The room's end walls are far facades, its floor the road, its ceiling the sky. The sky is untextured: a
real sky is nearly uniform and gives few events, while a textured ceiling would add far-away texture
whose flow is nearly pure rotation, which real street data lacks. The camera path
(:class:`~evdepth.sim.trajectory.ForwardPath`) drives along +x in the lane ``lane_offset`` from the
axis; :class:`~evdepth.sim.config.SimConfig` checks that the lane keeps ``obstacle_clearance`` from the
parked cars (so from everything). World frame: x, y horizontal, z up (metres).
"""

from __future__ import annotations

import numpy as np

from evdepth.sim.config import SimConfig
from evdepth.sim.placement import Box, Obstacles, Pole, distance, place, require_placed


def _side(rng: np.random.Generator) -> float:
    """-1 (right of travel, low y) or +1 (left), with equal odds."""
    return 1.0 if rng.random() < 0.5 else -1.0


def _buildings(cfg: SimConfig, rng: np.random.Generator) -> list[Box]:
    """Both rows of buildings, each tiling x in [0, room_length] with gaps."""
    axis = cfg.room_width / 2
    boxes = []
    for side in (-1.0, 1.0):
        wall = cfg.room_width if side > 0 else 0.0
        x = 0.0
        while x < cfg.room_length:
            length = min(rng.uniform(cfg.building_length_min, cfg.building_length_max), cfg.room_length - x)
            facade = axis + side * (cfg.street_width / 2 + rng.uniform(0, cfg.building_setback_max))
            height = rng.uniform(cfg.building_height_min, cfg.building_height_max)
            centre = np.array([x + length / 2, (facade + wall) / 2, height / 2])
            boxes.append(Box(centre, np.array([length / 2, abs(wall - facade) / 2, height / 2]), 0.0))
            x += length + rng.uniform(0, cfg.building_gap_max)
    return boxes


def street_obstacles(cfg: SimConfig, path: np.ndarray, rng: np.random.Generator) -> Obstacles:
    """Buildings and parked cars (boxes), then poles; raises EvdepthInputError if too many do not fit.

    Args:
        path: (M, 3) world positions the camera visits (dense samples of its trajectory).
    """
    axis = cfg.room_width / 2
    curb = cfg.street_width / 2 - cfg.sidewalk_width  # distance of either curb from the axis
    car_half = 0.5 * np.array([cfg.car_length, cfg.car_width, cfg.car_height])

    def draw_car() -> Box:
        side = _side(rng)
        x = rng.uniform(car_half[0], cfg.room_length - car_half[0])
        return Box(np.array([x, axis + side * (curb - car_half[1]), car_half[2]]), car_half, 0.0)

    def car_fits(car: Box, parked: list[Box]) -> bool:
        spacing = cfg.car_length + cfg.car_gap_min
        same_side = [other for other in parked if other.centre[1] == car.centre[1]]
        return distance(path, car) >= cfg.obstacle_clearance and all(
            abs(other.centre[0] - car.centre[0]) >= spacing for other in same_side
        )

    def draw_pole() -> Pole:
        side = _side(rng)
        x = rng.uniform(0, cfg.room_length)
        radius = rng.uniform(cfg.pole_radius_min, cfg.pole_radius_max)
        top = rng.uniform(cfg.street_pole_height_min, cfg.street_pole_height_max)
        return Pole(np.array([x, axis + side * (cfg.street_width - cfg.sidewalk_width) / 2]), radius, top)

    def pole_clear(pole: Pole, _kept: list) -> bool:
        return distance(path, pole) >= cfg.obstacle_clearance

    buildings = _buildings(cfg, rng)
    cars, car_failures = place(cfg.street_cars, cfg.placement_attempts, draw_car, car_fits)
    require_placed(cfg, "street_cars", car_failures, "car_gap_min, or lengthen room_length")
    poles, pole_failures = place(cfg.street_poles, cfg.placement_attempts, draw_pole, pole_clear)
    require_placed(cfg, "street_poles", pole_failures, "obstacle_clearance")
    return Obstacles(buildings + cars, poles, car_failures + pole_failures)
