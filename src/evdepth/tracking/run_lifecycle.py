"""The life of a training job's MLflow run: started with its tags, reopened on resume, finished.

Each function takes the ``logger`` section of the job's config and, to tag its runs, the job's
:class:`JobTags` (built from the config by :func:`evdepth.train.job_settings.job_tags`); the whole resolved
config is only what a run records (params, ``config.yaml``).

Only rank 0 of a job with ``logger.enabled`` logs (:func:`logs_to_mlflow`); elsewhere :func:`start_run`
and :func:`reopen_run` return None, and :func:`finishing` accepts None, so callers need no branches.
A resumed job reopens the run named by the ``run.json`` next to its checkpoints
(:mod:`evdepth.train.checkpoints`) and logs into it again (:mod:`evdepth.tracking.training_run`).
"""

from __future__ import annotations

import platform
import time
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from omegaconf import DictConfig, OmegaConf

from evdepth.checks import check_int, check_number
from evdepth.errors import input_error
from evdepth.tracking.mlflow_store import configure_http, git_revision
from evdepth.tracking.run_record import RUN_FILE, describe_changes, read_run_record
from evdepth.tracking.training_run import OutagePolicy, TrainingRun


@dataclass(frozen=True)
class JobTags:
    """What a training job's runs are tagged with: its ``schedule.kind``, ``dataset.name``, ``backend.name``,
    ``loss.motion`` and the ``trainer``'s ``accelerator``, ``devices`` and ``strategy``."""

    schedule: str
    dataset: str | None
    backend: str
    motion: str
    accelerator: str
    devices: str
    strategy: str


def logs_to_mlflow(logger_cfg: DictConfig) -> bool:
    """Whether this process logs the job of the ``logger`` section: logging on, and rank 0."""
    return bool(logger_cfg.enabled) and rank_zero_only.rank == 0


def default_run_name(logger_cfg: DictConfig, job: JobTags) -> str:
    """``logger.run_name``, else ``<schedule>-<dataset>-<backend>``."""
    return logger_cfg.run_name or f"{job.schedule}-{job.dataset}-{job.backend}"


def outage_policy(logger_cfg: DictConfig) -> OutagePolicy:
    """What a run does while its store is away: ``logger.http.retry_after_s`` / ``max_buffered``."""
    http = logger_cfg.get("http") or {}
    defaults = OutagePolicy()
    return OutagePolicy(
        retry_after_s=check_number(
            "logger.http.retry_after_s",
            "retry_after_s",
            http.get("retry_after_s", defaults.retry_after_s),
            low=0,
        ),
        max_buffered=check_int(
            "logger.http.max_buffered", "max_buffered", http.get("max_buffered", defaults.max_buffered), low=0
        ),
    )


def run_tags(job: JobTags, stage: str) -> dict[str, str | None]:
    """The tags of a run of stage ``stage``: code version, backend, device, schedule, dataset, host."""
    device = job.accelerator
    if device in ("gpu", "cuda") and torch.cuda.is_available():
        device = f"cuda:{torch.cuda.get_device_name(0)}"
    return {
        "mlflow.source.git.commit": git_revision(),
        "git_sha": git_revision() or "unknown",
        "evdepth.backend": job.backend,
        "evdepth.motion": job.motion,
        "evdepth.device": device,
        "evdepth.devices": job.devices,
        "evdepth.strategy": job.strategy,
        "evdepth.schedule": job.schedule,
        "evdepth.stage": stage,
        "evdepth.dataset": job.dataset,
        "evdepth.host": platform.node(),
        "evdepth.torch": torch.__version__,
    }


def start_run(
    logger_cfg: DictConfig,
    config: DictConfig,
    job: JobTags,
    stage: str,
    run_name: str,
    parent_id: str | None,
) -> TrainingRun | None:
    """A new run (a child of ``parent_id`` if given) of the ``logger`` section's store and experiment, tagged
    with ``job`` and ``stage``, recording the job's ``config``."""
    if not logs_to_mlflow(logger_cfg):
        return None
    configure_http(logger_cfg)
    run = TrainingRun.start(
        logger_cfg.tracking_uri,
        logger_cfg.experiment_name,
        run_name=run_name,
        parent_run_id=parent_id,
        tags=run_tags(job, stage),
        policy=outage_policy(logger_cfg),
    )
    run.log_config(config)
    return run


def reopen_run(
    logger_cfg: DictConfig,
    config: DictConfig,
    ckpt_dir: Path,
    resume_ckpt: Path | None,
    changes: Mapping[str, tuple[Any, Any]] | None = None,
) -> TrainingRun | None:
    """The run recorded in ``ckpt_dir`` (its ``run.json``), marked as resumed from ``resume_ckpt``.

    The config of the resumed job (``config``) is logged next to the original one
    (``config_resume_<unix time>.yaml``); ``changes`` — the keys the user allowed to change
    (``resume_allow``), ``{key: (old, new)}`` — go into the tag ``evdepth.resume_changed`` (the run's
    params keep the values it started with) and a warning. Call it once everything about the resume is
    checked: it marks the run RUNNING.
    """
    if not logs_to_mlflow(logger_cfg):
        return None
    record = read_run_record(ckpt_dir)
    if record is None:
        raise input_error(
            "resume",
            RUN_FILE,
            f"the MLflow run record next to {resume_ckpt or 'the checkpoints'}",
            f"no {RUN_FILE} in {ckpt_dir}",
        )
    configure_http(logger_cfg)
    run = TrainingRun.reopen(record, outage_policy(logger_cfg))
    run.log_text(OmegaConf.to_yaml(config, resolve=True), f"config_resume_{int(time.time())}.yaml")
    tags = {"evdepth.resumed_from": str(resume_ckpt or ckpt_dir)}
    if changes:
        changed = describe_changes(changes)
        warnings.warn(
            f"resuming run {record.run_id} with changed settings (resume_allow): {changed}", stacklevel=2
        )
        tags["evdepth.resume_changed"] = changed
    run.set_tags(tags)
    return run


@contextmanager
def finishing(run: TrainingRun | None) -> Iterator[TrainingRun | None]:
    """Finish ``run`` (if any) when the block ends: FINISHED; KILLED if the process was told to stop
    (SIGTERM, Ctrl-C: ``SystemExit`` / ``KeyboardInterrupt``); FAILED if the block raises anything else."""
    status = "FAILED"
    try:
        yield run
        status = "FINISHED"
    except (SystemExit, KeyboardInterrupt):
        status = "KILLED"
        raise
    finally:
        if run is not None:
            run.finish(status)


def finish_if_open(run: TrainingRun, run_id: str) -> None:
    """Mark run ``run_id`` of ``run``'s store FINISHED unless it already is (a job killed after its result
    was written but before the run was closed)."""
    if run.client.get_run(run_id).info.status != "FINISHED":
        run.client.set_terminated(run_id, "FINISHED")
