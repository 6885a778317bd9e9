"""Sweeps (Hydra multirun): one MLflow parent run per sweep, every job a child run.

:class:`ParentRunCallback` (registered in ``conf/train.yaml`` under ``hydra.callbacks``) runs in the
launching process before any job starts: it creates the store and the experiment and opens the parent
run, and records it in ``<sweep dir>/parent_run.json``. Jobs — in parallel joblib processes or on
SLURM — only read that file (:func:`sweep_parent`), so no two jobs race to create the store or the
experiment. At the end of the sweep the parent run is marked finished.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

from evdepth.atomic import atomic_path
from evdepth.tracking.run_record import RunRecord

PARENT_FILE = "parent_run.json"


class ParentRunCallback(Callback):
    """Open an MLflow parent run for a multirun sweep (module docstring)."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if not config.logger.enabled:
            return
        from evdepth.tracking.mlflow_store import configure_http
        from evdepth.tracking.training_run import TrainingRun

        configure_http(config.logger)
        sweep_dir = Path(config.hydra.sweep.dir)
        name = config.logger.run_name or f"sweep-{sweep_dir.name}"
        run = TrainingRun.start(
            config.logger.tracking_uri,
            config.logger.experiment_name,
            run_name=name,
            tags={"evdepth.role": "sweep", "evdepth.sweep_dir": str(sweep_dir.resolve())},
        )
        run.log_text(" ".join(config.hydra.overrides.task), "sweep_overrides.txt")
        with atomic_path(sweep_dir / PARENT_FILE) as tmp:
            tmp.write_text(json.dumps(asdict(run.record), indent=2))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        path = Path(config.hydra.sweep.dir) / PARENT_FILE
        if config.logger.enabled and path.is_file():
            from evdepth.tracking.training_run import TrainingRun

            TrainingRun.reopen(RunRecord(**json.loads(path.read_text()))).finish()


def sweep_parent() -> RunRecord | None:
    """The parent run of the sweep this job belongs to (None outside a multirun or without one)."""
    if not HydraConfig.initialized():
        return None
    hc = HydraConfig.get()
    if hc.mode != RunMode.MULTIRUN:
        return None
    path = Path(hc.sweep.dir) / PARENT_FILE
    return RunRecord(**json.loads(path.read_text())) if path.is_file() else None
