"""Run a training job of the ``train`` config: offline, online or pretrain->online, logged to MLflow.

Entry point :func:`train` (used by ``evdepth-train``). Each *stage* is one Lightning fit and one MLflow
run; ``pretrain_online`` is a parent run with one child run per stage (pretrain, then the online
variants PT, PT+OL, TFS); in a sweep every job's run is a child of the sweep's parent run
(:mod:`evdepth.train.sweep`). Checkpoints go to ``<run dir>/checkpoints`` next to ``run.json`` (the
MLflow run to resume into, :mod:`evdepth.train.checkpoints`).

Resume (``resume=<run dir>``, the same schedule and config): offline and online runs continue from the
latest checkpoint of the folder into the same MLflow run (new checkpoints go to the same folder, the
other outputs to the new run dir); online runs continue the stream at the next window
(:mod:`evdepth.train.online`). A ``pretrain_online`` run folder holds the parent run's ``run.json`` and one
folder per stage (``pretrain/``, ``PT/``, ``PT_OL/``, ``TFS/``); a finished stage leaves ``stage.json`` and
is not redone, the interrupted one resumes from its checkpoints into its own child run, the rest run,
then the comparison plot is made — all in the original folder.
"""

from __future__ import annotations

import json
import os
import platform
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from evdepth.atomic import atomic_path
from evdepth.data.datamodule import EventDataModule
from evdepth.errors import input_error
from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.tracking.mlflow_store import git_revision
from evdepth.train.checkpoints import (
    LAST,
    RUN_FILE,
    AtomicCheckpointIO,
    check_schedule_of,
    latest_checkpoint,
    load_checkpoint,
    load_net_weights,
    read_run_record,
    resolve_resume,
    write_run_record,
)
from evdepth.train.components import build_backend, build_net, dataset_files, learning_config
from evdepth.train.curves import CurvePoint, HeldOutCurve, plot_curves, write_curve_csv
from evdepth.train.mlflow_logging import TrainingRun
from evdepth.train.offline import OfflineSchedule
from evdepth.train.online import EventStream, OnlineSchedule, first_item
from evdepth.train.previews import PreviewImages
from evdepth.train.recurrent import LearningConfig
from evdepth.train.sweep import sweep_parent

# Lightning notes that are expected here: checkpoints with manual optimisation hold the post-step state
# (wanted), and the checkpoint folder holds run.json before the first checkpoint.
warnings.filterwarnings("ignore", message=".*ModelCheckpoint with manual optimization.*")
warnings.filterwarnings("ignore", message=".*Checkpoint directory .* exists and is not empty.*")

SCHEDULES = ("offline", "online", "pretrain_online")
#: The schedule module whose checkpoints each single-stage schedule resumes from.
SCHEDULE_MODULES = {"offline": OfflineSchedule.__name__, "online": OnlineSchedule.__name__}
#: A finished stage of a multi-stage run leaves this file (its :class:`StageResult`) in its folder.
STAGE_FILE = "stage.json"
#: The online variants of the transfer study: initial weights, learning on/off.
VARIANTS = {"PT": ("pretrained", False), "PT+OL": ("pretrained", True), "TFS": ("scratch", True)}


@dataclass
class StageResult:
    """Outcome of one stage (one Lightning fit, one MLflow run).

    ``metrics`` / ``baseline``: the held-out evaluation of the final network and of the constant-depth /
    zero-flow baseline (empty if not evaluated); ``curve``: the online schedule's held-out curve;
    ``throughput``: online bins/s and latency figures.
    """

    name: str
    run_id: str | None
    checkpoint: Path
    metrics: dict[str, float] = field(default_factory=dict)
    baseline: dict[str, float] = field(default_factory=dict)
    curve: list[CurvePoint] = field(default_factory=list)
    throughput: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self) | {"checkpoint": str(self.checkpoint)}

    @classmethod
    def from_json(cls, values: dict) -> StageResult:
        curve = [CurvePoint(**p) for p in values["curve"]]
        return cls(**values | {"checkpoint": Path(values["checkpoint"]), "curve": curve})


def write_stage_result(folder: Path, result: StageResult) -> Path:
    """Mark the stage of ``folder`` finished: its result as ``stage.json``, atomically."""
    path = folder / STAGE_FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(result.to_json(), indent=2))
    return path


