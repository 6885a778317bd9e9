"""The online schedule (docs/design.md §7): one continuous stream, batch 1, a learning step every T bins.

The stream (:class:`~evdepth.data.stream.EventStream`) is the bins of a list of sequence files played one
after another (optionally several passes), delivered as loss windows of T bins in stream order. The net runs
forward on every bin; after each window one learning step is taken (unless the schedule is frozen:
the "PT" baseline of the transfer study) and the state is detached; it is reset where a new sequence
starts. Throughput (bins/s, counting the forward passes, the CM loss and the learning step) and the
latency per learning step are logged against the number of windows seen.

Resume: a checkpoint of :class:`OnlineSchedule` holds, under ``"online"`` (:meth:`OnlineSchedule.state`),
the windows seen (= learning steps; the stream has a fixed order, no shuffling and no augmentation, so
this count is its position — see :meth:`EventStream.position` — and no RNG state is needed), the
stream's layout (checked on resume), the throughput sums, the metric means being accumulated and the
recurrent hidden state after the last window; Lightning adds the weights and the Adam state, and the
:class:`~evdepth.train.curves.HeldOutCurve` callback its points so far. :meth:`OnlineSchedule.resume_from`
restores all of it, and an :class:`EventStream` built with ``start`` = windows seen continues the stream
at the next window.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict
from typing import Any

import torch
from torch import nn

from evdepth.backends import CMBackend
from evdepth.data.stream import EventStream, StreamWindow
from evdepth.errors import input_error
from evdepth.eval.weights import load_weights
from evdepth.train.checkpoints import check_schedule_of
from evdepth.train.recurrent import (
    RecurrentSchedule,
    recurrent_state,
    restore_recurrent_state,
    window_values,
)
from evdepth.train.step import LearningConfig


class OnlineSchedule(RecurrentSchedule):
    """Online learning on an :class:`EventStream` (see module docstring).

    Args:
        net, backend, learning: as :class:`RecurrentSchedule`.
        learn: False freezes the net (forward and loss only, no learning step): the PT baseline.
        log_every: log metrics every this many windows.
        stream: the stream it learns on; its layout and position go into checkpoints (None: not recorded).
    """

    def __init__(
        self,
        net: nn.Module,
        backend: CMBackend,
        learning: LearningConfig,
        learn: bool = True,
        log_every: int = 10,
        stream: EventStream | None = None,
    ) -> None:
        super().__init__(net, backend, learning)
        self.learn = bool(learn)
        self.log_every = int(log_every)
        self.stream = stream
        self.windows_seen = 0
        self.bins_seen = 0
        self.busy_s = 0.0  # time spent in training steps (forward, loss, learning step) [s]
        self._sums: dict[str, float] = {}
        self._count = 0
        self._resume_hidden: torch.Tensor | None = None  # restored before the first window after a resume
        self._optimizer_state: dict | None = None  # loaded into Adam when Lightning creates it

    def state(self) -> dict[str, Any]:
        """What continues the stream exactly (module docstring); stored under ``checkpoint["online"]``.

        ``hidden`` is the recurrent state after window ``windows_seen`` (on CPU; None before the first
        window); ``next`` the :class:`StreamPosition` of the window the stream continues with (None
        when the stream is exhausted or not recorded).
        """
        stream = self.stream
        more = stream is not None and self.windows_seen < stream.total_windows
        hidden = recurrent_state(self.net)
        return {
            "windows_seen": self.windows_seen,
            "bins_seen": self.bins_seen,
            "busy_s": self.busy_s,
            "metric_sums": dict(self._sums),
            "metric_count": self._count,
            "hidden": None if hidden is None else hidden.cpu(),
            "stream": None if stream is None else stream.layout(),
            "next": asdict(stream.position(self.windows_seen)) if more else None,
        }

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned (the hidden state is put back before the next window)."""
        self.windows_seen = int(state["windows_seen"])
        self.bins_seen = int(state["bins_seen"])
        self.busy_s = float(state["busy_s"])
        self._sums = dict(state["metric_sums"])
        self._count = int(state["metric_count"])
        self._resume_hidden = state["hidden"]

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        super().on_save_checkpoint(checkpoint)
        checkpoint["online"] = self.state()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.load_state(checkpoint["online"])

    def resume_from(self, checkpoint: dict[str, Any], path: str | os.PathLike) -> None:
        """Continue from ``checkpoint`` (loaded from ``path``): weights, Adam state, :meth:`state`.

        Raises a clear error naming ``path`` if it is not a checkpoint of this schedule with its state.
        """
        check_schedule_of(path, checkpoint, type(self).__name__, "online")
        if not isinstance(checkpoint.get("online"), dict):
            raise input_error(
                str(path), "online", "the online schedule's state (windows seen, stream, hidden)", "none"
            )
        load_weights(self.net, path, checkpoint=checkpoint)
        states = checkpoint.get("optimizer_states") or []
        self._optimizer_state = states[0] if states else None
        self.load_state(checkpoint["online"])

    def configure_optimizers(self) -> torch.optim.Optimizer:
        opt = super().configure_optimizers()
        if self._optimizer_state is not None:
            opt.load_state_dict(self._optimizer_state)
            self._optimizer_state = None
        return opt

    def training_step(self, item: StreamWindow, batch_idx: int) -> None:
        batch = item.batch
        if item.first:
            self.net.reset()
        elif self._resume_hidden is not None:
            restore_recurrent_state(self.net, self._resume_hidden.to(batch.frames.device))
        self._resume_hidden = None
        start = time.perf_counter()
        with torch.set_grad_enabled(self.learn):
            depths, poses = self.forward_window(batch.frames)
            forwarded = time.perf_counter()
            terms = self.window_loss(depths, poses, batch.K, batch.windows[0])
        where = (
            f"after {self.windows_seen} windows of the stream (file {item.sequence}, its window {item.index})"
        )
        self.check_finite(window_values(depths, poses, terms), where)
        if self.learn:
            self.learning_step(terms.total, (depths, poses), where)
        else:
            self.net.detach()
        end = time.perf_counter()
        T = batch.slice_len
        self.windows_seen += 1
        self.bins_seen += T
        self.busy_s += end - start
        self._accumulate(
            {
                "online/bins_per_s": T / (end - start),
                "online/step_latency_ms": 1e3 * (end - start),
                "online/forward_ms_per_bin": 1e3 * (forwarded - start) / T,
                "online/loss_step_ms": 1e3 * (end - forwarded),
                "train/loss": float(terms.total.detach()),
                "train/cm": float(terms.cm.detach()),
                "train/geo": float(terms.geo.detach()),
            }
        )

    def _accumulate(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self._sums[k] = self._sums.get(k, 0.0) + v
        self._count += 1
        if self._count >= self.log_every:
            self.flush_metrics()

    def flush_metrics(self) -> dict[str, float]:
        """Log the means since the last flush at step = windows seen; returns them."""
        if not self._count:
            return {}
        means = {k: v / self._count for k, v in self._sums.items()}
        if self.logger is not None:
            self.logger.log_metrics(means, step=self.windows_seen)
        self._sums, self._count = {}, 0
        return means

    def on_train_epoch_end(self) -> None:
        self.flush_metrics()
