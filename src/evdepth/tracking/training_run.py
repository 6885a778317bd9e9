"""One MLflow run of a training job: params, tags, metrics, artifacts, parent/child runs (docs/design.md §10).

The store (tracking URI, default SQLite store, race-safe experiment creation) comes from
:mod:`evdepth.tracking.mlflow_store`; when a job starts, reopens and finishes its run is
:mod:`evdepth.tracking.run_lifecycle`. This module is what a training run records:

- params: the resolved Hydra config, flattened to dotted keys (``schedule.lr`` ...);
- tags: git commit, CM backend, device, schedule, ``mlflow.parentRunId`` for child runs;
- artifacts: the config YAML, checkpoints, preview images (PNG) and plots.

Lightning's ``MLFlowLogger`` is attached to the same run (same tracking URI and run id) for metrics.

Resuming (:meth:`TrainingRun.reopen`) continues the run's step axis without duplicates: the run
recomputes what it did after its last checkpoint, and every metric point at a step the run already holds
for that key (logged before the kill) is dropped, by :meth:`TrainingRun.log_metrics` and by the Lightning
logger alike. So each step of a metric is logged once, and nothing logged before the kill is lost.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from mlflow.entities import Param, RunTag
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from evdepth.errors import input_error
from evdepth.tracking.mlflow_store import flatten_params, open_experiment, resolve_tracking_uri
from evdepth.train.checkpoints import RunRecord
from evdepth.viz import save_png

# MLflow accepts at most this many params per log_batch call.
_PARAMS_PER_BATCH = 100
PARENT_TAG = "mlflow.parentRunId"


def flatten_config(cfg: Mapping | DictConfig) -> dict[str, str]:
    """Dotted-key params (``schedule.lr`` ...) of a config, resolved; lists kept as their ``str``."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    return flatten_params(cfg)


def _new_points(metrics: Mapping[str, float], step: int, logged: Mapping[str, int]) -> dict[str, float]:
    """The entries of ``metrics`` at ``step`` the run does not hold yet (``logged``: last step per key)."""
    return {k: v for k, v in metrics.items() if step > logged.get(k, -1)}


class ContinuingMLFlowLogger(MLFlowLogger):
    """Lightning's MLflow logger that drops points at steps a resumed run already holds (module docstring).

    Args:
        logged_steps: the last step logged per metric key before the resume.
        **kwargs: as :class:`~lightning.pytorch.loggers.MLFlowLogger`.
    """

    def __init__(self, logged_steps: Mapping[str, int], **kwargs) -> None:
        super().__init__(**kwargs)
        self.logged_steps = dict(logged_steps)

    @rank_zero_only
    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        fresh = _new_points(metrics, step or 0, self.logged_steps)
        if fresh:
            super().log_metrics(fresh, step)


class TrainingRun:
    """One MLflow run of a training job (possibly a child of a parent run).

    Create with :meth:`start` (a new run) or :meth:`reopen` (resume into an existing run).
    ``logged_steps``: the last step of each metric the run held when it was reopened (empty for a new run).
    """

    def __init__(
        self, client: MlflowClient, record: RunRecord, logged_steps: Mapping[str, int] | None = None
    ) -> None:
        self.client = client
        self.record = record
        self.logged_steps = dict(logged_steps or {})

    @property
    def run_id(self) -> str:
        return self.record.run_id

    @classmethod
    def start(
        cls,
        tracking_uri: str | None,
        experiment_name: str,
        run_name: str | None = None,
        parent_run_id: str | None = None,
        tags: Mapping[str, str] | None = None,
    ) -> TrainingRun:
        """Create a run in ``experiment_name`` (created if missing) of the store at ``tracking_uri``."""
        uri = resolve_tracking_uri(tracking_uri)
        experiment_id = open_experiment(experiment_name, uri)
        client = MlflowClient(tracking_uri=uri)
        all_tags = dict(tags or {})
        if parent_run_id is not None:
            all_tags[PARENT_TAG] = parent_run_id
        run = client.create_run(experiment_id, run_name=run_name, tags=all_tags)
        return cls(client, RunRecord(uri, experiment_id, run.info.run_id, parent_run_id))

    @classmethod
    def reopen(cls, record: RunRecord) -> TrainingRun:
        """Attach to the existing run of ``record`` (resume); raises a clear error if it is gone."""
        client = MlflowClient(tracking_uri=record.tracking_uri)
        try:
            run = client.get_run(record.run_id)
        except Exception as e:  # MlflowException for a missing run, connection errors for a dead store
            raise input_error(
                "resume",
                "run.json run_id",
                f"a run of the store {record.tracking_uri}",
                f"{record.run_id} ({type(e).__name__}: {str(e).splitlines()[0]})",
            ) from e
        logged = {
            key: max((m.step for m in client.get_metric_history(record.run_id, key)), default=-1)
            for key in run.data.metrics
        }
        client.update_run(record.run_id, status="RUNNING")
        return cls(client, record, logged)

    def lightning_logger(self) -> MLFlowLogger:
        """Lightning's MLflow logger writing into this run (metrics with steps, no duplicate steps)."""
        return ContinuingMLFlowLogger(
            self.logged_steps, tracking_uri=self.record.tracking_uri, run_id=self.run_id, log_model=False
        )

    def log_params(self, params: Mapping[str, str]) -> None:
        items = [Param(k, v) for k, v in params.items()]
        for i in range(0, len(items), _PARAMS_PER_BATCH):
            self.client.log_batch(self.run_id, params=items[i : i + _PARAMS_PER_BATCH])

    def set_tags(self, tags: Mapping[str, object]) -> None:
        items = [RunTag(k, str(v)) for k, v in tags.items() if v is not None]
        if items:
            self.client.log_batch(self.run_id, tags=items)

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        """Log finite values at ``step``; points at steps the reopened run already holds are dropped."""
        for k, v in _new_points(metrics, step, self.logged_steps).items():
            if v is not None and np.isfinite(v):
                self.client.log_metric(self.run_id, k, float(v), step=step)

    def log_config(self, cfg: DictConfig, artifact_file: str = "config.yaml", params: bool = True) -> None:
        """The resolved config as params (flattened) and as a YAML artifact."""
        if params:
            self.log_params(flatten_config(cfg))
        self.log_text(OmegaConf.to_yaml(cfg, resolve=True), artifact_file)

    def log_text(self, text: str, artifact_file: str) -> None:
        self.client.log_text(self.run_id, text, artifact_file)

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_images(self, images: Mapping[str, np.ndarray], artifact_path: str) -> None:
        """RGB uint8 images (H, W, 3) as PNG artifacts ``<artifact_path>/<name>.png``."""
        if not images:
            return
        with tempfile.TemporaryDirectory() as tmp:
            for name, rgb in images.items():
                save_png(Path(tmp) / f"{name}.png", rgb)
            self.client.log_artifacts(self.run_id, tmp, artifact_path)

    def finish(self, status: str = "FINISHED") -> None:
        self.client.set_terminated(self.run_id, status=status)
