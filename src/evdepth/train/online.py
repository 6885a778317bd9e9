"""The online schedule (DESIGN.md §7): one continuous event stream, batch 1, a learning step every T bins.

The stream is the bins of a list of sequence files played one after another (optionally several
passes), delivered as loss windows of T bins in stream order (:class:`EventStream`). The net runs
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
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.utils.data import IterableDataset

from evdepth.backends import CMBackend
from evdepth.data.datamodule import ClipBatch, collate_clips
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.events.clip import make_clip
from evdepth.train.checkpoints import check_schedule_of, load_net_weights
from evdepth.train.recurrent import (
    LearningConfig,
    RecurrentSchedule,
    recurrent_state,
    restore_recurrent_state,
)


@dataclass
class StreamWindow:
    """One loss window of the stream: ``batch`` (B = 1, L = T), its origin, whether a sequence starts."""

    batch: ClipBatch
    sequence: int
    index: int
    first: bool

    def to(self, device: torch.device | str) -> StreamWindow:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["batch"] = self.batch.to(device)
        return StreamWindow(**values)


@dataclass(frozen=True)
class StreamPosition:
    """Where window number ``window`` (0-based, in stream order) of an :class:`EventStream` lies:
    pass ``pass_index``, file ``sequence`` of the list, window ``index`` of that file (its bins
    ``index·T … (index + 1)·T − 1``)."""

    window: int
    pass_index: int
    sequence: int
    index: int


class EventStream(IterableDataset):
    """The windows of T bins of ``files``, file after file, in time order (``passes`` times over the list).

    The last ``n_bins % T`` bins of each file are not part of any window. ``max_windows`` (if given)
    ends the stream early (counted from the stream's beginning). ``start`` skips the stream's first
    ``start`` windows without reading them: a resumed stream continues at window ``start``.
    """

    def __init__(
        self,
        files: Sequence[str | os.PathLike],
        window: int,
        min_events: int = 10,
        passes: int = 1,
        max_windows: int | None = None,
        start: int = 0,
    ) -> None:
        if not files:
            raise input_error("schedule.stream", "files", "at least one sequence file", "none")
        if isinstance(passes, bool) or not isinstance(passes, int) or passes < 1:
            raise input_error("schedule.stream", "passes", "an integer >= 1", repr(passes))
        self.files = [str(f) for f in files]
        self.window, self.min_events, self.passes, self.max_windows = window, min_events, passes, max_windows
        self.n_bins = []
        for path in self.files:
            with SequenceFile(path) as sf:
                if sf.n_bins < window:
                    raise input_error(path, "bins", f"at least window={window} bins", sf.n_bins)
                self.n_bins.append(sf.n_bins)
        if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start <= self.total_windows:
            raise input_error(
                "schedule.stream",
                "start",
                f"a window in [0, {self.total_windows}], the windows of this stream (sequences, passes, "
                "max_windows)",
                repr(start),
            )
        self.start = start

    @property
    def total_windows(self) -> int:
        """Windows of the whole stream (all passes, ``max_windows`` applied), with those before ``start``."""
        n = self.passes * sum(n // self.window for n in self.n_bins)
        return n if self.max_windows is None else min(n, self.max_windows)

    def __len__(self) -> int:
        return self.total_windows - self.start

    def position(self, window: int) -> StreamPosition:
        """The pass, file and window in the file of stream window ``window`` (0-based)."""
        per_file = [n // self.window for n in self.n_bins]
        pass_index, rest = divmod(window, sum(per_file))
        for sequence, count in enumerate(per_file):
            if rest < count:
                return StreamPosition(window, pass_index, sequence, rest)
            rest -= count
        raise AssertionError("unreachable: rest < sum(per_file)")

    def layout(self) -> dict[str, Any]:
        """What identifies the stream for a resume: file names, their bins, T and passes."""
        return {
            "files": [Path(f).name for f in self.files],
            "n_bins": list(self.n_bins),
            "window": self.window,
            "passes": self.passes,
        }

    def check_layout(self, layout: dict[str, Any], source: str) -> None:
        """A clear error (naming ``source``, the checkpoint) if ``layout`` is not this stream's."""
        mine = self.layout()
        for key, value in mine.items():
            if layout.get(key) != value:
                raise input_error(
                    source,
                    f"online.stream.{key}",
                    f"the configured stream's {key} {value!r} (resume with the stream the run started with)",
                    repr(layout.get(key)),
                )

    def __iter__(self) -> Iterator[StreamWindow]:
        T = self.window
        if self.start >= self.total_windows:
            return
        first = self.position(self.start)
        produced = self.start
        for pass_index in range(first.pass_index, self.passes):
            for s, path in enumerate(self.files):
                if (pass_index, s) < (first.pass_index, first.sequence):
                    continue
                begin = first.index if (pass_index, s) == (first.pass_index, first.sequence) else 0
                with SequenceFile(path) as sf:
                    for w in range(begin, sf.n_bins // T):
                        if produced == self.total_windows:
                            return
                        start, stop = w * T, (w + 1) * T
                        gt = sf.read_gt(start, stop)
                        gt.pop("cam_pose", None)
                        clip = make_clip(
                            sf.read_bins(start, stop),
                            sf.K,
                            sf.height,
                            sf.width,
                            self.min_events,
                            t_edges=sf.t_edges[start : stop + 1],
                            **gt,
                        )
                        yield StreamWindow(collate_clips([clip], T, self.min_events), s, w, w == 0)
                        produced += 1


def first_item(items: list[StreamWindow]) -> StreamWindow:
    """DataLoader collate for a stream (batch size 1): the window itself."""
    return items[0]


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
        load_net_weights(self.net, path)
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
        if self.learn:
            self.learning_step(terms.total, (depths, poses))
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
