"""The safety pilot: takes over from GT geometry before the drone comes too close, then hands back.

Every control step (one bin) the pilot predicts the drone's path over ``horizon`` [s] at its current
yaw rate (:func:`~evdepth.fly.dynamics.predicted_path`). If any predicted point, or the drone itself, is
closer than ``distance`` [m] to an obstacle or wall (:meth:`~evdepth.fly.arena.Arena.clearance`), it
**intervenes**, as a human safety pilot would — brake, turn, fly out:

1. **turn**: the drone stops (forward speed 0) and yaws in place towards the escape heading, the heading
   of most free space (:meth:`~evdepth.fly.arena.Arena.free_distance` keeping ``escape_margin`` [m],
   candidates every ``heading_step_deg``; among equals the smallest turn), at a yaw rate of ``align_gain``
   × the heading error, at most ``turn_rate`` [rad/s];
2. **out**: once within half a heading step of it, the drone flies straight along it at cruise speed;
   should the straight path over ``horizon`` come within ``escape_margin`` of something, it turns again
   to a new escape heading.

Each intervention is **classified** by what it avoids (:meth:`SafetyPilot.classify`): the first point of
the drone's position and predicted path inside ``distance`` is an ``obstacle`` intervention if an obstacle is
that close there, else a ``corner`` one if the second-nearest wall is within ``corner_distance`` of it too,
else a ``wall`` one. The paper's GT depth needs the pilot "only when flying into a corner": the study counts
the classes per mode.

It **hands back** once it has held control for at least ``min_bins`` bins, the straight path over
``handback_horizon`` [s] keeps ``distance`` clear, and so does the arc the controller's current command would
fly over ``horizon`` — the take-over test itself, so that the controller is not handed a path the pilot
would take back at once (without it, most short autonomous segments of the first study were the controller
steering straight back; docs/benchmarks.md §7.1). Stopping before turning makes the intervention itself
collision-free: the drone only moves along headings with free space (an earlier pilot that turned at
speed, on a turning circle of v / turn_rate, could sweep into a neighbouring obstacle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from evdepth.checks import check_int, check_positive
from evdepth.errors import input_error
from evdepth.fly.arena import Arena
from evdepth.fly.dynamics import DroneState, predicted_path


@dataclass(frozen=True)
class PilotConfig:
    """The ``pilot`` section of ``evdepth-fly``, a structured config (``conf/__init__.py``; module docstring;
    lengths [m], times [s], rates [rad/s]).

    ``distance`` within ``horizon`` at the current yaw rate is a real near-collision (an earlier 0.4 m
    within 2 s took over from turning drones that were passing). ``align_gain`` [1/s]: yaw rate per radian
    of heading error while turning in place; ``path_step``: time between predicted points [s]; ``ray_step``
    and ``ray_reach``: sampling and reach of the free-space rays [m]; ``corner_distance`` [m]: a wall
    intervention whose other wall is this close is a corner one.
    """

    distance: float = 0.3
    horizon: float = 1.0
    turn_rate: float = 1.5
    align_gain: float = 3.0
    escape_margin: float = 0.3
    handback_horizon: float = 3.0
    min_bins: int = 10
    heading_step_deg: float = 10.0
    path_step: float = 0.1
    ray_step: float = 0.05
    ray_reach: float = 4.0
    corner_distance: float = 1.0

    def __post_init__(self) -> None:
        for name in ("distance", "horizon", "turn_rate", "align_gain", "escape_margin", "handback_horizon"):
            check_positive(f"pilot.{name}", name, getattr(self, name))
        for name in ("heading_step_deg", "path_step", "ray_step", "ray_reach", "corner_distance"):
            check_positive(f"pilot.{name}", name, getattr(self, name))
        check_int("pilot.min_bins", "min_bins", self.min_bins, low=1)
        if self.heading_step_deg > 180:
            raise input_error("pilot.heading_step_deg", "heading_step_deg", "<= 180", self.heading_step_deg)


#: The classes of an intervention (module docstring); the last two are the paper's "flying into a corner".
CAUSE_OBSTACLE, CAUSE_WALL, CAUSE_CORNER = "obstacle", "wall", "corner"
CAUSES = (CAUSE_OBSTACLE, CAUSE_WALL, CAUSE_CORNER)


@dataclass(frozen=True)
class PilotDecision:
    """``command``: the pilot's world yaw-rate command [rad/s] while in control, else None; ``speed``: the
    forward speed [m/s] it flies (None: the drone's cruise speed); ``took_over``: this step started an
    intervention, of class ``cause`` (one of :data:`CAUSES`); ``handed_back``: this step ended one."""

    command: float | None
    speed: float | None = None
    took_over: bool = False
    handed_back: bool = False
    cause: str | None = None


def _wrap(angle: float) -> float:
    """``angle`` [rad] wrapped into [−π, π)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class SafetyPilot:
    """The pilot's state over one flight (module docstring)."""

    def __init__(self, arena: Arena, cfg: PilotConfig, speed: float) -> None:
        self.arena, self.cfg, self.speed = arena, cfg, speed
        self.active = False
        self.turning = False
        self.target = 0.0
        self.bins_in_control = 0
        n = int(round(180 / cfg.heading_step_deg))
        offsets = np.radians(cfg.heading_step_deg) * np.arange(-n, n + 1)
        # The smallest turns first, so that argmax prefers them among equally free headings.
        self.offsets = offsets[np.argsort(np.abs(offsets), kind="stable")]
        self.tolerance = 0.5 * math.radians(cfg.heading_step_deg)

    def _path(self, state: DroneState, horizon: float, straight: bool) -> np.ndarray:
        """(M + 1, 2) the drone's position, then its predicted path over ``horizon`` (at zero yaw rate if
        ``straight``)."""
        probe = DroneState(state.xy, state.heading, 0.0) if straight else state
        path = predicted_path(probe, horizon, self.cfg.path_step, self.speed)
        return np.vstack([state.xy[None, :], path])

    def in_danger(
        self, state: DroneState, horizon: float, straight: bool, margin: float | None = None
    ) -> bool:
        """Whether the drone, or its predicted path over ``horizon`` (at zero yaw rate if ``straight``),
        comes closer than ``margin`` (default ``distance``) to an obstacle or wall."""
        points = self._path(state, horizon, straight)
        return bool(self.arena.clearance(points).min() < (self.cfg.distance if margin is None else margin))

    def classify(self, state: DroneState) -> str:
        """The class (:data:`CAUSES`) of an intervention taken over in ``state`` (module docstring): what
        the first point of the take-over test's path inside ``distance`` comes close to."""
        points = self._path(state, self.cfg.horizon, straight=False)
        inside = np.flatnonzero(self.arena.clearance(points) < self.cfg.distance)
        point = points[inside[0] if inside.size else 0][None, :]
        if self.arena.obstacle_clearance(point)[0] < self.cfg.distance:
            return CAUSE_OBSTACLE
        walls = np.sort(self.arena.wall_clearance(point)[0])
        return CAUSE_CORNER if walls[1] < self.cfg.corner_distance else CAUSE_WALL

    def escape_heading(self, state: DroneState) -> float:
        """The world heading [rad] of most free space keeping ``escape_margin`` (module docstring)."""
        free = self.arena.free_distance(
            state.xy,
            state.heading + self.offsets,
            self.cfg.escape_margin,
            self.cfg.ray_reach,
            self.cfg.ray_step,
        )
        return float(state.heading + self.offsets[int(np.argmax(free))])

    def _turn(self, state: DroneState) -> PilotDecision:
        """Yaw in place towards the target heading; fly out along it once aligned."""
        error = _wrap(self.target - state.heading)
        if self.turning and abs(error) > self.tolerance:
            rate = float(np.clip(self.cfg.align_gain * error, -self.cfg.turn_rate, self.cfg.turn_rate))
            return PilotDecision(rate, speed=0.0)
        self.turning = False
        return PilotDecision(self.cfg.align_gain * error)  # holds the heading while flying out

    def decide(self, state: DroneState, controller_command: float = 0.0) -> PilotDecision:
        """The pilot's decision for the next step from the drone's current state and the controller's world
        yaw-rate command for it [rad/s] (what the drone would fly if handed back)."""
        cfg = self.cfg
        if not self.active:
            if not self.in_danger(state, cfg.horizon, straight=False):
                return PilotDecision(None)
            self.active, self.turning, self.bins_in_control = True, True, 0
            self.target = self.escape_heading(state)
            return replace(self._turn(state), took_over=True, cause=self.classify(state))
        self.bins_in_control += 1
        if not self.turning:
            commanded = DroneState(state.xy, state.heading, controller_command)
            if (
                self.bins_in_control >= cfg.min_bins
                and not self.in_danger(state, cfg.handback_horizon, straight=True)
                and not self.in_danger(commanded, cfg.horizon, straight=False)
            ):
                self.active = False
                return PilotDecision(None, handed_back=True)
            if self.in_danger(state, cfg.horizon, straight=True, margin=cfg.escape_margin):
                self.turning, self.target = True, self.escape_heading(state)
        return self._turn(state)
