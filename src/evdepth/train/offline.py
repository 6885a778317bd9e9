"""The offline schedule (docs/design.md §7): dataset epochs of lockstep batches, TBPTT over loss windows.

Each training batch is a :class:`~evdepth.data.datamodule.ClipBatch` of B slices of L bins (new
sequences, so the recurrent state is reset first). The net steps through the bins; after every
window of T bins the window's depth maps and poses give T flow maps, the loss ``L_CM + λ·L_geo``
is computed, one Adam step is taken (gradient clip) and the state is detached. One optimiser step
per window, so Lightning's ``global_step`` counts learning steps, and ``trainer.max_steps`` is exact in them:
a batch stops at the window whose step reaches it (Lightning itself checks the limit between batches only,
so a batch of 5 windows would overshoot ``max_steps=3`` by 2). ``train/steps_skipped`` counts the
windows of a batch without a learning step (no gradient path; under DDP: on no rank).

Validation: the same forward over the val slices without learning; logs ``val/loss``, ``val/cm``,
``val/geo`` and ``val/rsat`` (mean RSAT of the windows, docs/design.md §4).

Resume: a checkpoint holds, besides Lightning's weights, Adam state and loop counters, the global random
states (torch, CUDA, numpy, Python; :func:`random_states`) and — in the
:class:`~evdepth.train.training_data.DataPosition` callback's state — the epoch and batches done, from which
the resumable data order (:mod:`evdepth.train.training_data`) continues: a resumed run computes the losses
of the uninterrupted one, step for step.
"""

from __future__ import annotations

import random
import time
from typing import Any

import numpy as np
import torch

from evdepth.data.datamodule import ClipBatch
from evdepth.errors import input_error
from evdepth.loss.window import window_rsat
from evdepth.train.recurrent import RecurrentSchedule, window_values


def random_states() -> dict[str, Any]:
    """The global random states of torch (CPU, every CUDA device), numpy and Python as tensors and plain
    values, as a checkpoint read with ``weights_only=True`` takes them (numpy's MT19937 key: int64 tensor)."""
    # The legacy global numpy state on purpose: it is what library code drawing from np.random uses.
    numpy_state = np.random.get_state(legacy=False)  # noqa: NPY002
    key = torch.from_numpy(numpy_state["state"]["key"].astype(np.int64))
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": numpy_state | {"state": {"key": key, "pos": int(numpy_state["state"]["pos"])}},
        "python": random.getstate(),
    }


def set_random_states(states: dict[str, Any]) -> None:
    """Restore what :func:`random_states` returned (CUDA states only where this machine has the devices)."""
    torch.set_rng_state(states["torch"])
    if states["cuda"] and torch.cuda.is_available() and len(states["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(states["cuda"])
    numpy_state = states["numpy"]
    key = numpy_state["state"]["key"].numpy().astype(np.uint32)
    numpy_state = numpy_state | {"state": {"key": key, "pos": numpy_state["state"]["pos"]}}
    np.random.set_state(numpy_state)  # noqa: NPY002
    random.setstate(states["python"])


def window_gt(batch: ClipBatch, w: int) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """GT depth (B, T, H, W) at the end edges of window ``w``'s bins and its relative poses (B, T, 6), each
    None where the batch carries none."""
    T = batch.window
    depth = None if batch.depth is None else batch.depth[:, w * T + 1 : (w + 1) * T + 1]
    pose = None if batch.rel_pose is None else batch.rel_pose[:, w * T : (w + 1) * T]
    return depth, pose


class OfflineSchedule(RecurrentSchedule):
    """Offline TBPTT training over :class:`ClipBatch` values (see module docstring)."""

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        super().on_save_checkpoint(checkpoint)
        checkpoint["random_states"] = random_states()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        if "random_states" in checkpoint:  # absent from checkpoints written before they were recorded
            set_random_states(checkpoint["random_states"])

    def _check_batch(self, batch: ClipBatch) -> None:
        if batch.window != self.learning.window:
            raise input_error("data", "window", f"T={self.learning.window} bins (loss.window)", batch.window)

    def training_step(self, batch: ClipBatch, batch_idx: int) -> None:
        self._check_batch(batch)
        T = batch.window
        self.net.reset()  # a batch holds new sequences
        start = time.perf_counter()
        totals, cms, geos, steps = [], [], [], 0
        for w, events in enumerate(batch.windows):
            if self._step_limit_reached():
                break
            depths, poses = self.forward_window(batch.frames[:, w * T : (w + 1) * T])
            terms = self.window_loss(depths, poses, batch.K, events, *window_gt(batch, w))
            where = (
                f"after {self.global_step} learning steps "
                f"(epoch {self.current_epoch}, batch {batch_idx}, window {w} of it)"
            )
            self.check_finite(window_values(depths, poses, terms), where)
            steps += self.learning_step(terms.total, (depths, poses), where)
            totals.append(terms.total.detach())
            cms.append(terms.cm.detach())
            geos.append(terms.geo.detach())
        self.net.reset()
        B = batch.batch_size
        # Learning throughput of this batch: windows of B slices per second (forward, loss, steps).
        self.log("train/windows_per_s", B * len(totals) / (time.perf_counter() - start), batch_size=B)
        self.log("train/loss", torch.stack(totals).mean(), prog_bar=True, batch_size=B)
        self.log("train/cm", torch.stack(cms).mean(), batch_size=B)
        self.log("train/geo", torch.stack(geos).mean(), batch_size=B)
        self.log("train/steps_skipped", float(len(totals) - steps), batch_size=B)

    def _step_limit_reached(self) -> bool:
        """True once ``trainer.max_steps`` learning steps are taken (-1: no limit): the rest of the batch is
        not learned from, so the limit holds in learning steps, not in batches (the ranks of DDP take their
        steps together, so they stop at the same window)."""
        max_steps = self.trainer.max_steps
        return max_steps is not None and 0 <= max_steps <= self.global_step

    @torch.no_grad()
    def validation_step(self, batch: ClipBatch, batch_idx: int) -> None:
        self._check_batch(batch)
        T = batch.window
        self.net.reset()
        totals, cms, geos, rsats = [], [], [], []
        for w, events in enumerate(batch.windows):
            depths, poses = self.forward_window(batch.frames[:, w * T : (w + 1) * T])
            terms = self.window_loss(depths, poses, batch.K, events, *window_gt(batch, w))
            totals.append(terms.total)
            cms.append(terms.cm)
            geos.append(terms.geo)
            rsats.append(window_rsat(terms.flows, events, self.backend).mean())
            if batch_idx == 0 and w == len(batch.windows) - 1:
                gt = None if batch.depth is None else batch.depth[:, (w + 1) * T]
                self.preview = self.make_preview(terms, depths, events, gt)
        self.net.reset()
        B = batch.batch_size
        self.log("val/loss", torch.stack(totals).mean(), prog_bar=True, batch_size=B, sync_dist=True)
        self.log("val/cm", torch.stack(cms).mean(), batch_size=B, sync_dist=True)
        self.log("val/geo", torch.stack(geos).mean(), batch_size=B, sync_dist=True)
        self.log("val/rsat", torch.stack(rsats).mean(), prog_bar=True, batch_size=B, sync_dist=True)
