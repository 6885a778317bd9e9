"""Smooth camera trajectories of the synthetic world, evaluable at any continuous time.

Every trajectory is a closed-form function of t (sums of sinusoids), so events, renders and the ground
truth at bin edges all see exactly the same camera. ``pose(t)`` is the camera-to-world transform (4, 4).
Motions: ``random6dof`` (hand-held-like, anywhere in the room), ``drone`` (a closed loop at constant
height) and ``forward`` (a drone or a car going ahead along a gently meandering line, constant height).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evdepth.errors import input_error
from evdepth.sim.config import SimConfig
from evdepth.sim.rigid import camera_rotation, make_pose

GRAVITY = 9.81  # m/s^2, for the bank angle of coordinated turns
# Samples per second of a forward path checked against the walls when choosing where it starts.
_FIT_SAMPLES_PER_S = 200


@dataclass
class SinusoidSum:
    """f(t) = offset + sum_k amplitude_k sin(2 pi freq_k t + phase_k), for several channels at once.

    ``amplitude``, ``freq`` [Hz], ``phase`` [rad]: (channels, k); ``offset``: (channels,).
    """

    offset: np.ndarray
    amplitude: np.ndarray
    freq: np.ndarray
    phase: np.ndarray

    def __call__(self, t: float) -> np.ndarray:
        return self.offset + (self.amplitude * np.sin(2 * np.pi * self.freq * t + self.phase)).sum(-1)

    def derivative(self, t: float, order: int) -> np.ndarray:
        """(channels,) the ``order``-th time derivative at t (order >= 1)."""
        w = 2 * np.pi * self.freq
        return (self.amplitude * w**order * np.sin(w * t + self.phase + order * np.pi / 2)).sum(-1)

    def rms_rate_sq(self) -> np.ndarray:
        """(channels,) mean square of the time derivative."""
        return 0.5 * ((self.amplitude * 2 * np.pi * self.freq) ** 2).sum(-1)


@dataclass
class Random6DoF:
    """Smooth random 6-DoF motion: position and (yaw, pitch, roll) are sums of low-frequency sinusoids."""

    position: SinusoidSum  # 3 channels, world x, y, z [m]
    attitude: SinusoidSum  # 3 channels, yaw, pitch, roll [rad]

    def pose(self, t: float) -> np.ndarray:
        yaw, pitch, roll = self.attitude(t)
        return make_pose(camera_rotation(yaw, pitch, roll), self.position(t))

    def positions(self, times: np.ndarray) -> np.ndarray:
        return np.array([self.position(t) for t in times])


@dataclass
class DroneLoop:
    """Forward flight at constant height along a smooth closed loop, looking along the velocity.

    Horizontal path c(s) = centre + (A cos s + sum_h ax_h cos(h s + px_h),
    B sin s + sum_h ay_h sin(h s + py_h)), s = s0 + rate t. The camera yaws with the path tangent,
    pitches by a fixed tilt and banks into turns.
    """

    centre: np.ndarray  # (2,)
    semi_axes: np.ndarray  # (2,) A, B [m]
    harmonics: np.ndarray  # (h,) harmonic orders
    coef: np.ndarray  # (2, h) amplitudes [m]
    phase: np.ndarray  # (2, h) [rad]
    s0: float
    rate: float  # rad/s of the loop parameter (sign = direction)
    height: float
    pitch: float  # rad
    bank_gain: float

    def _derivatives(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = self.harmonics
        arg = h * s + self.phase
        A, B = self.semi_axes
        pos = np.array(
            [
                A * np.cos(s) + (self.coef[0] * np.cos(arg[0])).sum(),
                B * np.sin(s) + (self.coef[1] * np.sin(arg[1])).sum(),
            ]
        )
        d1 = np.array(
            [
                -A * np.sin(s) - (h * self.coef[0] * np.sin(arg[0])).sum(),
                B * np.cos(s) + (h * self.coef[1] * np.cos(arg[1])).sum(),
            ]
        )
        d2 = np.array(
            [
                -A * np.cos(s) - (h * h * self.coef[0] * np.cos(arg[0])).sum(),
                -B * np.sin(s) - (h * h * self.coef[1] * np.sin(arg[1])).sum(),
            ]
        )
        return self.centre + pos, d1, d2

    def pose(self, t: float) -> np.ndarray:
        s = self.s0 + self.rate * t
        xy, d1, d2 = self._derivatives(s)
        heading = -d1 if self.rate < 0 else d1  # direction of flight
        yaw = math.atan2(heading[1], heading[0])
        yaw_rate = self.rate * (d1[0] * d2[1] - d1[1] * d2[0]) / (d1 @ d1)
        speed = abs(self.rate) * math.sqrt(d1 @ d1)
        # A left turn (yaw_rate > 0) banks left, i.e. negative roll.
        roll = -self.bank_gain * math.atan(speed * yaw_rate / GRAVITY)
        return make_pose(camera_rotation(yaw, self.pitch, roll), np.array([xy[0], xy[1], self.height]))

    def positions(self, times: np.ndarray) -> np.ndarray:
        return np.array([self.pose(t)[:3, 3] for t in times])


@dataclass
class ForwardPath:
    """Forward motion at constant height along a gently meandering line, looking where it goes.

    Horizontal position p(t) = start + speed t h + w(t) n: the line's heading h = (cos yaw0, sin yaw0),
    its left normal n = (-sin yaw0, cos yaw0), the lateral offset w(t) [m] a sum of sinusoids. The camera
    yaws with the velocity, pitches by a fixed tilt plus a small oscillation and rolls into turns (gain
    times the coordinated-turn bank angle) plus a small oscillation.
    """

    start: np.ndarray  # (3,) world position of the line at t = 0 [m]; z is the constant height
    yaw0: float  # rad, heading of the line about world z (0 = +x)
    speed: float  # m/s along the line
    lateral: SinusoidSum  # 1 channel: w(t) [m]
    wobble: SinusoidSum  # 2 channels: extra pitch, extra roll [rad]
    pitch: float  # rad, camera tilt (> 0 looks down)
    bank_gain: float

    def pose(self, t: float) -> np.ndarray:
        w = self.lateral(t)[0]
        w1 = self.lateral.derivative(t, 1)[0]
        w2 = self.lateral.derivative(t, 2)[0]
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        along = self.speed * t
        position = self.start + np.array([along * c - w * s, along * s + w * c, 0.0])
        yaw = self.yaw0 + math.atan2(w1, self.speed)
        yaw_rate = self.speed * w2 / (self.speed**2 + w1**2)
        # A left turn (yaw_rate > 0) banks left, i.e. negative roll.
        bank = -self.bank_gain * math.atan(math.hypot(self.speed, w1) * yaw_rate / GRAVITY)
        pitch_wobble, roll_wobble = self.wobble(t)
        return make_pose(camera_rotation(yaw, self.pitch + pitch_wobble, bank + roll_wobble), position)

    def positions(self, times: np.ndarray) -> np.ndarray:
        return np.array([self.pose(t)[:3, 3] for t in times])


Trajectory = Random6DoF | DroneLoop | ForwardPath


def _random6dof(cfg: SimConfig, rng: np.random.Generator) -> Random6DoF:
    k = cfg.motion_components
    room = np.array([cfg.room_length, cfg.room_width, cfg.room_height])
    room_half_free = (room - 2 * cfg.wall_margin) / 2

    def sinusoids(weights: np.ndarray) -> SinusoidSum:
        n = weights.shape[0]
        return SinusoidSum(
            np.zeros(n),
            weights[:, None] * rng.standard_normal((n, k)),
            rng.uniform(cfg.motion_freq_min, cfg.motion_freq_max, (n, k)),
            rng.uniform(0, 2 * np.pi, (n, k)),
        )

    # Vertical motion is weaker than horizontal, like a hand-held or flying camera.
    position = sinusoids(np.array([1.0, 1.0, 0.3]))
    rms = math.sqrt(position.rms_rate_sq().sum())
    position.amplitude *= cfg.linear_speed / rms if rms > 0 else 0.0
    # Keep the whole path inside the room, shrinking an axis's amplitudes (and speed) where necessary.
    reach = np.abs(position.amplitude).sum(-1)
    shrink = np.minimum(1.0, room_half_free / np.maximum(reach, 1e-12))
    position.amplitude *= shrink[:, None]
    reach = reach * shrink
    position.offset = rng.uniform(cfg.wall_margin + reach, room - cfg.wall_margin - reach)

    attitude = sinusoids(np.array([1.0, 0.4, 0.3]))
    rms = math.sqrt(attitude.rms_rate_sq().sum())
    attitude.amplitude *= cfg.angular_speed / rms if rms > 0 else 0.0
    bounds = np.radians([np.inf, cfg.max_pitch_deg, cfg.max_roll_deg])
    reach = np.abs(attitude.amplitude).sum(-1)
    attitude.amplitude *= np.minimum(1.0, bounds / np.maximum(reach, 1e-12))[:, None]
    attitude.offset = np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0])
    return Random6DoF(position, attitude)


def _drone(cfg: SimConfig, rng: np.random.Generator) -> DroneLoop:
    half_free = np.array([cfg.room_length, cfg.room_width]) / 2 - cfg.wall_margin
    semi = rng.uniform(0.6, 1.0, 2) * half_free
    harmonics = np.array([2.0, 3.0])
    coef = cfg.drone_wobble * semi.min() * rng.uniform(-1, 1, (2, 2)) / harmonics
    # Scale each axis so that the loop (ellipse plus harmonics) stays inside the free space.
    extent = semi + np.abs(coef).sum(-1)
    scale = np.minimum(1.0, half_free / extent)
    semi, coef = semi * scale, coef * scale[:, None]
    loop = DroneLoop(
        centre=np.array([cfg.room_length, cfg.room_width]) / 2,
        semi_axes=semi,
        harmonics=harmonics,
        coef=coef,
        phase=rng.uniform(0, 2 * np.pi, (2, 2)),
        s0=rng.uniform(0, 2 * np.pi),
        rate=1.0,
        height=cfg.drone_height,
        pitch=math.radians(cfg.drone_pitch_deg),
        bank_gain=cfg.drone_bank_gain,
    )
    s = np.linspace(0, 2 * np.pi, 721)[:-1]
    mean_tangent = np.mean([np.linalg.norm(loop._derivatives(v)[1]) for v in s])
    loop.rate = float(rng.choice([-1.0, 1.0]) * cfg.drone_speed / mean_tangent)
    return loop


def _bounded_sinusoids(cfg: SimConfig, rng: np.random.Generator, bound: np.ndarray) -> SinusoidSum:
    """Zero-mean sums of ``motion_components`` sinusoids whose amplitudes add up to ``bound`` (channels,)."""
    n, k = bound.shape[0], cfg.motion_components
    amplitude = rng.standard_normal((n, k))
    amplitude *= (bound / np.maximum(np.abs(amplitude).sum(-1), np.finfo(float).tiny))[:, None]
    freq = rng.uniform(cfg.motion_freq_min, cfg.motion_freq_max, (n, k))
    return SinusoidSum(np.zeros(n), amplitude, freq, rng.uniform(0, 2 * np.pi, (n, k)))


def _forward(cfg: SimConfig, rng: np.random.Generator, duration: float) -> ForwardPath:
    """A forward path that stays ``wall_margin`` inside the room over [0, duration].

    Street layouts drive along the street (+x) in the lane ``lane_offset`` from its axis; other layouts
    start anywhere, in any direction, where the whole path fits (``placement_attempts`` tries).
    """
    speed = rng.uniform(cfg.forward_speed_min, cfg.forward_speed_max)
    lateral = _bounded_sinusoids(cfg, rng, np.array([cfg.forward_lateral_max]))
    # |yaw rate| = speed |w''| / (speed^2 + w'^2) <= |w''| / speed <= sum |a| (2 pi f)^2 / speed.
    turn = float((np.abs(lateral.amplitude) * (2 * np.pi * lateral.freq) ** 2).sum()) / speed
    if turn > cfg.forward_yaw_rate_max:
        lateral.amplitude *= cfg.forward_yaw_rate_max / turn
    wobble = _bounded_sinusoids(cfg, rng, np.radians([cfg.forward_wobble_deg] * 2))
    path = ForwardPath(
        np.zeros(3), 0.0, speed, lateral, wobble, math.radians(cfg.forward_pitch_deg), cfg.forward_bank_gain
    )
    if cfg.layout == "street":
        length = cfg.forward_speed_max * duration
        if 2 * cfg.wall_margin + length > cfg.room_length:
            needed = 2 * cfg.wall_margin + length
            raise input_error(
                "SimConfig",
                "room_length",
                ">= 2 wall_margin + forward_speed_max x duration"
                f" = {needed} m (the street must hold the whole drive)",
                cfg.room_length,
            )
        path.start = np.array([cfg.wall_margin, cfg.room_width / 2 + cfg.lane_offset, cfg.forward_height])
        return path
    room = np.array([cfg.room_length, cfg.room_width])
    times = np.linspace(0.0, duration, max(2, math.ceil(duration * _FIT_SAMPLES_PER_S) + 1))
    for _attempt in range(cfg.placement_attempts):
        path.start = np.array([*rng.uniform(cfg.wall_margin, room - cfg.wall_margin), cfg.forward_height])
        path.yaw0 = rng.uniform(-np.pi, np.pi)
        xy = path.positions(times)[:, :2]
        if np.all(xy >= cfg.wall_margin) and np.all(xy <= room - cfg.wall_margin):
            return path
    raise input_error(
        "SimConfig",
        "room_length",
        f"a room in which a {speed:.2f} m/s x {duration} s forward path keeps wall_margin = {cfg.wall_margin}"
        " m from the walls (enlarge room_length / room_width or lower forward_speed_max)",
        f"{cfg.room_length} x {cfg.room_width} m: no fitting start in placement_attempts = "
        f"{cfg.placement_attempts} tries",
    )


def make_trajectory(cfg: SimConfig, rng: np.random.Generator, duration: float) -> Trajectory:
    """Random trajectory of the configured motion type inside the room (walls kept ``wall_margin`` away).

    ``duration`` [s]: the span the trajectory must stay inside the room (forward paths are open).
    """
    if cfg.motion == "random6dof":
        return _random6dof(cfg, rng)
    if cfg.motion == "drone":
        return _drone(cfg, rng)
    return _forward(cfg, rng, duration)
