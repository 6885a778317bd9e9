"""Experiment tracking: the MLflow store (embedded SQLite by default), experiments, runs (docs/design.md §10).

- :mod:`~evdepth.tracking.mlflow_store`: where the store is, experiments, :func:`tracked_run` (exported here);
- :mod:`~evdepth.tracking.training_run`: :class:`TrainingRun`, one MLflow run of a training job;
- :mod:`~evdepth.tracking.run_lifecycle`: a training job's run started with its tags, reopened, finished;
- :mod:`~evdepth.tracking.sweep`: the parent run of a Hydra multirun sweep.

The last three import Lightning or Hydra and are not imported here, so that ``import evdepth.tracking``
costs only mlflow (the eval app). Use this package from apps and training code only, never from backends,
model, geometry, loss, events or sim code.
"""

from evdepth.tracking.mlflow_store import (
    TrackingStoreError,
    default_tracking_uri,
    flatten_params,
    git_revision,
    open_experiment,
    resolve_tracking_uri,
    tracked_run,
)

__all__ = [
    "TrackingStoreError",
    "default_tracking_uri",
    "flatten_params",
    "git_revision",
    "open_experiment",
    "resolve_tracking_uri",
    "tracked_run",
]
