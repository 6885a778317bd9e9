"""One MLflow run of a training job: params, tags, metrics, artifacts, parent/child runs (docs/design.md §10).

The store (tracking URI, default SQLite store, race-safe experiment creation) comes from
:mod:`evdepth.tracking.mlflow_store`; when a job starts, reopens and finishes its run is
:mod:`evdepth.tracking.run_lifecycle`. This module is what a training run records:

- params: the resolved Hydra config, flattened to dotted keys (``schedule.lr`` ...);
- tags: git commit, CM backend, device, schedule, ``mlflow.parentRunId`` for child runs;
- artifacts: the config YAML, checkpoints, preview images (PNG) and plots.

Lightning logs its metrics through the same run (:class:`RunLogger`).

Resuming (:meth:`TrainingRun.reopen`) continues the run's step axis without duplicates: the run
recomputes what it did after its last checkpoint, and every metric point at a step the run already holds
for that key (logged before the kill) is dropped by :meth:`TrainingRun.log_metrics`, which Lightning's
metrics go through too. So each step of a metric is logged once, and nothing logged before the kill is lost.

A store that goes away mid-run does not stop training (:class:`OutagePolicy`): the failed call is warned
about, metric points are buffered (up to ``max_buffered``, older ones dropped with a warning) and sent when
the store answers again, other records (params, tags, artifacts, the final status) are dropped with a
warning, and the store is left alone for ``retry_after_s`` between tries, so that a dead server costs one
bounded call (MLflow's retries and timeout: :func:`~evdepth.tracking.mlflow_store.configure_http`) per
interval, not one per step. Starting or reopening a run still needs the store: that fails at once.
Non-finite metric values are not logged, with a warning naming them.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lightning.pytorch.loggers import Logger
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from evdepth.errors import input_error
from evdepth.tracking.mlflow_store import flatten_params, open_experiment, resolve_tracking_uri
from evdepth.tracking.run_record import RunRecord
from evdepth.viz import save_png

# MLflow accepts at most this many params / metrics per log_batch call.
_PARAMS_PER_BATCH = 100
_METRICS_PER_BATCH = 1000
PARENT_TAG = "mlflow.parentRunId"


def flatten_config(cfg: Mapping | DictConfig) -> dict[str, str]:
    """Dotted-key params (``schedule.lr`` ...) of a config, resolved; lists kept as their ``str``."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    return flatten_params(cfg)


def _new_points(metrics: Mapping[str, float], step: int, logged: Mapping[str, int]) -> dict[str, float]:
    """The entries of ``metrics`` at ``step`` the run does not hold yet (``logged``: last step per key)."""
    return {k: v for k, v in metrics.items() if step > logged.get(k, -1)}


@dataclass(frozen=True)
class OutagePolicy:
    """What a run does while its store does not answer (module docstring; ``logger.http`` of the config).

    Attributes:
        retry_after_s: seconds the store is left alone after a failed call.
        max_buffered: metric points kept for the store meanwhile (the oldest beyond are dropped).
    """

    retry_after_s: float = 120.0
    max_buffered: int = 10_000


class RunLogger(Logger):
    """Lightning's logger of a :class:`TrainingRun`: its metrics go through :meth:`TrainingRun.log_metrics`
    (no duplicate steps on resume, buffered while the store is away). The run's params are its config
    (:meth:`TrainingRun.log_config`) and its end is :func:`~evdepth.tracking.run_lifecycle.finishing`'s, so
    Lightning's hyper-parameters and end of fit are not logged."""

    def __init__(self, run: TrainingRun) -> None:
        super().__init__()
        self.run = run

    @property
    def name(self) -> str:
        return "mlflow"

    @property
    def version(self) -> str:
        return self.run.run_id

    @rank_zero_only
    def log_hyperparams(self, params: object, *args: object, **kwargs: object) -> None:
        """Nothing: the run's params are the job's resolved config, logged when the run starts."""

    @rank_zero_only
    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        self.run.log_metrics(metrics, step or 0)


