"""The offline schedule (docs/design.md §7): dataset epochs of lockstep batches, TBPTT over loss windows.

Each training batch is a :class:`~evdepth.data.datamodule.ClipBatch` of B slices of L bins (new
sequences, so the recurrent state is reset first). The net steps through the bins; after every
window of T bins the window's depth maps and poses give T flow maps, the loss ``L_CM + λ·L_geo``
is computed, one Adam step is taken (gradient clip) and the state is detached. One optimiser step
per window, so Lightning's ``global_step`` counts learning steps. ``train/steps_skipped`` counts the
windows of a batch without a learning step (no gradient path; under DDP: on no rank).

Validation: the same forward over the val slices without learning; logs ``val/loss``, ``val/cm``,
``val/geo`` and ``val/rsat`` (mean RSAT of the windows, docs/design.md §4).
"""

from __future__ import annotations

import time

import torch

from evdepth.data.datamodule import ClipBatch
from evdepth.errors import input_error
from evdepth.loss.window import window_rsat
from evdepth.train.recurrent import RecurrentSchedule


class OfflineSchedule(RecurrentSchedule):
    """Offline TBPTT training over :class:`ClipBatch` values (see module docstring)."""

    def _check_batch(self, batch: ClipBatch) -> None:
        if batch.window != self.learning.window:
            raise input_error(
                "data", "window", f"T={self.learning.window} bins (schedule.window)", batch.window
            )

    def training_step(self, batch: ClipBatch, batch_idx: int) -> None:
        self._check_batch(batch)
        T = batch.window
        self.net.reset()  # a batch holds new sequences
        start = time.perf_counter()
        totals, cms, geos, steps = [], [], [], 0
        for w, events in enumerate(batch.windows):
            depths, poses = self.forward_window(batch.frames[:, w * T : (w + 1) * T])
            terms = self.window_loss(depths, poses, batch.K, events)
            steps += self.learning_step(terms.total, (depths, poses))
            totals.append(terms.total.detach())
            cms.append(terms.cm.detach())
            geos.append(terms.geo.detach())
        self.net.reset()
        B = batch.batch_size
        # Learning throughput of this batch: windows of B slices per second (forward, loss, steps).
        self.log("train/windows_per_s", B * len(batch.windows) / (time.perf_counter() - start), batch_size=B)
        self.log("train/loss", torch.stack(totals).mean(), prog_bar=True, batch_size=B)
        self.log("train/cm", torch.stack(cms).mean(), batch_size=B)
        self.log("train/geo", torch.stack(geos).mean(), batch_size=B)
        self.log("train/steps_skipped", float(len(batch.windows) - steps), batch_size=B)

    @torch.no_grad()
    def validation_step(self, batch: ClipBatch, batch_idx: int) -> None:
        self._check_batch(batch)
        T = batch.window
        self.net.reset()
        totals, cms, geos, rsats = [], [], [], []
        for w, events in enumerate(batch.windows):
            depths, poses = self.forward_window(batch.frames[:, w * T : (w + 1) * T])
            terms = self.window_loss(depths, poses, batch.K, events)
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