def read_stage_result(folder: Path) -> StageResult | None:
    """The result of the finished stage of ``folder``; None if it did not finish."""
    path = folder / STAGE_FILE
    if not path.is_file():
        return None
    try:
        return StageResult.from_json(json.loads(path.read_text()))
    except (json.JSONDecodeError, TypeError, KeyError) as e:
        raise input_error(str(path), "stage result", "the JSON a finished stage writes", e) from e


@dataclass
class TrainResult:
    """Outcome of :func:`train`: the job's run (the parent run for pretrain_online) and its stages."""

    run_id: str | None
    run_dir: Path
    stages: list[StageResult]


def _file_safe(name: str) -> str:
    """A variant name usable in paths and MLflow metric keys ("PT+OL" -> "PT_OL")."""
    return name.replace("+", "_")


def _is_rank_zero() -> bool:
    return rank_zero_only.rank == 0


def _check_schedule(cfg: DictConfig) -> str:
    kind = cfg.schedule.get("kind")
    if kind not in SCHEDULES:
        raise input_error("schedule.kind", "kind", f"one of {list(SCHEDULES)}", repr(kind))
    return kind


def _tags(cfg: DictConfig, stage: str) -> dict[str, str | None]:
    device = cfg.trainer.accelerator
    if device in ("gpu", "cuda") and torch.cuda.is_available():
        device = f"cuda:{torch.cuda.get_device_name(0)}"
    return {
        "mlflow.source.git.commit": git_revision(),
        "git_sha": git_revision() or "unknown",
        "evdepth.backend": cfg.backend.name,
        "evdepth.motion": cfg.backend.get("motion"),
        "evdepth.device": device,
        "evdepth.devices": str(cfg.trainer.devices),
        "evdepth.strategy": str(cfg.trainer.strategy),
        "evdepth.schedule": cfg.schedule.kind,
        "evdepth.stage": stage,
        "evdepth.dataset": cfg.dataset.get("name"),
        "evdepth.host": platform.node(),
        "evdepth.torch": torch.__version__,
    }


def _start_run(cfg: DictConfig, stage: str, run_name: str, parent: str | None) -> TrainingRun | None:
    if not cfg.logger.enabled or not _is_rank_zero():
        return None
    run = TrainingRun.start(
        cfg.logger.tracking_uri,
        cfg.logger.experiment_name,
        run_name=run_name,
        parent_run_id=parent,
        tags=_tags(cfg, stage),
    )
    run.log_config(cfg)
    return run


def _default_run_name(cfg: DictConfig) -> str:
    return cfg.logger.run_name or f"{cfg.schedule.kind}-{cfg.dataset.get('name')}-{cfg.backend.name}"


def _evaluate(
    cfg: DictConfig,
    net: torch.nn.Module,
    backend,
    learning: LearningConfig,
    dataset_cfg: DictConfig,
    run: TrainingRun | None,
    run_dir: Path,
    device: torch.device,
) -> EvalResult | None:
    """Evaluate the final net on held-out sequences (``cfg.evaluate``); log and write ``eval.json``."""
    ev = cfg.evaluate
    if not ev.enabled:
        return None
    files = dataset_files(
        dataset_cfg, cfg.cache_root, ev.split, ev.sequences, "evaluate", cfg.data.generate_workers
    )
    result = evaluate_sequences(
        net,
        files,
        backend,
        window=learning.window,
        base=learning.base,
        max_bins=ev.max_bins,
        device=device,
        image_every=ev.image_every,
        max_image_windows=ev.max_image_windows,
        min_events=dataset_cfg.get("min_events_per_bin", 10),
        progress=False,
    )
    summary = {
        "split": ev.split,
        "files": [str(f) for f in files],
        "n_frames": result.n_frames,
        "metrics": result.metrics,
        "baseline": result.baseline,
        "reference": result.reference,
    }
    path = run_dir / "eval.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(summary, indent=2))
    if run is not None:
        run.log_metrics({f"{ev.split}/{k}": v for k, v in result.metrics.items()})
        run.log_metrics({f"{ev.split}_baseline/{k}": v for k, v in result.baseline.items()})
        run.log_metrics({f"{ev.split}_reference/{k}": v for k, v in result.reference.items()})
        run.log_artifact(path)
        run.log_images(result.images, f"images/{ev.split}")
    return result


