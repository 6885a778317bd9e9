"""The pretrain -> online transfer study: schedule ``pretrain_online`` (docs/design.md §7).

Pretrain offline on dataset A (the ``dataset`` group), then learn online on stream B
(``schedule.stream_dataset``) in each variant of ``schedule.variants``: PT (the pretrained net, frozen),
PT+OL (online learning from it) and TFS (online learning from scratch). One parent MLflow run (in a sweep,
a child of the sweep's run) and one child run per stage; the parent holds the comparison plot and the
variants' final held-out metrics.

The run folder holds the parent's ``run.json`` and one folder per stage (``pretrain/``, ``PT/``,
``PT_OL/``, ``TFS/``). Resume (``resume=<that folder>``, the same schedule and config): a finished stage
left ``stage.json`` and is not redone, the interrupted one resumes from its latest checkpoint into its own
child run, the rest run, then the comparison is made — all in the original folder. Every stage checkpoint
to be resumed is checked (:func:`~evdepth.train.stages.check_resume_compatible`) before the parent run is
reopened, so a refused resume leaves the runs as they were.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from omegaconf import DictConfig

from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.tracking.run_lifecycle import (
    default_run_name,
    finish_if_open,
    finishing,
    logs_to_mlflow,
    reopen_run,
    start_run,
)
from evdepth.tracking.run_record import RUN_FILE, read_run_record, write_run_record
from evdepth.tracking.training_run import TrainingRun
from evdepth.train.checkpoints import latest_checkpoint
from evdepth.train.curves import plot_curves, write_curve_csv
from evdepth.train.job_settings import job_tags
from evdepth.train.stages import (
    StageResult,
    TrainResult,
    check_resume_compatible,
    offline_stage,
    online_files,
    online_stage,
    read_stage_result,
    write_result,
    write_stage_result,
)
from evdepth.train.step import LearningConfig

SCHEDULE = "pretrain_online"
PRETRAIN = "pretrain"
#: The online variants: initial weights ("pretrained" or "scratch"), learning on/off.
VARIANTS = {"PT": ("pretrained", False), "PT+OL": ("pretrained", True), "TFS": ("scratch", True)}

#: Trains one stage: called as ``train_stage(cfg, folder, run, name=name, resume=checkpoint or None)``
#: (:func:`~evdepth.train.stages.offline_stage` / :func:`~evdepth.train.stages.online_stage` with their
#: other arguments bound).
StageTrainer = Callable[..., StageResult]


def file_safe(name: str) -> str:
    """A variant name usable in paths and MLflow metric keys ("PT+OL" -> "PT_OL")."""
    return name.replace("+", "_")


def transfer_folder(resume: str | os.PathLike, logging: bool) -> Path:
    """The run folder of a ``pretrain_online`` run to resume; a clear error if ``resume`` is not one.

    ``logging``: whether this job logs to MLflow (the folder must then hold the parent's ``run.json``).
    """
    expected = "the folder of a pretrain_online run (its parent's run.json, stage folders pretrain/, ...)"
    path = Path(resume).expanduser()
    if not path.is_dir():
        raise input_error("resume", "resume", expected, f"'{path}' is not a folder")
    record = read_run_record(path)
    if record is not None and record.schedule != SCHEDULE:
        raise input_error(str(path / RUN_FILE), "schedule", f"{expected}: '{SCHEDULE}'", record.schedule)
    if record is None and (logging or not (path / PRETRAIN).is_dir()):
        what = f"no {RUN_FILE}" + ("" if logging else " and no pretrain/")
        raise input_error("resume", "resume", expected, f"{what} in {path}")
    return path


def refuse_transfer_folder(resume: str | os.PathLike, kind: str) -> None:
    """A clear error if the single-stage schedule ``kind`` is asked to resume a pretrain_online run folder."""
    record = read_run_record(resume) if Path(resume).is_dir() else None
    if record is not None and record.schedule == SCHEDULE:
        raise input_error(
            "resume",
            "schedule",
            f"schedule={SCHEDULE} to resume the {SCHEDULE} run folder {resume}",
            f"schedule={kind}",
        )


def run_stage(
    cfg: DictConfig,
    run_dir: Path,
    parent: TrainingRun | None,
    name: str,
    kind: str,
    train_stage: StageTrainer,
) -> StageResult:
    """Stage ``name`` (of ``kind`` "offline" / "online") in ``<run_dir>/<name>``, unless it finished.

    A started stage resumes from its latest checkpoint into the child run recorded next to it; a new one
    gets a new child run of ``parent``. The result is written as ``stage.json`` before the run is closed.
    """
    folder = run_dir / file_safe(name)
    done = read_stage_result(folder)
    if done is not None:
        if parent is not None and done.run_id is not None:
            finish_if_open(parent, done.run_id)
        return done
    ckpt_dir = folder / "checkpoints"
    ckpt = latest_checkpoint(ckpt_dir)
    changes = check_resume_compatible(cfg, ckpt, kind) if ckpt is not None else {}
    if logs_to_mlflow(cfg.logger) and read_run_record(ckpt_dir) is not None:
        run = reopen_run(cfg.logger, cfg, ckpt_dir, ckpt, changes)
    else:
        parent_id = parent.run_id if parent is not None else None
        run = start_run(cfg.logger, cfg, job_tags(cfg), name, name, parent_id)
    with finishing(run):
        result = train_stage(cfg, folder, run, name=name, resume=ckpt)
        write_stage_result(folder, result)
    return result


def pretrain_online(
    cfg: DictConfig,
    run_dir: Path,
    sweep_parent_id: str | None,
    pretrain: LearningConfig,
    online: LearningConfig,
    resume: str | os.PathLike | None = None,
) -> TrainResult:
    """Pretrain, then the online variants (module docstring); ``resume``: a killed run's folder.

    ``pretrain``, ``online``: the learning settings of the pretrain stage (``schedule.pretrain``, the offline
    schedule's optimiser) and of the online stages (``schedule``), both with the ``loss`` group.

    ``sweep_parent_id``: the sweep's parent run, the parent of this job's parent run (None outside a sweep).
    """
    unknown = [v for v in cfg.schedule.variants if v not in VARIANTS]
    if unknown:
        raise input_error("schedule.variants", "variants", f"names among {list(VARIANTS)}", unknown)
    if resume is None:
        job = job_tags(cfg)
        parent = start_run(cfg.logger, cfg, job, "parent", default_run_name(cfg.logger, job), sweep_parent_id)
        if parent is not None:
            write_run_record(run_dir, replace(parent.record, schedule=SCHEDULE))
    else:
        run_dir = transfer_folder(resume, logs_to_mlflow(cfg.logger))
        _check_stages_resumable(cfg, run_dir)
        parent = reopen_run(cfg.logger, cfg, run_dir, None)
    with finishing(parent):
        stages = _run_stages(cfg, run_dir, parent, pretrain, online)
        _compare_variants(run_dir, parent, stages[1:])
    result = TrainResult(run_id=parent.run_id if parent is not None else None, run_dir=run_dir, stages=stages)
    write_result(result, multi_stage=True)
    return result


def _stage_kinds(cfg: DictConfig) -> dict[str, str]:
    """Stage name -> kind ("offline" / "online") of the job, in run order."""
    return {PRETRAIN: "offline"} | {variant: "online" for variant in cfg.schedule.variants}


def _check_stages_resumable(cfg: DictConfig, run_dir: Path) -> None:
    """Check the latest checkpoint of every unfinished stage of ``run_dir`` against the job (a clear error
    naming the first that does not fit)."""
    for name, kind in _stage_kinds(cfg).items():
        folder = run_dir / file_safe(name)
        ckpt = latest_checkpoint(folder / "checkpoints")
        if read_stage_result(folder) is None and ckpt is not None:
            check_resume_compatible(cfg, ckpt, kind)


def _run_stages(
    cfg: DictConfig,
    run_dir: Path,
    parent: TrainingRun | None,
    pretrain_learning: LearningConfig,
    online_learning: LearningConfig,
) -> list[StageResult]:
    """The pretrain stage, then one online stage per variant; their results in that order."""
    sc = cfg.schedule
    train_pretrain = functools.partial(
        offline_stage, learning=pretrain_learning, dataset_cfg=cfg.dataset, module_cfg=sc.pretrain.module
    )
    pretrain = run_stage(cfg, run_dir, parent, PRETRAIN, "offline", train_pretrain)
    # Stream B is generated (if not cached) only once pretraining is done.
    stream, heldout = online_files(cfg, sc.stream_dataset)
    stages = [pretrain]
    for variant in sc.variants:
        init, learn = VARIANTS[variant]
        train_variant = functools.partial(
            online_stage,
            learning=online_learning,
            stream_files=stream,
            heldout_files=heldout,
            learn=learn,
            init_checkpoint=pretrain.checkpoint if init == "pretrained" else None,
            min_events=sc.stream_dataset.get("min_events_per_bin", MIN_EVENTS_PER_BIN),
        )
        stages.append(run_stage(cfg, run_dir, parent, variant, "online", train_variant))
    return stages


def _compare_variants(run_dir: Path, parent: TrainingRun | None, variants: list[StageResult]) -> None:
    """The variants' held-out curves in one plot and CSVs in ``run_dir``, logged with their final metrics."""
    png = plot_curves(
        {s.name: s.curve for s in variants},
        run_dir / "transfer_curves.png",
        title="pretrained (PT), PT + online (PT+OL), online from scratch (TFS)",
    )
    csv_paths = [
        write_curve_csv(s.curve, run_dir / f"curve_{file_safe(s.name)}.csv", label=s.name) for s in variants
    ]
    if parent is None:
        return
    parent.log_artifact(png, "plots")
    for path in csv_paths:
        parent.log_artifact(path, "plots")
    for s in variants:
        key = file_safe(s.name)  # MLflow metric names allow no "+"
        parent.log_metrics(
            {f"{key}/heldout_abs_rel": s.metrics["abs_rel"], f"{key}/heldout_rsat": s.metrics["rsat"]}
        )
