"""Tiny hand-made sequences for the data tests (no simulator needed), and a writer killed mid-write."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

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


#: A writer that dies by SIGKILL halfway through an atomic write (what ``kill -9`` of a conversion does).
_KILLED_WRITER = """
import os, signal, sys
from evdepth.atomic import atomic_path
with atomic_path(sys.argv[1]) as tmp:
    tmp.write_bytes(b"half a sequence")
    os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.fixture
def killed_writer():
    """``killed_writer(path) -> Path``: the temporary file a process killed while writing ``path`` left."""

    def run(path: Path) -> Path:
        proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(path)], timeout=60)
        assert proc.returncode == -signal.SIGKILL
        [left] = path.parent.glob(f".{path.name}.*.tmp")
        return left

    return run