def _trainer(
    cfg: DictConfig, run: TrainingRun | None, run_dir: Path, callbacks: list, **overrides
) -> L.Trainer:
    kwargs = OmegaConf.to_container(cfg.trainer, resolve=True) | overrides
    return L.Trainer(
        logger=run.lightning_logger() if run is not None else False,
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        default_root_dir=str(run_dir),
        **kwargs,
    )


def _check_resume_compatible(cfg: DictConfig, ckpt: Path, kind: str) -> None:
    """A clear error if the checkpoint is not of schedule ``kind`` or its network does not fit the model."""
    check_schedule_of(ckpt, load_checkpoint(ckpt), SCHEDULE_MODULES[kind], kind)
    load_net_weights(build_net(cfg.model), ckpt)


def _reopen(cfg: DictConfig, ckpt_dir: Path, resume_ckpt: Path | None) -> TrainingRun | None:
    """The MLflow run recorded in ``ckpt_dir`` (rank 0 with logging on; else None), marked as resumed."""
    if not cfg.logger.enabled or not _is_rank_zero():
        return None
    record = read_run_record(ckpt_dir)
    if record is None:
        raise input_error(
            "resume",
            RUN_FILE,
            f"the MLflow run record next to {resume_ckpt or 'the checkpoints'}",
            f"no {RUN_FILE} in {ckpt_dir}",
        )
    run = TrainingRun.reopen(record)
    run.log_text(OmegaConf.to_yaml(cfg, resolve=True), f"config_resume_{int(time.time())}.yaml")
    run.set_tags({"evdepth.resumed_from": str(resume_ckpt or ckpt_dir)})
    return run


def offline_stage(
    cfg: DictConfig,
    run_dir: Path,
    run: TrainingRun | None,
    learning: LearningConfig,
    dataset_cfg: DictConfig,
    name: str = "offline",
    resume: Path | None = None,
    ckpt_dir: Path | None = None,
) -> StageResult:
    """Offline training on ``dataset_cfg`` (resuming from checkpoint ``resume``), then held-out evaluation."""
    ckpt_dir = ckpt_dir or run_dir / "checkpoints"
    if run is not None:
        write_run_record(ckpt_dir, run.record)
    augment = cfg.data.augment
    dm = EventDataModule(
        dataset=OmegaConf.to_container(dataset_cfg, resolve=True),
        cache_root=cfg.cache_root,
        slice_len=cfg.data.slice_len,
        window=learning.window,
        batch_size=cfg.data.batch_size,
        eval_batch_size=cfg.data.eval_batch_size,
        num_workers=cfg.data.num_workers,
        augment=None if augment is None else OmegaConf.to_container(augment),
        seed=cfg.seed,
        generate_workers=cfg.data.generate_workers,
    )
    net, backend = build_net(cfg.model), build_backend(cfg.backend)
    module = OfflineSchedule(net, backend, learning)
    ck = cfg.callbacks.checkpoint
    callbacks: list = [
        ModelCheckpoint(
            dirpath=ckpt_dir,
            filename="step_{step:06d}",  # no "=": a path Hydra overrides take unquoted
            auto_insert_metric_name=False,
            every_n_train_steps=ck.every_n_train_steps,
            save_top_k=ck.save_top_k,
            save_last=True,
        )
    ]
    if run is not None and cfg.callbacks.preview_images:
        callbacks.append(PreviewImages(run))
    overrides = {}
    if (dataset_cfg.get("splits") or {}).get("val", 1) == 0:
        overrides["limit_val_batches"] = 0
    trainer = _trainer(cfg, run, run_dir, callbacks, **overrides)
    trainer.fit(module, datamodule=dm, ckpt_path=str(resume) if resume is not None else None)
    last = ckpt_dir / LAST
    trainer.save_checkpoint(last)
    result = StageResult(name=name, run_id=run.run_id if run else None, checkpoint=last)
    if trainer.is_global_zero:
        evaluated = _evaluate(cfg, module.net, backend, learning, dataset_cfg, run, run_dir, module.device)
        if evaluated is not None:
            result.metrics, result.baseline = evaluated.metrics, evaluated.baseline
        if run is not None and cfg.logger.log_checkpoints:
            run.log_artifact(last, "checkpoints")
    return result


