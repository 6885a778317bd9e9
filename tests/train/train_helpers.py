"""Tiny training configs and a CLI runner shared by the evdepth-train tests (imported by name: this
file's name is unique in the test tree, unlike ``conftest``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_module
from omegaconf import DictConfig

#: Shared by every tiny run: dataset shape, slicing, a few steps, no progress bars.
TINY_DATASET = [
    "dataset.name=tiny_train_test",
    "dataset.height=48",
    "dataset.width=64",
    "dataset.sequence_duration=0.4",
    "dataset.splits.train=2",
    "dataset.splits.val=1",
    "dataset.splits.test=1",
]
TINY_RUN = [
    "backend=batched",
    "callbacks=minimal",
    "loss.window=5",
    "loss.base=2",
    "data.slice_len=10",
    "data.batch_size=2",
    "data.num_workers=0",
    "data.generate_workers=0",
    "trainer.max_epochs=100",
    "trainer.max_steps=4",
    "trainer.log_every_n_steps=1",
    "trainer.val_check_interval=1",
    "trainer.limit_val_batches=1",
    "trainer.enable_progress_bar=false",
    "trainer.enable_model_summary=false",
    "evaluate.max_bins=10",
    "evaluate.image_every=2",
    "evaluate.max_image_windows=1",
    "threads=2",
]
TINY_STREAM = [
    "schedule.stream.sequences=1",
    "schedule.heldout.sequences=1",
    "schedule.heldout.max_bins=10",
    "schedule.heldout.every=2",
    "schedule.log_every=1",
]


def compose_train(overrides: list[str]) -> DictConfig:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def learning_settings(overrides: list[str] | None = None, **changes: object):
    """The :class:`~evdepth.train.recurrent.LearningConfig` of the default train config (with ``overrides``),
    its fields ``changes`` replaced."""
    import dataclasses

    from evdepth.train.job_settings import learning_config

    cfg = compose_train(overrides or [])
    return dataclasses.replace(learning_config(cfg.schedule, cfg.loss), **changes)


def run_cli(
    args: list[str], cwd: Path, timeout: float = 300, env: dict | None = None
) -> subprocess.CompletedProcess:
    """Run ``python -m evdepth.train <args>`` in ``cwd``; fails the test with its output if it fails."""
    full_env = os.environ | {"PYTHONUNBUFFERED": "1"} | (env or {})
    proc = subprocess.run(
        [sys.executable, "-m", "evdepth.train", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full_env,
    )
    return proc
