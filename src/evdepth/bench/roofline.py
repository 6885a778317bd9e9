"""The compute bound of a learning step: the network's FLOPs per window (``torch.utils.flop_counter``) and the
machine's dense float32 rate (a square matmul, timed in the same run so that it sees the same host state).

Together they bound the learning throughput from above: a window of T bins needs ``forward + backward`` FLOPs
of convolutions, which cannot run faster than the machine's matmul rate (oneDNN's convolutions are matrix
products in all but name), whatever the CM backend or the layout.
"""

from __future__ import annotations

import copy
import statistics
import time
from dataclasses import dataclass

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from evdepth.checks import check_int
from evdepth.errors import input_error


@dataclass(frozen=True)
class NetworkFlops:
    """FLOPs of one window's network work (a multiply-add counts 2; convolutions and matrix products only)."""

    forward: float  # the T forwards of ``forward_window``
    # Their backward: the gradients of every parameter and of every activation but the frames and the state
    # the window starts from (detached between windows).
    backward: float

    @property
    def total(self) -> float:
        return self.forward + self.backward


def network_flops(net: nn.Module, frames: torch.Tensor) -> NetworkFlops:
    """Count the FLOPs of ``net.forward_window(frames)`` and of its backward, on a copy of ``net`` (the
    network, its recurrent state and its gradients are left as they are).

    Args:
        net: a :class:`evdepth.model.DepthPoseNet` (anything with ``hidden``, ``reset`` and
            ``forward_window``).
        frames: (B, T, C, H, W) event count frames of one window.
    """
    # The copy starts from a zero state (its FLOPs are those of any window: the state a window starts from
    # is detached, so it needs no gradient either way); the memo keeps the state's graph out of the copy.
    counted = copy.deepcopy(net, memo={} if net.hidden is None else {id(net.hidden): None})
    counted.reset()
    with FlopCounterMode(display=False) as forward:
        depth, pose = counted.forward_window(frames)
    with FlopCounterMode(display=False) as backward:
        (depth.sum() + pose.sum()).backward()
    return NetworkFlops(float(forward.get_total_flops()), float(backward.get_total_flops()))


class MatmulRate:
    """The machine's dense float32 rate [GFLOP/s]: one ``size`` x ``size`` matmul per :meth:`measure`, on the
    threads torch uses. Call it between the timed steps of a benchmark, so that it sees the same host state
    (a shared machine's speed drifts); :meth:`median_gflops` summarises the calls."""

    def __init__(self, size: int = 1024, seed: int = 0) -> None:
        self.size = check_int("MatmulRate", "size", size, low=1)
        generator = torch.Generator().manual_seed(seed)
        self._a = torch.rand(self.size, self.size, generator=generator)
        self._b = torch.rand(self.size, self.size, generator=generator)
        self._out = torch.empty(self.size, self.size)
        self.samples_gflops: list[float] = []

    def measure(self) -> float:
        """Time one matmul; returns (and records) its rate [GFLOP/s]."""
        start = time.perf_counter()
        torch.mm(self._a, self._b, out=self._out)
        seconds = time.perf_counter() - start
        rate = 2.0 * self.size**3 / max(seconds, 1e-9) / 1e9
        self.samples_gflops.append(rate)
        return rate

    def median_gflops(self, skip: int = 0) -> float:
        """The median rate of the calls after the first ``skip`` (warm-up) ones."""
        samples = self.samples_gflops[skip:]
        if not samples:
            raise input_error(
                "MatmulRate", "skip", f"fewer than the {len(self.samples_gflops)} measure() calls made", skip
            )
        return statistics.median(samples)
