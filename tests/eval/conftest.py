"""Tiny sequence files for the evaluation tests, written with the format writer (no simulator needed).

Every file has H x W = 40 x 48 (the network's minimum is 40), 12 bins of 10 ms with random events away from
the borders, GT depth per edge (a slanted plane whose offset changes per edge, so a one-edge misalignment
shows), small GT poses and the GT flow they induce (:func:`flow_from_depth_pose`, docs/design.md §5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from evdepth.data.format import write_sequence
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events
from evdepth.geometry import flow_from_depth_pose


@dataclass(frozen=True)
class EvalCase:
    height: int = 40
    width: int = 48
    n_bins: int = 12
    bin_duration: float = 0.01

    def gt(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """depth (n+1, H, W) [m], rel_pose (n, 6), flow (n, 2, H, W) [px/bin] (float32) and K (3, 3)."""
        H, W, n = self.height, self.width, self.n_bins
        x = np.arange(W)[None, :] / W
        depth = np.stack([np.broadcast_to(3.0 + 0.4 * k + 4.0 * x, (H, W)) for k in range(n + 1)])
        pose = np.zeros((n, 6))
        pose[:, 2] = 0.002 * np.arange(1, n + 1)  # rotation about the optical axis [rad]
        pose[:, 3] = 0.03  # sideways translation [m]
        K = np.array([[40.0, 0.0, W / 2], [0.0, 40.0, H / 2], [0.0, 0.0, 1.0]])
        flow = flow_from_depth_pose(torch.tensor(depth[1:, None]), torch.tensor(pose), torch.tensor(K))
        return depth.astype(np.float32), pose.astype(np.float32), flow.numpy().astype(np.float32), K

    def write(self, path, seed: int, invalid_edge: int | None = None, per_bin: int = 80):
        """Write one sequence; ``invalid_edge``: an edge whose GT depth is all 0 (a frame without GT)."""
        H, W, n = self.height, self.width, self.n_bins
        rng = np.random.default_rng(seed)
        count = n * per_bin
        duration = n * self.bin_duration
        t = np.sort(rng.uniform(0.0, duration, count))
        ev = Events(t, rng.uniform(8, W - 9, count), rng.uniform(8, H - 9, count), rng.choice([-1, 1], count))
        bins = bin_events(ev.t, self.bin_duration, t_start=0.0, t_end=duration)
        depth, pose, flow, K = self.gt()
        depth[0, :5] = 0.0  # some invalid pixels
        if invalid_edge is not None:
            depth[invalid_edge] = 0.0
        seq = Sequence(events=ev, bins=bins, K=K, height=H, width=W, depth=depth, rel_pose=pose, flow=flow)
        return write_sequence(path, seq)


@pytest.fixture(scope="session")
def eval_case() -> EvalCase:
    return EvalCase()


@pytest.fixture(scope="session")
def eval_files(tmp_path_factory, eval_case):
    """Two sequence files; the first has no GT depth at edge 7."""
    root = tmp_path_factory.mktemp("eval_seqs")
    return [eval_case.write(root / "a.h5", 0, invalid_edge=7), eval_case.write(root / "b.h5", 1)]
