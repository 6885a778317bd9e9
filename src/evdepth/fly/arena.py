"""The randomised obstacle arena of one closed-loop flight, and its GT geometry queries.

Built from the project's flight world (:mod:`evdepth.sim.flight_arena`, a ``flight_*`` scene of
``dataset.sim``): the drone's start is drawn first (uniformly, ``start_margin`` from the walls, any
heading), then the obstacles are placed by the simulator's own layout, kept ``obstacle_clearance`` clear
of the first ``start_clear`` metres straight ahead (the only path known before the flight) and anywhere
else in the arena up to ``obstacle_distance_max`` from it, and ``obstacle_gap`` from each other and from
the walls (the gaps a drone can fly through). The renderer and texture are the simulator's.

World frame (as :mod:`evdepth.sim`): x, y horizontal, z up [m]; the room is [0, L] x [0, W] x [0, H].
A heading ψ [rad] is the world yaw, counter-clockwise from +x (a left turn increases it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from evdepth.checks import check_number, check_positive
from evdepth.errors import input_error
from evdepth.sim.camera import pinhole_intrinsics
from evdepth.sim.config import SimConfig
from evdepth.sim.placement import Box, distance_to_box, distance_to_pole
from evdepth.sim.render import Renderer
from evdepth.sim.scene import Scene, build_scene
from evdepth.sim.textures import MipTexture, make_texture

_SOURCE = "arena"
# Samples per metre of the straight start segment the obstacles are kept clear of.
_START_SAMPLES_PER_M = 50


@dataclass(frozen=True)
class ArenaConfig:
    """The ``arena`` block of ``conf/fly.yaml``.

    Attributes:
        start: null (drawn per flight) or [x [m], y [m], heading [deg]] for every flight.
        start_margin: distance [m] of a drawn start from the walls.
        start_clear: length [m] of the straight segment ahead of the start kept free of obstacles.
        height: flight height above the floor [m] (constant).
        obstacle_gap: the least gap [m] between two obstacles' footprints (bounding circles on the floor)
            and between a footprint and a wall, kept by the simulator's placement (0: any layout).
    """

    start: tuple[float, float, float] | None = None
    start_margin: float = 1.0
    start_clear: float = 1.5
    height: float = 1.3
    obstacle_gap: float = 0.0

    def __post_init__(self) -> None:
        if self.start is not None:
            if isinstance(self.start, str) or len(self.start) != 3:
                raise input_error(f"{_SOURCE}.start", "start", "null or [x m, y m, heading deg]", self.start)
            for name, value in zip(("x", "y", "heading_deg"), self.start, strict=True):
                check_number(f"{_SOURCE}.start", name, value)
        check_number(f"{_SOURCE}.start_margin", "start_margin", self.start_margin, low=0)
        check_number(f"{_SOURCE}.start_clear", "start_clear", self.start_clear, low=0)
        check_positive(f"{_SOURCE}.height", "height", self.height)
        check_number(f"{_SOURCE}.obstacle_gap", "obstacle_gap", self.obstacle_gap, low=0)


@dataclass
class Arena:
    """One seeded arena: the scene, its renderer, intrinsics K (3, 3) and the drone's start."""

    scene: Scene
    renderer: Renderer
    K: np.ndarray
    start_xy: np.ndarray  # (2,) [m]
    start_heading: float  # rad, world yaw
    height: float  # m, flight height
    obstacles: list = field(init=False, repr=False)  # the scene's obstacles (Box | Pole), built once

    def __post_init__(self) -> None:
        self.obstacles = self.scene.obstacles()

    def wall_clearance(self, xy: np.ndarray) -> np.ndarray:
        """(M, 2) distance [m] from points ``xy`` (M, 2) to the walls, per axis: column 0 the nearer of the
        walls x = 0 and x = L, column 1 of y = 0 and y = W (negative beyond a wall)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        room = self.scene.room
        return np.column_stack(
            [np.minimum(xy[:, 0], room[0] - xy[:, 0]), np.minimum(xy[:, 1], room[1] - xy[:, 1])]
        )

    def obstacle_clearance(self, xy: np.ndarray) -> np.ndarray:
        """(M,) distance [m] from points ``xy`` (M, 2) at flight height to the nearest obstacle (inf without
        obstacles; 0 inside one). Obstacles lower than the flight height count by their 3-D distance (the
        drone may pass above)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        points = np.column_stack([xy, np.full(len(xy), self.height)])
        nearest = np.full(len(xy), np.inf)
        for obstacle in self.obstacles:
            if isinstance(obstacle, Box):
                gap = distance_to_box(points, obstacle.centre, obstacle.half, obstacle.yaw)
            else:
                gap = distance_to_pole(points, obstacle)
            nearest = np.minimum(nearest, gap)
        return np.maximum(nearest, 0.0)

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """(M,) distance [m] from points ``xy`` (M, 2) at flight height to the nearest obstacle or wall
        (0 inside an obstacle or beyond a wall; :meth:`obstacle_clearance`, :meth:`wall_clearance`)."""
        walls = self.wall_clearance(xy).min(axis=1)
        return np.maximum(np.minimum(walls, self.obstacle_clearance(xy)), 0.0)

    def free_distance(self, xy: np.ndarray, headings: np.ndarray, margin: float, reach: float, step: float):
        """(A,) how far [m] (up to ``reach``) the drone can go straight from ``xy`` (2,) along each heading
        (A,) [rad] keeping ``margin`` [m] clearance, sampled every ``step`` [m]."""
        s = np.arange(step, reach + step / 2, step)
        ray = np.stack([np.cos(headings), np.sin(headings)], axis=-1)  # (A, 2)
        points = xy[None, None, :] + s[None, :, None] * ray[:, None, :]  # (A, S, 2)
        blocked = self.clearance(points.reshape(-1, 2)).reshape(len(headings), len(s)) < margin
        first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), len(s))
        return np.concatenate([[0.0], s])[first]


