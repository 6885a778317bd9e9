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

Asynchronous learning (``online.asynchronous``, docs/design.md §15): the learning step on window w runs in
a background thread while the main thread flies window w + 1, with a fixed one-step lag whatever the
timing. Two flying copies of the network take turns window by window (ping-pong); the optimiser (and the
Fabric) own the master network :attr:`NetworkDepth.net`. At the boundary after window w the main thread

1. computes window w's loss on the graph of the copy that flew it, and checks it finite;
2. waits for step w − 1 (its error, if any, is raised here, the same exception as the serial loop's) and
   calls ``after_step`` with the master at the weights after step w − 1;
3. copies the master's weights into the other copy, the one that flew window w − 1, whose graph step
   w − 1 has backpropagated (so no graph still being built or not yet backpropagated sees an in-place
   update), and hands it the hidden state, detached (as truncated BPTT does);
4. starts step w in the background: the backward on window w's graph, its gradients moved to the
   master, the gradient check, clip and Adam on the master.

The whole graph (forward passes and loss) is built in the main thread: the autograd engine orders ready
nodes by a per-thread creation counter, so a graph built partly in another thread would be backpropagated
in an order (hence float sums) that changes from flight to flight in one process.

So window w + 1 flies with the weights after step w − 1, and step w applies the gradient of window w's loss
at the weights window w was flown with (one step stale) to the weights after step w − 1. The flight's last
step is waited for by :meth:`NetworkDepth.finish` at the flight's end; a partly filled window at the end is
dropped, as in the serial loop; the next flight's first window flies with every step learned so far.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch
from lightning.fabric import Fabric
from torch import nn

from evdepth.backends import CMBackend
from evdepth.events.batch import collate_events
from evdepth.events.types import Events
from evdepth.train.recurrent import (
    RecurrentSchedule,
    recurrent_state,
    restore_recurrent_state,
    window_values,
)
from evdepth.train.step import LearningConfig


@dataclass
class LearningStats:
    """Online learning so far: ``steps`` taken, the last window's ``loss`` (None before the first)."""

    steps: int = 0
    loss: float | None = None


@dataclass
class _Window:
    """One loss window's T bins: the network outputs (each depth (1, 1, H, W), pose (1, 6)) with their graph,
    the bins' events, and ``where`` the errors name the step by."""

    depths: list[torch.Tensor]
    poses: list[torch.Tensor]
    events: list[Events]
    where: str


@dataclass(frozen=True)
class _WindowTerms:
    """A window's scalar loss ``total`` with its graph, the network ``outputs`` (depths (1, T, 1, H, W),
    poses (1, T, 6)) it was computed from, and ``where``."""

    total: torch.Tensor
    outputs: tuple[torch.Tensor, torch.Tensor]
    where: str


@dataclass(frozen=True)
class _StepResult:
    """A window's learning step: whether the optimiser ``stepped`` (False: no gradient path), its ``loss``."""

    stepped: bool
    loss: float


class NetworkDepth:
    """The network's depth for each bin, learning online if ``learning`` is given (module docstring).

    Args:
        net: the network, weights already loaded (the master: the optimiser's, scored and saved).
        K: (3, 3) intrinsics [px] of the flight camera.
        backend, learning: the CM backend and the learning settings (T = ``learning.window``); None for
            ``learning``: frozen.
        min_events: empty-bin threshold of the window's events (docs/design.md §2).
        asynchronous: learn in a background thread with a one-step lag (module docstring); False: the
            serial loop (each step taken at its window's end, before the next bin).
    """

    def __init__(
        self,
        net: nn.Module,
        K: np.ndarray,
        backend: CMBackend | None = None,
        learning: LearningConfig | None = None,
        min_events: int = 10,
        asynchronous: bool = False,
    ) -> None:
        self.net = net
        self.K = torch.as_tensor(K, dtype=torch.float32)[None]
        self.min_events = min_events
        self.learns = learning is not None
        self.asynchronous = self.learns and asynchronous
        self.schedule: RecurrentSchedule | None = None
        #: The two flying copies of an asynchronous learner (ping-pong), and which one flies now.
        self._copies: list[nn.Module] = []
        self._turn = 0
        self._pending: Future[_StepResult] | None = None
        self._executor: ThreadPoolExecutor | None = None
        if self.asynchronous:
            self._copies = [copy.deepcopy(net), copy.deepcopy(net)]
            # The worker's OpenMP team size set before its first op: oneDNN reads it directly, before torch's
            # lazy per-thread initialisation would.
            self._executor = ThreadPoolExecutor(
                max_workers=1,
                thread_name_prefix="evdepth-learning",
                initializer=torch.set_num_threads,
                initargs=(torch.get_num_threads(),),
            )
        self.new_flight()
        if self.learns:
            self.schedule = RecurrentSchedule(net, backend, learning)
            self.fabric = Fabric(accelerator="cpu", devices=1)
            self.fabric.setup(self.schedule, self.schedule.configure_optimizers())
            for module in [net, *self._copies]:
                module.train()
        else:
            net.eval()

    @property
    def flying(self) -> nn.Module:
        """The network that flies the current window: the master, or an asynchronous learner's copy."""
        return self._copies[self._turn] if self._copies else self.net

    def new_flight(self) -> None:
        """Start a flight: zero hidden state, no bins waiting, learning steps counted from 0 (weights and
        Adam state are kept; an asynchronous learner's first window flies with the master's weights)."""
        self._wait()
        self.net.reset()
        for module in self._copies:
            module.reset()
        if self._copies:
            self._turn = 0
            self.flying.load_state_dict(self.net.state_dict())  # in place, layout kept
        self.stats = LearningStats()
        self._depths: list[torch.Tensor] = []
        self._poses: list[torch.Tensor] = []
        self._events: list[Events] = []

    def depth(self, frame: np.ndarray) -> np.ndarray:
        """(H, W) float32 predicted depth at the end of the bin of count ``frame`` (2, H, W)."""
        x = torch.from_numpy(np.ascontiguousarray(frame, dtype=np.float32))[None]
        with torch.set_grad_enabled(self.learns):
            depth, pose = self.flying(x)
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

    def learn(self, where: str, after_step: Callable[[], None] | None = None) -> None:
        """One learning step on the last T bins (when :meth:`window_due`); ``where`` names it in errors.

        ``after_step`` is called after each step with :attr:`net` at the weights after it, in step order:
        serially at once; asynchronously when the step is waited for (at the next window's end or in
        :meth:`finish`).
        """
        window = _Window(self._depths, self._poses, self._events, where)
        self._depths, self._poses, self._events = [], [], []
        try:
            loss = self._loss(window)
        except Exception:
            self._wait()  # an error of the pending (earlier) step comes first, as in the serial loop
            raise
        if not self.asynchronous:
            self._record(self._step(loss, self.net))
            if after_step is not None:
                after_step()
            return
        self.finish(after_step)
        flown = self.flying
        self._turn = 1 - self._turn
        self.flying.load_state_dict(self.net.state_dict())  # in place, layout kept
        restore_recurrent_state(self.flying, recurrent_state(flown))
        self._pending = self._executor.submit(self._step, loss, flown)

    def finish(self, after_step: Callable[[], None] | None = None) -> None:
        """Wait for an asynchronous learner's pending step, if any, and call ``after_step`` after it (its
        error is raised here); at a flight's end its last step. Nothing to do for a serial learner."""
        if self._pending is None:
            return
        pending, self._pending = self._pending, None
        self._record(pending.result())
        if after_step is not None:
            after_step()

    def _wait(self) -> None:
        """Wait for a step left pending by a flight cut short by an error (its own error is raised here)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def _record(self, result: _StepResult) -> None:
        if result.stepped:
            self.stats.steps += 1
        self.stats.loss = result.loss

    def _loss(self, window: _Window) -> _WindowTerms:
        """``window``'s loss terms, checked finite (in the main thread, which built the forward graph)."""
        schedule = self.schedule
        depths, poses = torch.stack(window.depths, dim=1), torch.stack(window.poses, dim=1)
        batch = collate_events([window.events], self.min_events)
        terms = schedule.window_loss(depths, poses, self.K, batch)
        schedule.check_finite(window_values(depths, poses, terms), window.where)
        return _WindowTerms(terms.total, (depths, poses), window.where)

    def _step(self, loss: _WindowTerms, flown: nn.Module) -> _StepResult:
        """The learning step on a window's ``loss``, flown by ``flown`` (the master, or the asynchronous copy
        whose gradients are moved to the master's parameters before the clip and Adam update the master)."""
        gradients_of = None if flown is self.net else flown
        stepped = self.schedule.learning_step(loss.total, loss.outputs, loss.where, gradients_of=gradients_of)
        return _StepResult(stepped, float(loss.total.detach()))
