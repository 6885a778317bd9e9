"""Run a training job of the ``train`` config: offline, online or pretrain->online, logged to MLflow.

Entry point :func:`train` (used by ``evdepth-train``). It dispatches on ``schedule.kind``:

- ``offline`` / ``online``: one stage (:mod:`evdepth.train.stages`) in one MLflow run;
- ``pretrain_online``: a parent run with one child run per stage (:mod:`evdepth.train.transfer`).

In a sweep every job's run is a child of the sweep's parent run (:mod:`evdepth.tracking.sweep`). The MLflow
runs are started, reopened and finished by :mod:`evdepth.tracking.run_lifecycle`.

Resume (``resume=<run dir>``, the same schedule and config): offline and online runs continue from the
latest checkpoint of the folder into the same MLflow run (new checkpoints go to the same folder, the
other outputs to the new run dir); online runs continue the stream at the next window
(:mod:`evdepth.train.online`); a ``pretrain_online`` run keeps its finished stages and resumes the one
killed, in its original folder.
"""

from __future__ import annotations

import os
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig

from evdepth.errors import input_error
from evdepth.tracking.run_lifecycle import default_run_name, finishing, reopen_run, start_run
from evdepth.tracking.sweep import sweep_parent
from evdepth.tracking.training_run import TrainingRun
from evdepth.train.checkpoints import resolve_resume
from evdepth.train.components import learning_config
from evdepth.train.recurrent import LearningConfig
from evdepth.train.stages import (
    StageResult,
    TrainResult,
    check_resume_compatible,
    offline_stage,
    online_files,
    online_stage,
    write_result,
)
from evdepth.train.transfer import pretrain_online, refuse_transfer_folder

SCHEDULES = ("offline", "online", "pretrain_online")


def train(cfg: DictConfig, run_dir: str | os.PathLike) -> TrainResult:
    """Run the training job of ``cfg`` (the composed ``train`` config) with outputs in ``run_dir``.

    With ``cfg.resume`` set, continue the killed run of that folder (module docstring).
    """
    run_dir = Path(run_dir)
    kind = cfg.schedule.get("kind")
    if kind not in SCHEDULES:
        raise input_error("schedule.kind", "kind", f"one of {list(SCHEDULES)}", repr(kind))
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    sweep = sweep_parent()
    sweep_id = sweep.run_id if sweep is not None else None
    if kind == "pretrain_online":
        return pretrain_online(cfg, run_dir, sweep_id, resume=cfg.resume)
    return _single_stage(cfg, run_dir, kind, sweep_id)


def _single_stage(cfg: DictConfig, run_dir: Path, kind: str, sweep_id: str | None) -> TrainResult:
    """An offline or online job: one stage in one MLflow run (a new one, or the resumed run's)."""
    resume_ckpt = ckpt_dir = None
    if cfg.resume is not None:
        refuse_transfer_folder(cfg.resume, kind)
        resume_ckpt, ckpt_dir = resolve_resume(cfg.resume)
        check_resume_compatible(cfg, resume_ckpt, kind)
        run = reopen_run(cfg, ckpt_dir, resume_ckpt)
    else:
        run = start_run(cfg, kind, default_run_name(cfg), sweep_id)
    with finishing(run):
        learning = learning_config(cfg.schedule)
        if kind == "offline":
            stage = offline_stage(
                cfg, run_dir, run, learning, cfg.dataset, resume=resume_ckpt, ckpt_dir=ckpt_dir
            )
        else:
            stage = _online(cfg, run_dir, run, learning, resume_ckpt, ckpt_dir)
    result = TrainResult(run_id=run.run_id if run is not None else None, run_dir=run_dir, stages=[stage])
    write_result(result, multi_stage=False)
    return result


def _online(
    cfg: DictConfig,
    run_dir: Path,
    run: TrainingRun | None,
    learning: LearningConfig,
    resume_ckpt: Path | None,
    ckpt_dir: Path | None,
) -> StageResult:
    """The online stage of schedule ``online``: the stream and held-out files of ``dataset``."""
    stream, heldout = online_files(cfg, cfg.dataset)
    return online_stage(
        cfg,
        run_dir,
        run,
        learning,
        stream,
        heldout,
        learn=cfg.schedule.learn,
        init_checkpoint=cfg.schedule.init_checkpoint,
        min_events=cfg.dataset.get("min_events_per_bin", 10),
        resume=resume_ckpt,
        ckpt_dir=ckpt_dir,
    )
