"""MLflow side of evaluation: fetch a run's checkpoint, log the evaluation back into the run.

The store is the project's (:func:`evdepth.tracking.resolve_tracking_uri`: ``MLFLOW_TRACKING_URI`` or the
project-local SQLite store). Metrics are logged as ``eval/<key>`` (the model), ``eval/baseline/<key>``
(constant depth, zero flow), ``eval/gt_flow/<key>`` (GT-flow reference) and, per evaluated sequence,
``eval/seq/<sequence>/<key>`` and ``eval/seq/<sequence>/baseline/<key>`` (depth); images as PNG artifacts
under ``eval/images/``, the JSON summary under ``eval/`` and the paper's tables as ``eval/tables.md``. A
training run's resolved config (its ``config.yaml`` artifact) is read back by :func:`run_config`.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path

import mlflow
import yaml
from mlflow.entities import Metric
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from evdepth.errors import input_error
from evdepth.eval.evaluate import EvalResult
from evdepth.tracking import resolve_tracking_uri

__all__ = ["download_run_checkpoint", "get_run", "log_evaluation", "resolve_tracking_uri", "run_config"]

#: Name preferred among a run's checkpoint artifacts.
PREFERRED_CHECKPOINT = "last.ckpt"
CHECKPOINT_SUFFIX = ".ckpt"
#: The resolved config a training run logs (:meth:`evdepth.tracking.training_run.TrainingRun.log_config`).
CONFIG_ARTIFACT = "config.yaml"
#: Artifact name (under eval/) of the paper's tables in Markdown.
TABLES_ARTIFACT = "tables.md"
# MLflow accepts at most 1000 metrics per log_batch call.
_METRICS_PER_BATCH = 1000


def get_run(run_id: str, tracking_uri: str) -> mlflow.entities.Run:
    """The run ``run_id``, or a clear error naming the run id and the store if it does not exist."""
    if not isinstance(run_id, str) or not run_id.strip():
        raise input_error("run_id", "run_id", "an MLflow run id", repr(run_id))
    try:
        return MlflowClient(tracking_uri).get_run(run_id)
    except MlflowException as e:
        raise input_error(
            "run_id",
            "run_id",
            f"an existing run in the MLflow store {tracking_uri}",
            f"{run_id!r} ({e.message.splitlines()[0] if e.message else e})",
        ) from e


def _checkpoint_artifacts(client: MlflowClient, run_id: str, path: str | None = None) -> list[str]:
    found = []
    for info in client.list_artifacts(run_id, path):
        if info.is_dir:
            found += _checkpoint_artifacts(client, run_id, info.path)
        elif info.path.endswith(CHECKPOINT_SUFFIX):
            found.append(info.path)
    return found


def download_run_checkpoint(
    run_id: str, tracking_uri: str, dst: str | os.PathLike, artifact_path: str | None = None
) -> Path:
    """Download a checkpoint artifact of run ``run_id`` into ``dst``; returns the local file.

    ``artifact_path`` picks one; by default the run's ``last.ckpt`` if it has one, else the last ``*.ckpt``
    in name order (step-numbered names sort by step).
    """
    get_run(run_id, tracking_uri)
    client = MlflowClient(tracking_uri)
    if artifact_path is None:
        found = _checkpoint_artifacts(client, run_id)
        if not found:
            raise input_error(
                f"run {run_id}", "artifacts", f"a checkpoint artifact (*{CHECKPOINT_SUFFIX})", "none logged"
            )
        preferred = [p for p in found if Path(p).name == PREFERRED_CHECKPOINT]
        artifact_path = preferred[0] if preferred else sorted(found)[-1]
    Path(dst).mkdir(parents=True, exist_ok=True)
    try:
        local = mlflow.artifacts.download_artifacts(
            run_id=run_id, artifact_path=artifact_path, dst_path=str(dst), tracking_uri=tracking_uri
        )
    except MlflowException as e:
        raise input_error(
            f"run {run_id}",
            "ckpt_artifact",
            "an artifact of the run",
            f"{artifact_path!r} ({e.message.splitlines()[0] if e.message else e})",
        ) from e
    return Path(local)


def run_config(run_id: str, tracking_uri: str) -> dict | None:
    """The resolved config run ``run_id`` logged as its ``config.yaml`` artifact (plain containers); None if
    it has none. A file that is not a YAML mapping is a clear error naming it."""
    client = MlflowClient(tracking_uri)
    if CONFIG_ARTIFACT not in {info.path for info in client.list_artifacts(run_id)}:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        local = Path(client.download_artifacts(run_id, CONFIG_ARTIFACT, tmp))
        text = local.read_text()
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise input_error(f"run {run_id}", CONFIG_ARTIFACT, "the YAML config of a training run", e) from e
    if not isinstance(values, dict):
        raise input_error(f"run {run_id}", CONFIG_ARTIFACT, "a YAML mapping", type(values).__name__)
    return values


def mlflow_name(name: str) -> str:
    """``name`` with every character MLflow refuses in a metric key (all but letters, digits, ``_ - . /``
    and spaces) replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_\-. /]", "_", name)


def log_evaluation(
    run_id: str,
    tracking_uri: str,
    result: EvalResult,
    json_path: str | os.PathLike,
    image_dir: str | os.PathLike | None,
    step: int = 0,
    tables_markdown: str | None = None,
) -> None:
    """Log ``result`` into run ``run_id`` (module docstring for the key layout) at ``step``;
    ``tables_markdown``: the paper's tables (:mod:`evdepth.eval.tables`), logged as ``eval/tables.md``."""
    client = MlflowClient(tracking_uri)
    now = int(time.time() * 1000)
    metrics = [Metric(f"eval/{k}", float(v), now, step) for k, v in result.metrics.items()]
    metrics += [Metric(f"eval/baseline/{k}", float(v), now, step) for k, v in result.baseline.items()]
    metrics += [Metric(f"eval/gt_flow/{k}", float(v), now, step) for k, v in result.reference.items()]
    for name, figures in result.per_sequence.items():
        prefix = f"eval/seq/{mlflow_name(name)}"
        metrics += [Metric(f"{prefix}/{k}", float(v), now, step) for k, v in figures.items()]
        baseline = result.per_sequence_baseline.get(name, {})
        metrics += [Metric(f"{prefix}/baseline/{k}", float(v), now, step) for k, v in baseline.items()]
    metrics.append(Metric("eval/n_frames", float(result.n_frames), now, step))
    metrics.append(Metric("eval/n_disparity_frames", float(result.n_disparity_frames), now, step))
    for i in range(0, len(metrics), _METRICS_PER_BATCH):
        client.log_batch(run_id, metrics=metrics[i : i + _METRICS_PER_BATCH])
    client.log_artifact(run_id, str(json_path), "eval")
    if tables_markdown:
        client.log_text(run_id, tables_markdown, f"eval/{TABLES_ARTIFACT}")
    if image_dir is not None and any(Path(image_dir).iterdir()):
        client.log_artifacts(run_id, str(image_dir), "eval/images")