def online_stage(
    cfg: DictConfig,
    run_dir: Path,
    run: TrainingRun | None,
    learning: LearningConfig,
    stream_files: list[Path],
    heldout_files: list[Path],
    learn: bool = True,
    init_checkpoint: str | os.PathLike | None = None,
    name: str = "online",
    min_events: int = 10,
    resume: Path | None = None,
    ckpt_dir: Path | None = None,
) -> StageResult:
    """Online learning on the stream of ``stream_files``; checkpoints evaluated on ``heldout_files``.

    ``resume``: a checkpoint of this stage to continue from (weights, Adam state, stream position,
    hidden state, the held-out curve so far; ``init_checkpoint`` is then ignored). Checkpoints go to
    ``ckpt_dir`` (default ``<run_dir>/checkpoints``).
    """
    sc = cfg.schedule
    ckpt_dir = ckpt_dir or run_dir / "checkpoints"
    if run is not None:
        write_run_record(ckpt_dir, run.record)
    net, backend = build_net(cfg.model), build_backend(cfg.backend)
    module = OnlineSchedule(net, backend, learning, learn=learn, log_every=sc.log_every)
    checkpoint = None
    if resume is not None:
        checkpoint = load_checkpoint(resume)
        module.resume_from(checkpoint, resume)
    elif init_checkpoint is not None:
        load_net_weights(net, init_checkpoint)
    stream = EventStream(
        stream_files,
        learning.window,
        min_events,
        passes=sc.stream.passes,
        max_windows=sc.stream.max_windows,
        start=module.windows_seen,
    )
    if checkpoint is not None:
        stream.check_layout(checkpoint["online"]["stream"] or {}, str(resume))
    module.stream = stream

    def log_point(point: CurvePoint) -> None:
        if run is not None:
            run.log_metrics(
                {
                    "heldout/abs_rel": point.abs_rel,
                    "heldout/rsat": point.rsat,
                    "heldout/cm_loss": point.cm_loss,
                },
                step=point.step,
            )

    curve = HeldOutCurve(heldout_files, sc.heldout.every, ckpt_dir, sc.heldout.max_bins, on_point=log_point)
    if checkpoint is not None and curve.state_key in checkpoint.get("callbacks", {}):
        curve.load_state_dict(checkpoint["callbacks"][curve.state_key])
    trainer = _trainer(
        cfg,
        run,
        run_dir,
        [curve],
        devices=1,
        strategy="auto",
        max_epochs=1,
        max_steps=-1,
        limit_train_batches=None,
        limit_val_batches=0,
        val_check_interval=None,
        enable_checkpointing=False,
    )
    loader = DataLoader(stream, batch_size=1, collate_fn=first_item, num_workers=0)
    trainer.fit(module, train_dataloaders=loader)
    last = ckpt_dir / LAST
    trainer.save_checkpoint(last)
    throughput = {
        "online/mean_bins_per_s": module.bins_seen / max(module.busy_s, 1e-9),
        "online/mean_step_latency_ms": 1e3 * module.busy_s / max(module.windows_seen, 1),
        "online/windows": float(module.windows_seen),
    }
    final = curve.points[-1]
    result = StageResult(
        name=name,
        run_id=run.run_id if run else None,
        checkpoint=last,
        curve=curve.points,
        metrics={"abs_rel": final.abs_rel, "rsat": final.rsat, "cm_loss": final.cm_loss},
        baseline={"abs_rel": final.baseline_abs_rel},
        throughput=throughput,
    )
    csv_path = write_curve_csv(curve.points, run_dir / "heldout_curve.csv", label=name)
    png_path = plot_curves(
        {name: curve.points}, run_dir / "heldout_curve.png", title=f"{name}: held-out sequence"
    )
    if run is not None:
        run.log_metrics(throughput, step=module.windows_seen)
        run.log_artifact(csv_path, "plots")
        run.log_artifact(png_path, "plots")
        if cfg.logger.log_checkpoints:
            run.log_artifact(last, "checkpoints")
    return result


def _stream_files(cfg: DictConfig, dataset_cfg: DictConfig) -> tuple[list[Path], list[Path]]:
    sc = cfg.schedule
    stream = dataset_files(
        dataset_cfg,
        cfg.cache_root,
        sc.stream.split,
        sc.stream.sequences,
        "schedule.stream",
        cfg.data.generate_workers,
    )
    heldout = dataset_files(
        dataset_cfg,
        cfg.cache_root,
        sc.heldout.split,
        sc.heldout.sequences,
        "schedule.heldout",
        cfg.data.generate_workers,
    )
    return stream, heldout


