"""The drone's motion in closed loop: constant forward speed and height, a first-order yaw response.

State: horizontal position (x, y) [m], heading ψ [rad] (world yaw, counter-clockwise from +x) and world
yaw rate r = dψ/dt [rad/s]. A yaw-rate command c (world convention, counter-clockwise; the controller's
right-positive ψ̇ becomes c = −ψ̇) held over a step of length Δ is followed through the first-order
response dr/dt = (c − r) / τ:

    r(s) = c + (r0 − c) e^{−s/τ},   ψ(s) = ψ0 + c s + (r0 − c) τ (1 − e^{−s/τ}),

and the position integrates v (cos ψ, sin ψ) by Gauss–Legendre quadrature (exact to float rounding for
the smooth ψ of one step). The camera looks along the heading, tilted by ``pitch`` (> 0 down), level
(no bank), at the fixed height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evdepth.checks import check_number, check_positive
from evdepth.sim.rigid import camera_rotation, make_pose

# Gauss-Legendre nodes of the position integral within one step.
_QUADRATURE_NODES = 8
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(_QUADRATURE_NODES)


@dataclass(frozen=True)
class DroneConfig:
    """The ``drone`` block of ``conf/fly.yaml``: ``speed`` [m/s], yaw ``time_constant`` τ [s],
    collision ``radius`` [m], camera ``pitch_deg`` [deg] (> 0 looks down)."""

    speed: float = 0.5
    time_constant: float = 0.1
    radius: float = 0.15
    pitch_deg: float = 0.0

    def __post_init__(self) -> None:
        check_positive("drone.speed", "speed", self.speed)
        check_positive("drone.time_constant", "time_constant", self.time_constant)
        check_number("drone.radius", "radius", self.radius, low=0)
        check_number("drone.pitch_deg", "pitch_deg", self.pitch_deg, low=-90, high=90)


@dataclass(frozen=True)
class DroneState:
    """Position ``xy`` (2,) [m], ``heading`` ψ [rad], world ``yaw_rate`` [rad/s] (counter-clockwise)."""

    xy: np.ndarray
    heading: float
    yaw_rate: float


@dataclass(frozen=True)
class Step:
    """One step of the motion from ``start`` at time ``t0`` [s] under the world yaw-rate ``command``, at
    forward ``speed`` [m/s] (None: the drone's cruise speed; the safety pilot stops the drone to turn)."""

    start: DroneState
    t0: float
    command: float
    drone: DroneConfig
    height: float
    speed: float | None = None

    def heading(self, s: np.ndarray | float) -> np.ndarray | float:
        """ψ [rad] ``s`` [s] after the step's start."""
        tau, c, r0 = self.drone.time_constant, self.command, self.start.yaw_rate
        return self.start.heading + c * s + (r0 - c) * tau * (1 - np.exp(-np.asarray(s) / tau))

    def state(self, t: float) -> DroneState:
        """The state at absolute time ``t`` (t0 <= t)."""
        s = t - self.t0
        tau, c, r0 = self.drone.time_constant, self.command, self.start.yaw_rate
        u = 0.5 * s * (_NODES + 1)
        psi = self.heading(u)
        weights = 0.5 * s * _WEIGHTS
        speed = self.drone.speed if self.speed is None else self.speed
        xy = self.start.xy + speed * np.array([weights @ np.cos(psi), weights @ np.sin(psi)])
        return DroneState(xy, float(self.heading(s)), float(c + (r0 - c) * math.exp(-s / tau)))

    def pose(self, t: float) -> np.ndarray:
        """Camera-to-world pose (4, 4) at absolute time ``t``."""
        return camera_pose(self.state(t), self.height, self.drone.pitch_deg)


def camera_pose(state: DroneState, height: float, pitch_deg: float) -> np.ndarray:
    """Camera-to-world pose (4, 4) of the drone in ``state`` at ``height`` [m], tilted ``pitch_deg``."""
    rotation = camera_rotation(state.heading, math.radians(pitch_deg), 0.0)
    return make_pose(rotation, np.array([state.xy[0], state.xy[1], height]))


def predicted_path(state: DroneState, horizon: float, step: float, speed: float) -> np.ndarray:
    """(M, 2) positions [m] over ``horizon`` [s] every ``step`` [s] if the yaw rate stayed as it is now
    (a circular arc; a straight line at zero yaw rate), the current position excluded."""
    s = np.arange(step, horizon + step / 2, step)
    r = state.yaw_rate
    if abs(r) < 1e-9:
        offset = speed * s[:, None] * np.array([math.cos(state.heading), math.sin(state.heading)])
    else:
        psi = state.heading + r * s
        offset = (speed / r) * np.stack(
            [np.sin(psi) - math.sin(state.heading), math.cos(state.heading) - np.cos(psi)], axis=1
        )
    return state.xy + offset
