"""Obstacles of the synthetic world and their placement clear of a known camera path.

World frame: x, y horizontal, z up (metres). A :class:`Box` stands rotated about world z; a :class:`Pole`
is a vertical cylinder from the floor up to its top. A layout draws random candidates and keeps those
its rule accepts, a bounded number of draws each (:func:`place`). Room and forest layouts count the
obstacles left out; flight and street layouts treat too many of them as a configuration error naming the
field to change (:func:`require_placed`), never an endless loop or a silently empty scene.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from evdepth.errors import input_error
from evdepth.sim.config import SimConfig

Candidate = TypeVar("Candidate")


@dataclass
class Box:
    """A box: ``centre`` (3,) [m], ``half`` (3,) half extents in box coordinates [m], yaw about z [rad]."""

    centre: np.ndarray
    half: np.ndarray
    yaw: float


@dataclass
class Pole:
    """A vertical cylinder: axis at ``xy`` (2,) [m], ``radius`` [m], from the floor up to z = ``top`` [m]."""

    xy: np.ndarray
    radius: float
    top: float


@dataclass
class Obstacles:
    """What a layout placed, in scene order, and how many obstacles it left out."""

    boxes: list[Box] = field(default_factory=list)
    poles: list[Pole] = field(default_factory=list)
    n_failures: int = 0


def yaw_matrix(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` [rad] about world z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def distance_to_box(points: np.ndarray, centre: np.ndarray, half: np.ndarray, yaw: float) -> np.ndarray:
    """(M,) Euclidean distance [m] of ``points`` (M, 3) to a box (0 inside)."""
    local = (points - centre) @ yaw_matrix(yaw)
    outside = np.maximum(np.abs(local) - half, 0.0)
    return np.linalg.norm(outside, axis=-1)


def distance_to_pole(points: np.ndarray, pole: Pole) -> np.ndarray:
    """(M,) Euclidean distance [m] of ``points`` (M, 3) to a pole (0 inside), its top included."""
    radial = np.maximum(np.hypot(*(points[:, :2] - pole.xy).T) - pole.radius, 0.0)
    above = np.maximum(points[:, 2] - pole.top, 0.0)
    return np.hypot(radial, above)


def distance(points: np.ndarray, obstacle: Box | Pole) -> float:
    """Smallest distance [m] between ``points`` (M, 3) (e.g. samples of the camera path) and an obstacle."""
    if isinstance(obstacle, Box):
        return float(distance_to_box(points, obstacle.centre, obstacle.half, obstacle.yaw).min())
    return float(distance_to_pole(points, obstacle).min())


def footprint(obstacle: Box | Pole) -> tuple[np.ndarray, float]:
    """The obstacle's bounding circle on the floor: (centre (2,) [m], radius [m])."""
    if isinstance(obstacle, Box):
        return obstacle.centre[:2], float(np.hypot(obstacle.half[0], obstacle.half[1]))
    return obstacle.xy, obstacle.radius


def apart(obstacle: Box | Pole, others: list[Box | Pole], gap: float = 0.0) -> bool:
    """Whether the obstacle's footprint keeps ``gap`` [m] from every one of the ``others``' footprints
    (0: overlaps none)."""
    centre, radius = footprint(obstacle)
    for other in others:
        other_centre, other_radius = footprint(other)
        if np.hypot(*(centre - other_centre)) < radius + other_radius + gap:
            return False
    return True


def place(
    count: int,
    attempts: int,
    draw: Callable[[], Candidate],
    accept: Callable[[Candidate, list[Candidate]], bool],
) -> tuple[list[Candidate], int]:
    """Up to ``count`` candidates, ``attempts`` draws each; return (the kept ones, how many were left out).

    ``draw()`` makes a random candidate; ``accept(candidate, kept_so_far)`` decides whether it is kept.
    """
    kept: list[Candidate] = []
    for _ in range(count):
        for _attempt in range(attempts):
            candidate = draw()
            if accept(candidate, kept):
                kept.append(candidate)
                break
    return kept, count - len(kept)


def require_placed(cfg: SimConfig, count_field: str, failures: int, hint: str) -> None:
    """Raise EvdepthInputError naming ``count_field`` if more than ``cfg.max_unplaced_fraction`` of its
    ``cfg.<count_field>`` obstacles were left out; ``hint`` says what else to change."""
    count = getattr(cfg, count_field)
    if failures > cfg.max_unplaced_fraction * count:
        raise input_error(
            "SimConfig",
            count_field,
            f"obstacles that fit: at most max_unplaced_fraction = {cfg.max_unplaced_fraction} of them left "
            f"out after placement_attempts = {cfg.placement_attempts} draws each (lower {count_field} or "
            f"{hint})",
            f"{failures} of {count} could not be placed",
        )