def build_arena(sim: SimConfig, cfg: ArenaConfig, *, height: int, width: int, seed: int) -> Arena:
    """The arena of flight ``seed`` for a camera of ``height`` x ``width`` px (module docstring).

    Raises:
        EvdepthInputError: a scene that is not a flight arena, an arena too small for ``start_margin``, a
            configured start outside the arena or closer to an obstacle than ``obstacle_clearance``, or
            obstacles that do not fit (the simulator's error).
    """
    if sim.layout != "flight":
        raise input_error(
            "dataset.sim", "scene", "a flight arena (flight_noise, flight_blobs, ...)", sim.scene
        )
    rng = np.random.default_rng(seed)
    room = np.array([sim.room_length, sim.room_width])
    if not 0 < cfg.height < sim.room_height:
        raise input_error(
            f"{_SOURCE}.height", "height", f"in (0, room_height = {sim.room_height}) m", cfg.height
        )
    if cfg.start is None:
        if np.any(room <= 2 * cfg.start_margin):
            raise input_error(
                f"{_SOURCE}.start_margin",
                "start_margin",
                f"less than half the arena ({sim.room_length} x {sim.room_width} m): the drone cannot start",
                cfg.start_margin,
            )
        start_xy = rng.uniform(cfg.start_margin, room - cfg.start_margin)
        heading = float(rng.uniform(-math.pi, math.pi))
    else:
        start_xy = np.array(cfg.start[:2], dtype=np.float64)
        heading = math.radians(float(cfg.start[2]))
        if np.any(start_xy <= 0) or np.any(start_xy >= room):
            raise input_error(
                f"{_SOURCE}.start",
                "start",
                f"a point inside the {sim.room_length} x {sim.room_width} m arena: the drone cannot start",
                list(cfg.start),
            )
    ahead = np.arange(0.0, cfg.start_clear + 1e-9, 1.0 / _START_SAMPLES_PER_M)
    path_xy = start_xy + ahead[:, None] * np.array([math.cos(heading), math.sin(heading)])
    path = np.column_stack([path_xy, np.full(len(ahead), cfg.height)])
    scene = build_scene(sim, path, rng, cfg.obstacle_gap)
    K = pinhole_intrinsics(height, width, sim.fov_deg)
    texture = MipTexture(make_texture(sim.texture_family, sim, rng))
    arena = Arena(scene, Renderer(scene, texture, K, height, width, sim), K, start_xy, heading, cfg.height)
    gap = float(arena.clearance(start_xy)[0])
    if gap < sim.obstacle_clearance:
        raise input_error(
            f"{_SOURCE}.start",
            "start",
            f"a start at least obstacle_clearance = {sim.obstacle_clearance} m from walls and obstacles "
            "(the drone cannot start here)",
            f"{[round(float(v), 3) for v in start_xy]} with {gap:.3f} m clearance",
        )
    return arena
