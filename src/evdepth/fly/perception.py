"""Where the controller's depth comes from in each flight mode: GT, or the network run on every bin.

The network (:class:`~evdepth.model.DepthPoseNet` interface) runs once per bin on the bin's count frame,
its hidden state carried from bin to bin for the whole flight. Learning online (modes ``pt_ol`` and
``tfs``) reuses the training schedules' own step (docs/design.md §7.2): the last T bins' forward passes
keep their graph, and after every T-th bin the window's loss (:meth:`RecurrentSchedule.window_loss`: CM +
λ·geometric consistency + guard, on the window's events) takes one learning step
(:meth:`RecurrentSchedule.learning_step`: backward, clip, Adam, detach). The schedule runs under a
single-process Lightning ``Fabric`` instead of a ``Trainer``, because the stream is produced by the flight
itself. A frozen network (``pt``) runs without gradients. One :class:`NetworkDepth` may fly several
flights in a row (:meth:`NetworkDepth.new_flight`): the hidden state starts afresh, the weights and the
Adam state learned so far carry on (``online.carry_over``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from lightning.fabric import Fabric
from torch import nn

from evdepth.backends import CMBackend
from evdepth.events.batch import collate_events
from evdepth.events.types import Events
from evdepth.train.recurrent import RecurrentSchedule, window_values
from evdepth.train.step import LearningConfig


@dataclass
class LearningStats:
    """Online learning so far: ``steps`` taken, the last window's ``loss`` (None before the first)."""

    steps: int = 0
    loss: float | None = None


class NetworkDepth:
    """The network's depth for each bin, learning online if ``learning`` is given (module docstring).

    Args:
        net: the network, weights already loaded.
        K: (3, 3) intrinsics [px] of the flight camera.
        backend, learning: the CM backend and the learning settings (T = ``learning.window``); None for
            ``learning``: frozen.
        min_events: empty-bin threshold of the window's events (docs/design.md §2).
    """

    def __init__(
        self,
        net: nn.Module,
        K: np.ndarray,
        backend: CMBackend | None = None,
        learning: LearningConfig | None = None,
        min_events: int = 10,
    ) -> None:
        self.net = net
        self.K = torch.as_tensor(K, dtype=torch.float32)[None]
        self.min_events = min_events
        self.learns = learning is not None
        self.schedule: RecurrentSchedule | None = None
        self.new_flight()
        if self.learns:
            self.schedule = RecurrentSchedule(net, backend, learning)
            self.fabric = Fabric(accelerator="cpu", devices=1)
            self.fabric.setup(self.schedule, self.schedule.configure_optimizers())
            net.train()
        else:
            net.eval()

    def new_flight(self) -> None:
        """Start a flight: zero hidden state, no bins waiting, learning steps counted from 0 (weights and
        Adam state are kept)."""
        self.net.reset()
        self.stats = LearningStats()
        self._events: list[Events] = []
        self._depths: list[torch.Tensor] = []
        self._poses: list[torch.Tensor] = []

    def depth(self, frame: np.ndarray) -> np.ndarray:
        """(H, W) float32 predicted depth at the end of the bin of count ``frame`` (2, H, W)."""
        x = torch.from_numpy(np.ascontiguousarray(frame, dtype=np.float32))[None]
        with torch.set_grad_enabled(self.learns):
            depth, pose = self.net(x)
        if self.learns:
            self._depths.append(depth)
            self._poses.append(pose)
        return depth[0, 0].detach().numpy()

    def window_due(self) -> bool:
        """Whether T bins are waiting for a learning step (always False when frozen)."""
        return self.learns and len(self._depths) >= self.schedule.learning.window

    def observe(self, events: Events) -> None:
        """Keep the events of the bin just processed for the window's loss (learning only)."""
        if self.learns:
            self._events.append(events)

    def learn(self, where: str) -> None:
        """One learning step on the last T bins (when :meth:`window_due`); ``where`` names it in errors."""
        schedule = self.schedule
        depths, poses = torch.stack(self._depths, dim=1), torch.stack(self._poses, dim=1)
        batch = collate_events([self._events], self.min_events)
        terms = schedule.window_loss(depths, poses, self.K, batch)
        schedule.check_finite(window_values(depths, poses, terms), where)
        if schedule.learning_step(terms.total, (depths, poses), where):
            self.stats.steps += 1
        self.stats.loss = float(terms.total.detach())
        self._events, self._depths, self._poses = [], [], []
