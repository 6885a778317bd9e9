"""An event camera stepped bin by bin along a path that is only known one bin ahead (closed loop).

In closed loop the path of the next bin depends on the command computed from the previous one, so the
camera keeps the project's ESIM state (:class:`~evdepth.sim.esim.EsimStepper`: per-pixel references,
thresholds and refractory clocks, the last render and its pose, the adaptive step) between bins and
advances it one bin at a time with the same render rule as the dataset's simulation. Background-activity
noise (``noise_rate``) is drawn per bin.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from evdepth.events.types import Events
from evdepth.sim.config import SimConfig
from evdepth.sim.esim import EsimStepper, background_activity
from evdepth.sim.render import Renderer


class EventCamera:
    """ESIM of one flight (module docstring).

    Args:
        renderer: the arena's renderer.
        sim: simulator settings (thresholds, refractory period, noise, adaptive step limits).
        rng: generator of the thresholds and the noise.
        t0: start time [s]; pose0: camera-to-world pose (4, 4) at t0.
    """

    def __init__(
        self, renderer: Renderer, sim: SimConfig, rng: np.random.Generator, t0: float, pose0: np.ndarray
    ) -> None:
        self.sim, self.rng = sim, rng
        self.esim = EsimStepper(renderer, sim, rng, t0, pose0)

    @property
    def render_seconds(self) -> float:
        """Wall-clock time spent rendering so far [s]."""
        return self.esim.render_seconds

    def advance(self, pose_at: Callable[[float], np.ndarray], t1: float) -> Events:
        """The events (time-sorted, t in [t, t1)) of the camera moving along ``pose_at`` (t -> (4, 4)) until
        ``t1`` [s]; ``pose_at`` must agree with the pose of the previous call's end at the current time."""
        t0, pixels = self.esim.t, self.esim.pixels
        self.esim.advance(pose_at, t1)
        events = pixels.events()
        pixels.chunks = []
        h, w = self.esim.renderer.height, self.esim.renderer.width
        noise = background_activity(self.sim, h, w, t1 - t0, self.rng)
        if len(noise):
            shifted = np.minimum(noise.t + t0, np.nextafter(t1, -np.inf))
            noise = Events(shifted, noise.x, noise.y, noise.p)
            merged = Events.concatenate([events, noise])
            events = merged[np.argsort(merged.t, kind="stable")]
        return events