class TrainingRun:
    """One MLflow run of a training job (possibly a child of a parent run).

    Create with :meth:`start` (a new run) or :meth:`reopen` (resume into an existing run).
    ``logged_steps``: the last step of each metric the run held when it was reopened (empty for a new run).
    ``policy``: what to do while the store is away (module docstring).
    """

    def __init__(
        self,
        client: MlflowClient,
        record: RunRecord,
        logged_steps: Mapping[str, int] | None = None,
        policy: OutagePolicy | None = None,
    ) -> None:
        self.client = client
        self.record = record
        self.logged_steps = dict(logged_steps or {})
        self.policy = policy or OutagePolicy()
        self._retry_at: float | None = None  # while the store is away: when to try it again (monotonic s)
        self._pending: list[Metric] = []  # metric points not sent yet (the store was away)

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
        policy: OutagePolicy | None = None,
    ) -> TrainingRun:
        """Create a run in ``experiment_name`` (created if missing) of the store at ``tracking_uri``."""
        uri = resolve_tracking_uri(tracking_uri)
        experiment_id = open_experiment(experiment_name, uri)
        client = MlflowClient(tracking_uri=uri)
        all_tags = dict(tags or {})
        if parent_run_id is not None:
            all_tags[PARENT_TAG] = parent_run_id
        run = client.create_run(experiment_id, run_name=run_name, tags=all_tags)
        return cls(client, RunRecord(uri, experiment_id, run.info.run_id, parent_run_id), policy=policy)

    @classmethod
    def reopen(cls, record: RunRecord, policy: OutagePolicy | None = None) -> TrainingRun:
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
        return cls(client, record, logged, policy)

    def lightning_logger(self) -> RunLogger:
        """Lightning's logger writing into this run (metrics with steps, no duplicate steps)."""
        return RunLogger(self)

    def _store(self, what: str, call: Callable[[], object], force: bool = False) -> bool:
        """Make one call to the store; False if it failed or the store is being left alone after a failure
        (``force``: try anyway, e.g. the run's last record). Warns when an outage starts and ends."""
        if self._retry_at is not None and not force and time.monotonic() < self._retry_at:
            return False
        try:
            call()
        except Exception as e:  # MLflow, requests and SQLAlchemy raise many types; all mean "not logged"
            if self._retry_at is None:
                warnings.warn(
                    f"MLflow store {self.record.tracking_uri} did not take {what} of run {self.run_id} "
                    f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); training goes on: "
                    "metrics are buffered, other records dropped, "
                    f"next try in {self.policy.retry_after_s:g} s",
                    stacklevel=3,
                )
            self._retry_at = time.monotonic() + self.policy.retry_after_s
            return False
        if self._retry_at is not None:
            self._retry_at = None
            warnings.warn(f"MLflow store {self.record.tracking_uri} answers again", stacklevel=3)
        return True

    def _record(self, what: str, call: Callable[[], object], force: bool = False) -> None:
        """A non-metric record: made, or dropped with a warning naming it while the store is away."""
        if not self._store(what, call, force):
            warnings.warn(f"run {self.run_id}: {what} not logged (the store is away)", stacklevel=3)

    def _flush(self, force: bool = False) -> None:
        """Send the buffered metric points; keep at most ``policy.max_buffered`` of them when it fails."""
        while self._pending:
            chunk = self._pending[:_METRICS_PER_BATCH]
            if not self._store(
                "metrics", lambda c=chunk: self.client.log_batch(self.run_id, metrics=c), force
            ):
                break
            del self._pending[: len(chunk)]
        overflow = len(self._pending) - self.policy.max_buffered
        if overflow > 0:
            del self._pending[:overflow]
            warnings.warn(
                f"run {self.run_id}: {overflow} metric points dropped (more than logger.http.max_buffered "
                f"= {self.policy.max_buffered} while the store is away)",
                stacklevel=3,
            )

    def log_params(self, params: Mapping[str, str]) -> None:
        items = [Param(k, v) for k, v in params.items()]
        for i in range(0, len(items), _PARAMS_PER_BATCH):
            batch = items[i : i + _PARAMS_PER_BATCH]
            self._record("params", lambda b=batch: self.client.log_batch(self.run_id, params=b))

    def set_tags(self, tags: Mapping[str, object]) -> None:
        items = [RunTag(k, str(v)) for k, v in tags.items() if v is not None]
        if items:
            self._record("tags", lambda: self.client.log_batch(self.run_id, tags=items))

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        """Log finite values at ``step`` (non-finite ones are named in a warning); points at steps the
        reopened run already holds are dropped; buffered while the store is away (module docstring)."""
        fresh = _new_points(metrics, step, self.logged_steps)
        bad = sorted(k for k, v in fresh.items() if v is None or not math.isfinite(float(v)))
        if bad:
            warnings.warn(
                f"run {self.run_id}: non-finite metrics not logged at step {step}: {bad}", stacklevel=2
            )
        now = int(time.time() * 1000)
        self._pending += [Metric(k, float(v), now, step) for k, v in fresh.items() if k not in bad]
        self._flush()

    def log_config(self, cfg: DictConfig, artifact_file: str = "config.yaml", params: bool = True) -> None:
        """The resolved config as params (flattened) and as a YAML artifact."""
        if params:
            self.log_params(flatten_config(cfg))
        self.log_text(OmegaConf.to_yaml(cfg, resolve=True), artifact_file)

    def log_text(self, text: str, artifact_file: str) -> None:
        self._record(artifact_file, lambda: self.client.log_text(self.run_id, text, artifact_file))

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        self._record(str(path), lambda: self.client.log_artifact(self.run_id, str(path), artifact_path))

    def log_images(self, images: Mapping[str, np.ndarray], artifact_path: str) -> None:
        """RGB uint8 images (H, W, 3) as PNG artifacts ``<artifact_path>/<name>.png``."""
        if not images:
            return
        with tempfile.TemporaryDirectory() as tmp:
            for name, rgb in images.items():
                save_png(Path(tmp) / f"{name}.png", rgb)
            self._record(artifact_path, lambda: self.client.log_artifacts(self.run_id, tmp, artifact_path))

    def finish(self, status: str = "FINISHED") -> None:
        """Send what is buffered and mark the run ``status`` (one last try even if the store is away)."""
        self._flush(force=True)
        self._record(
            f"its end ({status})", lambda: self.client.set_terminated(self.run_id, status=status), True
        )
