"""Small sequence files and checkpoints for the inference tests (no simulator, no training).

Each file: 40 x 48 px (the network's minimum height is 40), 12 bins of 20 ms, random events away from the
borders; ``recording.h5`` has no GT at all (a user's recording), ``with_gt.h5`` GT depth at every edge.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from evdepth.data.format import write_sequence
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events

HEIGHT, WIDTH, N_BINS, BIN_DURATION, PER_BIN = 40, 48, 12, 0.02, 120


def write_recording(path: Path, seed: int, gt: bool) -> Path:
    rng = np.random.default_rng(seed)
    count = N_BINS * PER_BIN
    duration = N_BINS * BIN_DURATION
    t = np.sort(rng.uniform(0.0, duration, count))
    ev = Events(
        t, rng.uniform(6, WIDTH - 7, count), rng.uniform(6, HEIGHT - 7, count), rng.choice([-1, 1], count)
    )
    bins = bin_events(ev.t, BIN_DURATION, t_start=0.0, t_end=duration)
    K = np.array([[40.0, 0.0, WIDTH / 2], [0.0, 40.0, HEIGHT / 2], [0.0, 0.0, 1.0]])
    extra = {}
    if gt:
        extra["depth"] = np.full((N_BINS + 1, HEIGHT, WIDTH), 4.0, dtype=np.float32)
    seq = Sequence(events=ev, bins=bins, K=K, height=HEIGHT, width=WIDTH, **extra)
    return write_sequence(path, seq)


def lightning_checkpoint(net: torch.nn.Module, path: Path, step: int = 42) -> Path:
    """A checkpoint laid out as evdepth-train writes it (the network under ``net.``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {f"net.{k}": v for k, v in net.state_dict().items()}
    torch.save({"state_dict": state, "global_step": step, "epoch": 0}, path)
    return path
