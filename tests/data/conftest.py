"""Tiny hand-made sequences for the data tests (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pytest

from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events


def tiny_sequence(
    n_bins: int = 12,
    height: int = 16,
    width: int = 20,
    per_bin: int = 30,
    gt: bool = True,
    seed: int = 0,
    bin_duration: float = 0.01,
) -> Sequence:
    """Random events (``per_bin`` per bin on average), fixed-time bins and random but valid GT."""
    rng = np.random.default_rng(seed)
    n = n_bins * per_bin
    duration = n_bins * bin_duration
    t = np.sort(rng.uniform(0.0, duration, n))
    t[0] = 0.0
    events = Events(t, rng.uniform(0, width - 1, n), rng.integers(0, height, n), rng.choice([-1, 1], n))
    bins = bin_events(events.t, bin_duration, t_start=0.0, t_end=duration)
    assert bins.n_bins == n_bins
    K = np.array([[20.0, 0.0, width / 2], [0.0, 20.0, height / 2], [0.0, 0.0, 1.0]])
    fields = {}
    if gt:
        m = bins.n_bins
        cam = np.tile(np.eye(4), (m + 1, 1, 1))
        cam[:, 2, 3] = np.arange(m + 1) * 0.01
        fields = dict(
            depth=rng.uniform(1.0, 10.0, (m + 1, height, width)).astype(np.float32),
            rel_pose=rng.normal(0.0, 0.01, (m, 6)).astype(np.float32),
            cam_pose=cam,
            flow=rng.normal(0.0, 1.0, (m, 2, height, width)).astype(np.float32),
            flow_bwd=rng.normal(0.0, 1.0, (m, 2, height, width)).astype(np.float32),
        )
    return Sequence(
        events=events,
        bins=bins,
        K=K,
        height=height,
        width=width,
        attrs={"source": "tiny", "seed": seed, "nested": {"a": [1, 2]}},
        **fields,
    )


@pytest.fixture
def make_sequence():
    """The :func:`tiny_sequence` factory."""
    return tiny_sequence