def _transfer_folder(resume: str | os.PathLike, logging: bool) -> Path:
    """The run folder of a ``pretrain_online`` run to resume; a clear error if ``resume`` is not one."""
    expected = "the folder of a pretrain_online run (its parent's run.json, stage folders pretrain/, ...)"
    path = Path(resume).expanduser()
    if not path.is_dir():
        raise input_error("resume", "resume", expected, f"'{path}' is not a folder")
    record = read_run_record(path)
    if record is not None and record.schedule != "pretrain_online":
        raise input_error(str(path / RUN_FILE), "schedule", f"{expected}: 'pretrain_online'", record.schedule)
    if record is None and (logging or not (path / "pretrain").is_dir()):
        what = f"no {RUN_FILE}" + ("" if logging else " and no pretrain/")
        raise input_error("resume", "resume", expected, f"{what} in {path}")
    return path


def _pretrain_online(
    cfg: DictConfig, run_dir: Path, parent_of_job: str | None, resume: str | os.PathLike | None = None
) -> TrainResult:
    """Pretrain offline, then the online variants (module docstring); ``resume``: a killed run's folder."""
    sc = cfg.schedule
    unknown = [v for v in sc.variants if v not in VARIANTS]
    if unknown:
        raise input_error("schedule.variants", "variants", f"names among {list(VARIANTS)}", unknown)
    logging = cfg.logger.enabled and _is_rank_zero()
    if resume is None:
        parent = _start_run(cfg, "parent", _default_run_name(cfg), parent_of_job)
        if parent is not None:
            write_run_record(run_dir, replace(parent.record, schedule="pretrain_online"))
    else:
        run_dir = _transfer_folder(resume, logging)
        parent = _reopen(cfg, run_dir, None)
    parent_id = parent.run_id if parent is not None else None
    open_runs = [parent] if parent is not None else []

    def close(run: TrainingRun | None) -> None:
        if run is not None:
            run.finish()
            open_runs.remove(run)

    def stage(name: str, kind: str, run_stage) -> StageResult:
        """Run stage ``name`` (``run_stage(folder, run, ckpt)``) unless it finished; resume it if started."""
        folder = run_dir / _file_safe(name)
        done = read_stage_result(folder)
        if done is not None:
            if parent is not None and done.run_id is not None:
                status = parent.client.get_run(done.run_id).info.status
                if status != "FINISHED":  # killed between stage.json and closing its run
                    parent.client.set_terminated(done.run_id, "FINISHED")
            return done
        ckpt_dir = folder / "checkpoints"
        ckpt = latest_checkpoint(ckpt_dir)
        if ckpt is not None:
            _check_resume_compatible(cfg, ckpt, kind)
        if logging and read_run_record(ckpt_dir) is not None:
            run = _reopen(cfg, ckpt_dir, ckpt)
        else:
            run = _start_run(cfg, name, name, parent_id)
        if run is not None:
            open_runs.append(run)
        result = run_stage(folder, run, ckpt)
        write_stage_result(folder, result)
        close(run)
        return result

    try:
        pre_learning = learning_config(sc, **{k: sc.pretrain[k] for k in ("lr", "grad_clip", "geo_weight")})
        stages = [
            stage(
                "pretrain",
                "offline",
                lambda folder, run, ckpt: offline_stage(
                    cfg, folder, run, pre_learning, cfg.dataset, name="pretrain", resume=ckpt
                ),
            )
        ]
        stream_files, heldout_files = _stream_files(cfg, sc.stream_dataset)
        online_learning = learning_config(sc)
        for variant in sc.variants:
            init, learn = VARIANTS[variant]

            def run_online(folder, run, ckpt, variant=variant, init=init, learn=learn) -> StageResult:
                return online_stage(
                    cfg,
                    folder,
                    run,
                    online_learning,
                    stream_files,
                    heldout_files,
                    learn=learn,
                    init_checkpoint=stages[0].checkpoint if init == "pretrained" else None,
                    name=variant,
                    min_events=sc.stream_dataset.get("min_events_per_bin", 10),
                    resume=ckpt,
                )

            stages.append(stage(variant, "online", run_online))
        curves = {s.name: s.curve for s in stages[1:]}
        png = plot_curves(
            curves,
            run_dir / "transfer_curves.png",
            title="pretrained (PT), PT + online (PT+OL), online from scratch (TFS)",
        )
        csv_paths = [
            write_curve_csv(s.curve, run_dir / f"curve_{_file_safe(s.name)}.csv", label=s.name)
            for s in stages[1:]
        ]
        if parent is not None:
            parent.log_artifact(png, "plots")
            for p in csv_paths:
                parent.log_artifact(p, "plots")
            for s in stages[1:]:
                key = _file_safe(s.name)  # MLflow metric names allow no "+"
                parent.log_metrics(
                    {f"{key}/heldout_abs_rel": s.metrics["abs_rel"], f"{key}/heldout_rsat": s.metrics["rsat"]}
                )
            close(parent)
    finally:
        for run in open_runs:  # only after an error
            run.finish("FAILED")
    _write_result(run_dir, parent_id, stages, multi_stage=True)
    return TrainResult(run_id=parent_id, run_dir=run_dir, stages=stages)


