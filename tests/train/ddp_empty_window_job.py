"""Offline training where some ranks' loss windows have no gradient path (run by test_train_ddp.py).

``python ddp_empty_window_job.py OUT_DIR DEVICES``: DEVICES = 2 trains with Lightning DDP over 2 CPU
processes (Lightning starts rank 1 by running this file again), 1 in a single process.

Two batches of one slice, two windows of T = 5 bins each. Batch 0: rank 0's windows hold events, rank 1's
hold none; batch 1: no rank's windows hold events. ``geo_weight = 0`` and the backend returns constant
images for a window without events (as a backend may, to skip work), so rank 1's loss has no gradient
path in batch 0 and no rank's has in batch 1. Each rank writes ``OUT_DIR/rank<r>.json``: per window
whether a learning step was taken, the Adam step count, a checksum of its weights and the last
``train/steps_skipped``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from evdepth.backends.batched import BatchedBackend
from evdepth.data.datamodule import ClipBatch
from evdepth.events.batch import EventBatch
from evdepth.geometry import make_intrinsics
from evdepth.model import DepthPoseNet
from evdepth.train.offline import OfflineSchedule
from evdepth.train.step import LearningConfig

H, W, T, WINDOWS, EVENTS_PER_BIN = 48, 64, 5, 2, 200


class ConstantWhenEmpty(BatchedBackend):
    """The batched backend, but a call without events returns constant zero images (no autograd graph)."""

    def _warp_splat(self, xy, z, bin, p, batch, flows, base, shape):
        if len(z) == 0:
            B, T_, _, height, width = flows.shape
            zeros = flows.new_zeros(B, 2, T_ + 1, height, width)
            return zeros, zeros.clone()
        return super()._warp_splat(xy, z, bin, p, batch, flows, base, shape)


def window_events(with_events: bool, seed: int) -> EventBatch:
    """One window (B = 1) of events at random pixels inside the image, or none."""
    n = EVENTS_PER_BIN * T if with_events else 0
    rng = np.random.default_rng(seed)
    bins = np.repeat(np.arange(T), EVENTS_PER_BIN)[:n]
    z = bins + np.sort(rng.uniform(0, 1, size=(T, EVENTS_PER_BIN)), axis=1).reshape(-1)[:n]
    xy = np.stack([rng.uniform(2, W - 3, n), rng.uniform(2, H - 3, n)], axis=1)
    return EventBatch(
        xy=torch.tensor(xy, dtype=torch.float32),
        z=torch.tensor(z, dtype=torch.float32),
        bin=torch.tensor(bins, dtype=torch.int64),
        p=torch.tensor(rng.choice([-1.0, 1.0], n), dtype=torch.float32),
        batch=torch.zeros(n, dtype=torch.int64),
        B=1,
        T=T,
    )


class RankBatches(Dataset):
    """Batch 0: events on rank 0 only; batch 1: no events anywhere (module docstring)."""

    def __len__(self) -> int:
        return 2

    def __getitem__(self, i: int) -> ClipBatch:
        rank = torch.distributed.get_rank() if torch.distributed.is_initialized() else 0
        with_events = i == 0 and rank == 0
        gen = torch.Generator().manual_seed(10 * i + rank)
        frames = torch.rand(1, WINDOWS * T, 2, H, W, generator=gen) * with_events
        K = make_intrinsics(40.0, 40.0, (W - 1) / 2, (H - 1) / 2)
        return ClipBatch(
            frames=frames,
            K=torch.as_tensor(K, dtype=torch.float32)[None],
            windows=[window_events(with_events, seed=10 * i + w) for w in range(WINDOWS)],
            window=T,
        )


class RecordingSchedule(OfflineSchedule):
    """The offline schedule, recording whether each learning step was taken."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.stepped: list[bool] = []

    def learning_step(self, loss, outputs=(), where="in a learning step") -> bool:
        took = super().learning_step(loss, outputs, where)
        self.stepped.append(bool(took))
        return took


def run(out_dir: Path, devices: int) -> dict:
    """Train on :class:`RankBatches`; returns (and writes) this rank's record."""
    torch.set_num_threads(1)
    L.seed_everything(0, verbose=False)
    learning = LearningConfig(
        lr=1e-4,
        grad_clip=1.0,
        geo_weight=0.0,
        window=T,
        base=2,
        guard_weight=0.0,
        guard_rotation=0.1,
        guard_translation=0.25,
        geo_direction="later_to_earlier",
        variant="self_supervised",
        fused_adam=True,
    )
    module = RecordingSchedule(DepthPoseNet(), ConstantWhenEmpty(), learning)
    trainer = L.Trainer(
        accelerator="cpu",
        devices=devices,
        strategy="ddp" if devices > 1 else "auto",
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        use_distributed_sampler=False,
        limit_val_batches=0,
        num_sanity_val_steps=0,
    )
    trainer.fit(module, train_dataloaders=DataLoader(RankBatches(), batch_size=None))
    opt = trainer.optimizers[0]
    record = {
        "rank": trainer.global_rank,
        "stepped": module.stepped,
        "adam_steps": [int(s["step"]) for s in opt.state.values()][:1],
        "checksum": float(sum(p.detach().double().abs().sum() for p in module.net.parameters())),
        "steps_skipped": float(trainer.callback_metrics["train/steps_skipped"]),
    }
    with open(out_dir / f"rank{trainer.global_rank}.json", "w") as fh:
        json.dump(record, fh)
    return record


if __name__ == "__main__":
    run(Path(sys.argv[1]), int(sys.argv[2]))
