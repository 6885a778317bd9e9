"""Flight-arena layout: textured boxes, panels and poles around a drone's forward path.

The room is the arena (textured walls, floor and ceiling). Obstacles stand on the floor anywhere in the
arena at a distance between ``obstacle_clearance`` and ``obstacle_distance_max`` from the camera path
(known before they are placed), so the drone never hits one and every obstacle is near enough to be
seen; their footprints (bounding circles on the floor) do not overlap. Boxes (``n_boxes``) and panels
(``flight_panels``, thin boxes) get a random yaw; poles (``n_poles``) reach the ceiling. World frame:
x, y horizontal, z up (metres).
"""

from __future__ import annotations

import numpy as np

from evdepth.sim.config import SimConfig
from evdepth.sim.placement import Box, Obstacles, Pole, apart, distance, place, require_placed

_HINT = "enlarge room_length / room_width or obstacle_distance_max, or shrink the obstacles or the clearance"


def flight_obstacles(
    cfg: SimConfig, path: np.ndarray, rng: np.random.Generator, gap: float = 0.0
) -> Obstacles:
    """Boxes, then panels, then poles of one arena; raises EvdepthInputError if too many do not fit.

    Args:
        path: (M, 3) world positions the camera visits (dense samples of its trajectory).
        gap: the least gap [m] between two footprints and between a footprint and a wall (0: footprints do
            not overlap and stay inside the arena), the gaps a closed-loop drone flies through
            (:mod:`evdepth.fly.arena`).
    """
    room = np.array([cfg.room_length, cfg.room_width, cfg.room_height])

    def standing(half: np.ndarray, yaw: float) -> Box:
        """A box of half extents ``half`` at a random place on the floor, inside the arena."""
        reach = np.hypot(half[0], half[1]) + gap
        xy = rng.uniform(np.minimum(reach, room[:2] / 2), np.maximum(room[:2] - reach, room[:2] / 2))
        return Box(np.array([xy[0], xy[1], half[2]]), half, yaw)

    def draw_box() -> Box:
        half = 0.5 * np.array(
            [
                rng.uniform(cfg.box_size_min, cfg.box_size_max),
                rng.uniform(cfg.box_size_min, cfg.box_size_max),
                rng.uniform(cfg.box_height_min, min(cfg.box_height_max, room[2])),
            ]
        )
        return standing(half, rng.uniform(0, np.pi / 2))

    def draw_panel() -> Box:
        half = 0.5 * np.array(
            [
                rng.uniform(cfg.panel_width_min, cfg.panel_width_max),
                cfg.panel_thickness,
                rng.uniform(cfg.panel_height_min, min(cfg.panel_height_max, room[2])),
            ]
        )
        return standing(half, rng.uniform(0, np.pi))

    def draw_pole() -> Pole:
        r = rng.uniform(cfg.pole_radius_min, cfg.pole_radius_max)
        return Pole(rng.uniform(r + gap, room[:2] - r - gap), r, room[2])

    placed: list[Box | Pole] = []

    def fits(obstacle: Box | Pole, kept: list) -> bool:
        return cfg.obstacle_clearance <= distance(path, obstacle) <= cfg.obstacle_distance_max and apart(
            obstacle, placed + kept, gap
        )

    failures = 0
    for count_field, draw in (("n_boxes", draw_box), ("flight_panels", draw_panel), ("n_poles", draw_pole)):
        kept, left_out = place(getattr(cfg, count_field), cfg.placement_attempts, draw, fits)
        require_placed(cfg, count_field, left_out, _HINT)
        placed += kept
        failures += left_out
    boxes = [obstacle for obstacle in placed if isinstance(obstacle, Box)]
    poles = [obstacle for obstacle in placed if isinstance(obstacle, Pole)]
    return Obstacles(boxes, poles, failures)