def _write_result(run_dir: Path, run_id: str | None, stages: list[StageResult], multi_stage: bool) -> None:
    """``result.json`` (rank 0 only): the job's MLflow run and its stage's result fields, or for a
    multi-stage job the list of its stages' results under ``stages``."""
    if not _is_rank_zero():
        return
    values = {"run_id": run_id} | (
        {"stages": [s.to_json() for s in stages]} if multi_stage else stages[0].to_json()
    )
    with atomic_path(run_dir / "result.json") as tmp:
        tmp.write_text(json.dumps(values, indent=2, default=str))


def _refuse_transfer_folder(resume: str | os.PathLike, kind: str) -> None:
    """A clear error if a single-stage schedule is asked to resume a pretrain_online run folder."""
    record = read_run_record(resume) if Path(resume).is_dir() else None
    if record is not None and record.schedule == "pretrain_online":
        raise input_error(
            "resume",
            "schedule",
            f"schedule=pretrain_online to resume the pretrain_online run folder {resume}",
            f"schedule={kind}",
        )


def train(cfg: DictConfig, run_dir: str | os.PathLike) -> TrainResult:
    """Run the training job of ``cfg`` (the composed ``train`` config) with outputs in ``run_dir``.

    With ``cfg.resume`` set, continue the killed run of that folder (module docstring).
    """
    run_dir = Path(run_dir)
    kind = _check_schedule(cfg)
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    parent = sweep_parent()
    parent_id = parent.run_id if parent is not None else None
    if kind == "pretrain_online":
        return _pretrain_online(cfg, run_dir, parent_id, resume=cfg.resume)

    resume_ckpt = ckpt_dir = None
    if cfg.resume is not None:
        _refuse_transfer_folder(cfg.resume, kind)
        resume_ckpt, ckpt_dir = resolve_resume(cfg.resume)
        _check_resume_compatible(cfg, resume_ckpt, kind)
        run = _reopen(cfg, ckpt_dir, resume_ckpt)
    else:
        run = _start_run(cfg, kind, _default_run_name(cfg), parent_id)

    status = "FAILED"
    try:
        learning = learning_config(cfg.schedule)
        if kind == "offline":
            stage = offline_stage(
                cfg, run_dir, run, learning, cfg.dataset, resume=resume_ckpt, ckpt_dir=ckpt_dir
            )
        else:
            stream_files, heldout_files = _stream_files(cfg, cfg.dataset)
            stage = online_stage(
                cfg,
                run_dir,
                run,
                learning,
                stream_files,
                heldout_files,
                learn=cfg.schedule.learn,
                init_checkpoint=cfg.schedule.init_checkpoint,
                min_events=cfg.dataset.get("min_events_per_bin", 10),
                resume=resume_ckpt,
                ckpt_dir=ckpt_dir,
            )
        status = "FINISHED"
    finally:
        if run is not None:
            run.finish(status)
    _write_result(run_dir, run.run_id if run else None, [stage], multi_stage=False)
    return TrainResult(run_id=run.run_id if run else None, run_dir=run_dir, stages=[stage])
