"""ESIM-style event generation with adaptive rendering (Rebecq et al., CoRL 2018).

Every pixel keeps a reference log intensity. Between two consecutive renders its log intensity is taken
to vary linearly; each crossing of reference + k C+ (or reference - k C-) emits an event (+1 / -1) at the
linearly interpolated time and moves the reference by one threshold. A crossing sooner than the
refractory period after the pixel's last event is suppressed (its threshold is still consumed, as a
sensor pixel that is blind during its reset); suppressed crossings are counted, never silently lost.

Renders are placed adaptively: the next render time is chosen so that no visible scene point moves more
than ``max_px_step`` pixels (checked before rendering by projecting the current frame's 3-D points, on
every other sample in each direction, into the next camera) and no pixel's log intensity changes by more
than ``max_log_step`` of its own threshold (checked after rendering on pixels that keep seeing the same
surface; a violating step is rejected and redone smaller, so steps never overshoot). Changes at occlusion
boundaries are step discontinuities that no step size resolves, so they are excluded from the intensity
check. Steps aim at 90 % of the limits and grow by at most 2x per render.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from evdepth.events.types import Events
from evdepth.sim.config import SimConfig
from evdepth.sim.render import Frame, Renderer
from evdepth.sim.rigid import invert_pose
from evdepth.sim.trajectory import Trajectory

# Adaptive steps aim at this fraction of the limits, so that a slightly faster next step still passes.
_STEP_TARGET = 0.9
# Largest growth of the step from one render to the next.
_MAX_GROWTH = 2.0
# Sample stride of the image-motion check.
_MOTION_STRIDE = 2


@dataclass
class EsimStats:
    """Counters of one simulation (stored in the sequence attrs)."""

    n_renders: int = 0
    n_rejected_renders: int = 0  # renders redone with a smaller step (log-intensity limit exceeded)
    n_forced_steps: int = 0  # steps accepted at min_time_step although a limit was exceeded
    n_events: int = 0  # events from threshold crossings
    n_refractory_suppressed: int = 0  # crossings suppressed by the refractory period
    n_noise_events: int = 0  # background-activity events
    max_px_step: float = 0.0  # largest image motion of a scene point between two accepted renders [px]
    max_log_step: float = 0.0  # largest same-surface log change between accepted renders [thresholds]

    def as_dict(self) -> dict:
        return asdict(self)


class PixelArray:
    """Per-pixel ESIM state over an (H, W) sensor: references, thresholds, last event times."""

    def __init__(
        self, log_intensity: np.ndarray, c_pos: np.ndarray, c_neg: np.ndarray, refractory: float
    ) -> None:
        self.width = int(log_intensity.shape[1])
        self.reference = log_intensity.astype(np.float64).ravel().copy()
        self.c_pos = c_pos.astype(np.float64).ravel()
        self.c_neg = c_neg.astype(np.float64).ravel()
        self._minus_c_neg = -self.c_neg
        self.refractory = float(refractory)
        self.last_event = np.full(self.reference.shape, -np.inf)
        self.chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.n_suppressed = 0

    def advance(self, t0: float, log0: np.ndarray, t1: float, log1: np.ndarray, t_limit: float) -> None:
        """Emit the events of the linear log-intensity ramp from (t0, log0) to (t1, log1) (both (H, W)).

        Event times are clipped below ``t_limit`` (the end of the simulated span, exclusive).
        """
        l0, l1 = log0.ravel(), log1.ravel()
        ref = self.reference
        rise = l1 - ref
        active = np.flatnonzero((rise >= self.c_pos) | (rise <= self._minus_c_neg))
        if active.size == 0:
            return
        d = l1[active] - ref[active]
        up = d > 0
        c = np.where(up, self.c_pos[active], self.c_neg[active])
        sign = np.where(up, 1.0, -1.0)
        count = np.floor(np.abs(d) / c).astype(np.int64)
        start, ramp = l0[active], l1[active] - l0[active]
        ref_active = ref[active]
        t_max = np.nextafter(t_limit, -np.inf)
        for k in range(1, int(count.max()) + 1):
            sel = np.flatnonzero(count >= k)
            level = ref_active[sel] + sign[sel] * k * c[sel]
            tau = np.clip((level - start[sel]) / ramp[sel], 0.0, 1.0)
            times = np.minimum(t0 + tau * (t1 - t0), t_max)
            pix = active[sel]
            ok = times >= self.last_event[pix] + self.refractory
            self.n_suppressed += int(sel.size - np.count_nonzero(ok))
            pix, times = pix[ok], times[ok]
            self.last_event[pix] = times
            self.chunks.append((times, pix, sign[sel][ok].astype(np.int8)))
        ref[active] = ref_active + sign * count * c

    def events(self) -> Events:
        """All emitted events, sorted by time (stable, so the order is deterministic)."""
        if not self.chunks:
            return Events.empty()
        t = np.concatenate([ch[0] for ch in self.chunks])
        pix = np.concatenate([ch[1] for ch in self.chunks])
        p = np.concatenate([ch[2] for ch in self.chunks])
        order = np.argsort(t, kind="stable")
        pix = pix[order]
        return Events(
            t[order], (pix % self.width).astype(np.float32), (pix // self.width).astype(np.float32), p[order]
        )


def sample_thresholds(cfg: SimConfig, height: int, width: int, rng: np.random.Generator):
    """Per-pixel (C+, C-) (H, W) float64: Gaussian around the means, floored at contrast_min."""
    c_pos = np.maximum(rng.normal(cfg.contrast_pos, cfg.contrast_sigma, (height, width)), cfg.contrast_min)
    c_neg = np.maximum(rng.normal(cfg.contrast_neg, cfg.contrast_sigma, (height, width)), cfg.contrast_min)
    return c_pos, c_neg


def background_activity(
    cfg: SimConfig, height: int, width: int, duration: float, rng: np.random.Generator
) -> Events:
    """Uniform background-activity noise: a Poisson process of ``noise_rate`` Hz per pixel, random polarity.

    Noise events are independent of the pixel model (they neither move references nor start refractory
    periods).
    """
    n = int(rng.poisson(cfg.noise_rate * height * width * duration)) if cfg.noise_rate > 0 else 0
    t = rng.uniform(0.0, duration, n)
    x = rng.integers(0, width, n).astype(np.float32)
    y = rng.integers(0, height, n).astype(np.float32)
    p = np.where(rng.random(n) < 0.5, -1, 1).astype(np.int8)
    order = np.argsort(t, kind="stable")
    return Events(t[order], x[order], y[order], p[order])


def max_image_motion(frame: Frame, renderer: Renderer, pose0: np.ndarray, pose1: np.ndarray) -> float:
    """Largest image displacement [px] of the 3-D points seen in ``frame`` (at camera-to-world pose0 (4, 4))
    as seen from pose1 (4, 4); inf if a point would be behind the camera."""
    m = (invert_pose(pose1) @ pose0).astype(np.float32)  # camera at pose0 -> camera at pose1
    grid = renderer.grid
    # Every other sample in each direction: image motion is smooth within a surface, and the check
    # aims below the limit (_STEP_TARGET), so the subgrid bounds the motion of all points closely.
    X, Y = grid.X[None, ::_MOTION_STRIDE], grid.Y[::_MOTION_STRIDE, None]
    depth = frame.hit.depth[::_MOTION_STRIDE, ::_MOTION_STRIDE]
    qx = depth * (m[0, 0] * X + m[0, 1] * Y + m[0, 2]) + m[0, 3]
    qy = depth * (m[1, 0] * X + m[1, 1] * Y + m[1, 2]) + m[1, 3]
    qz = depth * (m[2, 0] * X + m[2, 1] * Y + m[2, 2]) + m[2, 3]
    if not np.all(qz > 0):
        return np.inf
    u = qx / qz - X
    v = qy / qz - Y
    return float(np.sqrt((u * u + v * v).max()) * renderer.focal)


def _same_surface(frame0: Frame, frame1: Frame, height: int, width: int, k: int) -> np.ndarray:
    same = frame0.hit.surface == frame1.hit.surface
    if k > 1:
        same = same.reshape(height, k, width, k).all(axis=(1, 3))
    return same


class EsimStepper:
    """The adaptive render loop (module docstring) as a state that advances to any later time.

    It keeps the per-pixel state (:class:`PixelArray`), the last accepted render and its pose, the next
    step length and the counters, so that a path known only piecewise — a closed-loop flight, one bin
    ahead — is simulated exactly as a whole trajectory known in advance: :func:`simulate_events` is one
    :meth:`advance` to the end. The emitted events accumulate in ``pixels`` (read them with
    ``pixels.events()``, then clear ``pixels.chunks``).

    Args:
        renderer: the scene's renderer.
        cfg: thresholds, refractory period and adaptive step limits.
        rng: generator of the per-pixel thresholds.
        t0: start time [s]; pose0: camera-to-world pose (4, 4) at t0.
    """

    def __init__(
        self, renderer: Renderer, cfg: SimConfig, rng: np.random.Generator, t0: float, pose0: np.ndarray
    ) -> None:
        self.renderer, self.cfg = renderer, cfg
        c_pos, c_neg = sample_thresholds(cfg, renderer.height, renderer.width, rng)
        self.inv_c = 1.0 / np.minimum(c_pos, c_neg)  # (H, W): log-intensity changes in thresholds
        self.stats = EsimStats()
        self.render_seconds = 0.0  # wall-clock time spent rendering (not in the stats: not reproducible)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.frame = self._render(pose0)
        self.pixels = PixelArray(self.frame.log_intensity, c_pos, c_neg, cfg.refractory)
        self.t, self.pose, self.dt = float(t0), pose0, cfg.max_time_step

    def _render(self, pose: np.ndarray) -> Frame:
        started = time.perf_counter()
        frame = self.renderer.render(pose)
        self.render_seconds += time.perf_counter() - started
        self.stats.n_renders += 1
        return frame

    def advance(self, pose_at: Callable[[float], np.ndarray], t1: float) -> None:
        """Simulate from the current time to ``t1`` [s] along ``pose_at`` (time [s] -> pose (4, 4)), which
        must agree with the current pose at the current time; event times are clipped below ``t1``."""
        cfg, renderer, stats = self.cfg, self.renderer, self.stats
        h, w, k = renderer.height, renderer.width, renderer.grid.supersample
        t, dt, pose0, frame0 = self.t, self.dt, self.pose, self.frame
        with np.errstate(divide="ignore", invalid="ignore"):
            while t < t1:
                last = dt >= t1 - t
                dt = t1 - t if last else dt
                pose1 = pose_at(t1 if last else t + dt)
                motion = max_image_motion(frame0, renderer, pose0, pose1)
                while motion > cfg.max_px_step and dt > cfg.min_time_step:
                    dt = max(dt * _STEP_TARGET * cfg.max_px_step / motion, cfg.min_time_step)
                    last = False
                    pose1 = pose_at(t + dt)
                    motion = max_image_motion(frame0, renderer, pose0, pose1)
                while True:
                    frame1 = self._render(pose1)
                    same = _same_surface(frame0, frame1, h, w, k)
                    change = float(
                        (np.abs(frame1.log_intensity - frame0.log_intensity) * self.inv_c * same).max()
                    )
                    if change <= cfg.max_log_step or dt <= cfg.min_time_step:
                        break
                    stats.n_rejected_renders += 1
                    dt = max(dt * _STEP_TARGET * cfg.max_log_step / change, cfg.min_time_step)
                    last = False
                    pose1 = pose_at(t + dt)
                    motion = max_image_motion(frame0, renderer, pose0, pose1)
                if motion > cfg.max_px_step or change > cfg.max_log_step:
                    stats.n_forced_steps += 1
                t_next = t1 if last else t + dt
                self.pixels.advance(t, frame0.log_intensity, t_next, frame1.log_intensity, t1)
                stats.max_px_step = max(stats.max_px_step, motion)
                stats.max_log_step = max(stats.max_log_step, change)
                ratio = max(motion / cfg.max_px_step, change / cfg.max_log_step, 1e-6)
                dt = min(dt * min(_MAX_GROWTH, _STEP_TARGET / ratio), cfg.max_time_step)
                t, pose0, frame0 = t_next, pose1, frame1
        self.t, self.dt, self.pose, self.frame = float(t1), dt, pose0, frame0


def simulate_events(
    renderer: Renderer, trajectory: Trajectory, cfg: SimConfig, duration: float, rng: np.random.Generator
) -> tuple[Events, EsimStats]:
    """Events over [0, duration) of a camera moving along ``trajectory`` through the rendered scene."""
    stepper = EsimStepper(renderer, cfg, rng, 0.0, trajectory.pose(0.0))
    stepper.advance(trajectory.pose, duration)
    stats = stepper.stats
    stats.n_refractory_suppressed = stepper.pixels.n_suppressed
    events = stepper.pixels.events()
    stats.n_events = len(events)
    noise = background_activity(cfg, renderer.height, renderer.width, duration, rng)
    stats.n_noise_events = len(noise)
    if len(noise):
        merged = Events.concatenate([events, noise])
        events = merged[np.argsort(merged.t, kind="stable")]
    return events, stats
