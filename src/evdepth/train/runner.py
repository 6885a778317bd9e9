"""Run a training job of the ``train`` config: offline, online or pretrain->online, logged to MLflow.

Entry point :func:`train` (used by ``evdepth-train``). It dispatches on ``schedule.kind``:

- ``offline`` / ``online``: one stage (:mod:`evdepth.train.stages`) in one MLflow run;
- ``pretrain_online``: a parent run with one child run per stage (:mod:`evdepth.train.transfer`).

In a sweep every job's run is a child of the sweep's parent run (:mod:`evdepth.tracking.sweep`). The MLflow
runs are started, reopened and finished by :mod:`evdepth.tracking.run_lifecycle`.

Before anything is generated, trained or logged, :func:`validate_job` checks the config's values (an
error names the key) and that the run dir holds no other run's files. Resume (``resume=<run dir>``, the same
schedule and config): everything about the checkpoint is checked before the MLflow run is reopened (its
schedule, the run it belongs to, the config — a changed key is an error naming it unless listed in
``resume_allow`` — and the network), so a refused resume leaves the run as it was. Offline and online runs
continue from the latest checkpoint of the folder into the same MLflow run (new checkpoints go to the same
folder, the other outputs to the new run dir); online runs continue the stream at the next window
(:mod:`evdepth.train.online`); a ``pretrain_online`` run keeps its finished stages and resumes the one
killed, in its original folder.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from omegaconf import DictConfig, OmegaConf

from evdepth.checks import check_int
from evdepth.components import build_net
from evdepth.data.cache import split_is_empty
from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.tracking.run_lifecycle import default_run_name, finishing, reopen_run, start_run
from evdepth.tracking.run_record import RUN_FILE, read_run_record
from evdepth.tracking.sweep import sweep_parent
from evdepth.tracking.training_run import TrainingRun
from evdepth.train.checkpoints import resolve_resume
from evdepth.train.job_settings import job_tags, learning_config
from evdepth.train.stages import (
    StageResult,
    TrainResult,
    check_resume_compatible,
    offline_stage,
    online_files,
    online_stage,
    write_result,
)
from evdepth.train.step import LearningConfig
from evdepth.train.transfer import pretrain_online, refuse_transfer_folder

SCHEDULES = ("offline", "online", "pretrain_online")


def train(cfg: DictConfig, run_dir: str | os.PathLike) -> TrainResult:
    """Run the training job of ``cfg`` (the composed ``train`` config) with outputs in ``run_dir``.

    With ``cfg.resume`` set, continue the killed run of that folder (module docstring).
    """
    run_dir = Path(run_dir)
    # The learning settings, built (and so checked) once: the schedule's optimiser with the loss group.
    learning = learning_config(cfg.schedule, cfg.loss)
    pretrain = None
    if cfg.schedule.get("kind") == "pretrain_online":
        pretrain = learning_config(cfg.schedule.pretrain, cfg.loss, "schedule.pretrain")
    kind = validate_job(cfg, run_dir, learning)
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    sweep = sweep_parent()
    sweep_id = sweep.run_id if sweep is not None else None
    if kind == "pretrain_online":
        return pretrain_online(cfg, run_dir, sweep_id, pretrain, learning, resume=cfg.resume)
    return _single_stage(cfg, run_dir, kind, sweep_id, learning)


def validate_job(cfg: DictConfig, run_dir: Path, learning: LearningConfig) -> str:
    """Check the job's settings before it starts (a clear error naming the key); returns ``schedule.kind``.

    Checked: the schedule kind; ``seed`` (0 .. 2**32 - 1, numpy's range), ``threads`` (null or >= 1),
    ``trainer.max_steps`` / ``max_epochs`` (integers >= -1); a recipe's ``data_root`` where the dataset's
    folder or file is taken from it (:func:`check_data_root`); the model's arguments (finite scales) by
    building it once; ``resume_allow`` (config keys); an offline job's held-out splits
    (:func:`check_evaluation_splits`); and, for a new run, that ``run_dir`` holds no other run's files
    (:func:`refuse_used_run_dir`). Warns when ``schedule.lr`` is 0 (nothing would learn). The learning
    settings (``learning``: finite lr, clip and weights) were checked by building them.
    """
    kind = cfg.schedule.get("kind")
    if kind not in SCHEDULES:
        raise input_error("schedule.kind", "kind", f"one of {list(SCHEDULES)}", repr(kind))
    check_int("seed", "seed", cfg.seed, low=0, high=2**32 - 1)
    check_int("threads", "threads", cfg.threads, low=1, allow_none=True)
    check_int("trainer.max_steps", "max_steps", cfg.trainer.get("max_steps"), low=-1)
    check_int("trainer.max_epochs", "max_epochs", cfg.trainer.get("max_epochs"), low=-1, allow_none=True)
    check_data_root(cfg)
    allowed = cfg.get("resume_allow") or []
    if isinstance(allowed, str) or not all(isinstance(k, str) for k in allowed):
        raise input_error(
            "resume_allow", "resume_allow", "a list of config keys, e.g. [schedule.lr]", allowed
        )
    if learning.lr == 0 and cfg.schedule.get("learn", True):
        warnings.warn(
            "schedule.lr = 0: every learning step is zero, the network will not learn", stacklevel=2
        )
    build_net(cfg.model)
    if kind == "offline":
        check_evaluation_splits(cfg)
    if cfg.resume is None:
        refuse_used_run_dir(run_dir)
    return kind


def check_evaluation_splits(cfg: DictConfig) -> None:
    """A clear error before an offline job trains, not after, when a split it evaluates on holds no sequence
    (from the dataset config alone, :func:`~evdepth.data.cache.split_is_empty`): ``evaluate.split`` (after
    training, when ``evaluate.enabled``) and ``evaluate.curve.split`` (during it, when ``curve.every`` is
    set). E.g. one AEDAT4 recording is a single split (``dataset.split``)."""
    ev = cfg.evaluate
    curve = ev.get("curve") or {}
    used = [("evaluate.split", ev.split)] if ev.enabled else []
    if curve.get("every") is not None:
        used.append(("evaluate.curve.split", curve.get("split")))
    for key, split in used:
        if split_is_empty(cfg.dataset, split):
            raise input_error(
                key,
                "split",
                f"a split of dataset {cfg.dataset.name} with sequences (or evaluate.enabled=false)",
                f"{split!r}, which it declares none for",
            )


def check_data_root(cfg: DictConfig) -> None:
    """A clear error naming ``data_root`` when a recipe (``experiment=mvsec``, ...) takes the dataset's folder
    or file from it (``dataset.root: ${data_root}``) and it is not given: the user sets ``data_root``, so the
    error names it, not the ``dataset`` key it fills."""
    if "data_root" not in cfg or not (OmegaConf.is_missing(cfg, "data_root") or cfg.data_root is None):
        return
    raw = OmegaConf.to_container(cfg.dataset, resolve=False)
    filled = [key for key, value in raw.items() if value == "${data_root}"]
    if filled:
        raise input_error(
            "data_root",
            "data_root",
            f"the folder of the {cfg.dataset.get('name', 'dataset')} files (data_root=<folder>; it sets "
            f"dataset.{filled[0]})",
            None,
        )


def refuse_used_run_dir(run_dir: Path) -> None:
    """A clear error if ``run_dir`` holds another run's record or checkpoints (rank 0 only: under DDP the
    other ranks start once rank 0 has written them): a new run would overwrite them."""
    if rank_zero_only.rank != 0:
        return
    ckpt_dir = run_dir / "checkpoints"
    records = [(folder, read_run_record(folder)) for folder in (run_dir, ckpt_dir) if folder.is_dir()]
    found = [f"{folder / RUN_FILE} (run {record.run_id})" for folder, record in records if record is not None]
    if not found and ckpt_dir.is_dir() and any(ckpt_dir.glob("*.ckpt")):
        found = [f"checkpoints in {ckpt_dir}"]
    if found:
        expected = "a folder no other run has written (resume=<that folder> continues its run)"
        raise input_error("hydra.run.dir", "run dir", expected, found[0])


def _single_stage(
    cfg: DictConfig, run_dir: Path, kind: str, sweep_id: str | None, learning: LearningConfig
) -> TrainResult:
    """An offline or online job: one stage in one MLflow run (a new one, or the resumed run's)."""
    resume_ckpt = ckpt_dir = None
    if cfg.resume is not None:
        refuse_transfer_folder(cfg.resume, kind)
        resume_ckpt, ckpt_dir = resolve_resume(cfg.resume)
        changes = check_resume_compatible(cfg, resume_ckpt, kind)
        run = reopen_run(cfg.logger, cfg, ckpt_dir, resume_ckpt, changes)
    else:
        job = job_tags(cfg)
        run = start_run(cfg.logger, cfg, job, kind, default_run_name(cfg.logger, job), sweep_id)
    with finishing(run):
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
        min_events=cfg.dataset.get("min_events_per_bin", MIN_EVENTS_PER_BIN),
        resume=resume_ckpt,
        ckpt_dir=ckpt_dir,
    )
