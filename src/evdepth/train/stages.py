"""One stage of a training job: one Lightning fit (offline or online), its held-out evaluation, its result.

:func:`offline_stage` trains on dataset epochs (:class:`~evdepth.train.offline.OfflineSchedule`), then
evaluates the final network on held-out sequences (``eval.json``); :func:`online_stage` learns on one
stream (:class:`~evdepth.train.online.OnlineSchedule`) and records its held-out curve
(``heldout_curve.csv`` / ``.png``). Both write checkpoints to ``<run dir>/checkpoints`` next to ``run.json``
(the MLflow run to resume into) and resume from a checkpoint of their own schedule. The offline stage reads
its data in the resumable order of :mod:`evdepth.train.training_data`; every checkpoint records the job's
run id and resolved config (:func:`job_record`), which :func:`check_resume_compatible` checks.

A stage's outcome is a :class:`StageResult`; a finished stage of a multi-stage job leaves it as
``stage.json`` in its folder, and every job writes ``result.json`` (:func:`write_result`).
"""

from __future__ import annotations

import functools
import json
import math
import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from evdepth.atomic import atomic_path
from evdepth.backends import CMBackend
from evdepth.components import build_backend, build_net
from evdepth.data.cache import split_is_empty
from evdepth.data.stream import EventStream, first_item
from evdepth.errors import input_error
from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.eval.protocol import OFFLINE_SCHEDULE, ONLINE_SCHEDULE, run_protocol, section_protocol
from evdepth.eval.weights import load_weights
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.tracking.run_record import read_run_record, write_run_record
from evdepth.tracking.training_run import TrainingRun
from evdepth.train.checkpoints import (
    LAST,
    AtomicCheckpointIO,
    check_config_of,
    check_run_of,
    check_schedule_of,
    load_checkpoint,
)
from evdepth.train.curves import CurvePoint, HeldOutCurve, OfflineCurve, plot_curves, write_curve_csv
from evdepth.train.job_settings import build_datamodule, build_trainer, dataset_files
from evdepth.train.offline import OfflineSchedule
from evdepth.train.online import OnlineSchedule
from evdepth.train.previews import PreviewImages
from evdepth.train.step import LearningConfig
from evdepth.train.training_data import DataPosition

#: The schedule module whose checkpoints each kind of stage resumes from.
SCHEDULE_MODULES = {"offline": OfflineSchedule.__name__, "online": OnlineSchedule.__name__}
#: A finished stage of a multi-stage run leaves this file (its :class:`StageResult`) in its folder.
STAGE_FILE = "stage.json"
RESULT_FILE = "result.json"
#: Lightning notes that are expected here: checkpoints with manual optimisation hold the post-step state
#: (wanted), and the checkpoint folder holds run.json before the first checkpoint.
EXPECTED_LIGHTNING_WARNINGS = (
    ".*ModelCheckpoint with manual optimization.*",
    ".*Checkpoint directory .* exists and is not empty.*",
)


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


@dataclass
class TrainResult:
    """Outcome of a training job: its run (the parent run for pretrain_online), run dir and stages."""

    run_id: str | None
    run_dir: Path
    stages: list[StageResult]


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


def write_result(result: TrainResult, multi_stage: bool) -> None:
    """``result.json`` in the run dir (rank 0 only): the job's MLflow run and its stage's result fields, or
    for a multi-stage job the list of its stages' results under ``stages``."""
    if rank_zero_only.rank != 0:
        return
    stages = result.stages
    values = {"run_id": result.run_id} | (
        {"stages": [s.to_json() for s in stages]} if multi_stage else stages[0].to_json()
    )
    with atomic_path(result.run_dir / RESULT_FILE) as tmp:
        tmp.write_text(json.dumps(values, indent=2, default=str))


def check_resume_compatible(cfg: DictConfig, ckpt: Path, kind: str) -> dict[str, tuple[Any, Any]]:
    """A clear error unless ``ckpt`` can be resumed by the job of ``cfg``: a checkpoint of a stage of
    ``kind``, written by the run its folder's ``run.json`` names, with the job's config (up to the free and
    the ``resume_allow`` keys, :func:`~evdepth.train.checkpoints.check_config_of`) and a network that fits
    the model. Returns the changes of the allowed keys, ``{key: (old, new)}``."""
    loaded = load_checkpoint(ckpt)
    check_schedule_of(ckpt, loaded, SCHEDULE_MODULES[kind], kind)
    check_run_of(ckpt, loaded, read_run_record(ckpt.parent))
    changes = check_config_of(ckpt, loaded, job_config(cfg), cfg.get("resume_allow") or ())
    load_weights(build_net(cfg.model), ckpt, checkpoint=loaded)
    return changes


def job_config(cfg: DictConfig) -> dict[str, Any]:
    """The resolved config of the job as plain containers (what its checkpoints record)."""
    return OmegaConf.to_container(cfg, resolve=True)


def job_record(cfg: DictConfig, run: TrainingRun | None) -> dict[str, Any]:
    """What the checkpoints of a stage record about its job (``RecurrentSchedule.job``): run id, config."""
    return {"run_id": run.run_id if run is not None else None, "config": job_config(cfg)}


def online_files(cfg: DictConfig, dataset_cfg: DictConfig) -> tuple[list[Path], list[Path]]:
    """(stream, held-out) sequence files of an online stage (``schedule.stream`` / ``schedule.heldout``)."""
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


def _trainer(
    cfg: DictConfig, run: TrainingRun | None, run_dir: Path, callbacks: list, **overrides: object
) -> L.Trainer:
    """The Lightning trainer of the ``trainer`` group (``overrides`` replace its keys), logging to ``run``
    (:func:`~evdepth.train.job_settings.build_trainer`)."""
    return build_trainer(
        cfg.trainer,
        logger=run.lightning_logger() if run is not None else False,
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        default_root_dir=str(run_dir),
        **overrides,
    )


def _fit(trainer: L.Trainer, module: L.LightningModule, **kwargs: object) -> None:
    """``trainer.fit(module, **kwargs)`` without the :data:`EXPECTED_LIGHTNING_WARNINGS`."""
    with warnings.catch_warnings():
        for message in EXPECTED_LIGHTNING_WARNINGS:
            warnings.filterwarnings("ignore", message=message)
        trainer.fit(module, **kwargs)


def evaluate_stage(
    cfg: DictConfig,
    net: torch.nn.Module,
    backend: CMBackend,
    run: TrainingRun | None,
    run_dir: Path,
    device: torch.device,
) -> EvalResult | None:
    """Evaluate the final net on held-out sequences (``cfg.evaluate``); log and write ``eval.json``.

    The data and settings are the job's :func:`~evdepth.eval.protocol.run_protocol`, as ``evdepth-eval``
    reads them from a checkpoint of the job. None if ``evaluate.enabled`` is false.
    """
    ev = cfg.evaluate
    if not ev.enabled:
        return None
    protocol = run_protocol(job_config(cfg), OFFLINE_SCHEDULE)
    files = dataset_files(
        protocol.dataset,
        cfg.cache_root,
        protocol.split,
        protocol.sequences,
        "evaluate",
        cfg.data.generate_workers,
    )
    settings = protocol.settings(image_every=ev.image_every, max_image_windows=ev.max_image_windows)
    result = evaluate_sequences(net, files, backend, settings, device=device, progress=False)
    summary = {
        "split": protocol.split,
        "files": [str(f) for f in files],
        "n_frames": result.n_frames,
        "metrics": result.metrics,
        "baseline": result.baseline,
        "reference": result.reference,
        "per_sequence": result.per_sequence,
        "per_sequence_baseline": result.per_sequence_baseline,
    }
    path = run_dir / "eval.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(summary, indent=2))
    if run is not None:
        run.log_metrics({f"{protocol.split}/{k}": v for k, v in result.metrics.items()})
        run.log_metrics({f"{protocol.split}_baseline/{k}": v for k, v in result.baseline.items()})
        run.log_metrics({f"{protocol.split}_reference/{k}": v for k, v in result.reference.items()})
        run.log_artifact(path)
        run.log_images(result.images, f"images/{protocol.split}")
    return result


def offline_stage(
    cfg: DictConfig,
    run_dir: Path,
    run: TrainingRun | None,
    learning: LearningConfig,
    dataset_cfg: DictConfig,
    name: str = "offline",
    resume: Path | None = None,
    ckpt_dir: Path | None = None,
    module_cfg: DictConfig | None = None,
) -> StageResult:
    """Offline training on ``dataset_cfg`` (resuming from checkpoint ``resume``), then held-out evaluation.

    Checkpoints go to ``ckpt_dir`` (default ``<run_dir>/checkpoints``). ``module_cfg``: the schedule's
    Lightning module (``_target_``, ``_partial_: true``; default ``schedule.module``; the pretrain stage of
    ``pretrain_online`` passes ``schedule.pretrain.module``), built with the network, backend, ``learning``.
    """
    ckpt_dir = ckpt_dir or run_dir / "checkpoints"
    if run is not None:
        write_run_record(ckpt_dir, run.record)
    position = DataPosition()
    dm = build_datamodule(
        cfg.data,
        position=position,
        dataset=OmegaConf.to_container(dataset_cfg, resolve=True),
        cache_root=cfg.cache_root,
        window=learning.window,
        seed=cfg.seed,
    )
    net, backend = build_net(cfg.model), build_backend(cfg.backend, cfg.loss.motion)
    module = hydra.utils.instantiate(module_cfg if module_cfg is not None else cfg.schedule.module)(
        net, backend, learning
    )
    module.job = job_record(cfg, run)
    ck = cfg.callbacks.checkpoint
    callbacks: list = [
        position,
        ModelCheckpoint(
            dirpath=ckpt_dir,
            filename="step_{step:06d}",  # no "=": a path Hydra overrides take unquoted
            auto_insert_metric_name=False,
            every_n_train_steps=ck.every_n_train_steps,
            save_top_k=ck.save_top_k,
            save_last=True,
        ),
    ]
    if run is not None and cfg.callbacks.preview_images:
        callbacks.append(PreviewImages(run))
    curve = _offline_curve(cfg, dataset_cfg, run)
    if curve is not None:
        callbacks.append(curve)
    overrides = {}
    if split_is_empty(dataset_cfg, "val"):
        overrides["limit_val_batches"] = 0
    trainer = _trainer(cfg, run, run_dir, callbacks, **overrides)
    _fit(trainer, module, datamodule=dm, ckpt_path=str(resume) if resume is not None else None)
    last = ckpt_dir / LAST
    trainer.save_checkpoint(last, weights_only=False)
    result = StageResult(name=name, run_id=run.run_id if run else None, checkpoint=last)
    if curve is not None and trainer.is_global_zero:
        result.curve = curve.points
        _save_curve(curve.points, run_dir, name, run)
    if trainer.is_global_zero:
        evaluated = evaluate_stage(cfg, module.net, backend, run, run_dir, module.device)
        if evaluated is not None:
            result.metrics, result.baseline = evaluated.metrics, evaluated.baseline
        if run is not None and cfg.logger.log_checkpoints:
            run.log_artifact(last, "checkpoints")
    return result


def _offline_curve(cfg: DictConfig, dataset_cfg: DictConfig, run: TrainingRun | None) -> OfflineCurve | None:
    """The offline held-out curve of ``cfg.evaluate.curve`` (None when its ``every`` is null)."""
    cc = cfg.evaluate.get("curve") or {}
    if cc.get("every") is None:
        return None
    files = dataset_files(
        dataset_cfg, cfg.cache_root, cc.split, cc.sequences, "evaluate.curve", cfg.data.generate_workers
    )
    on_point = None if run is None else functools.partial(_log_curve_point, run)
    job = job_config(cfg) | {"dataset": OmegaConf.to_container(dataset_cfg, resolve=True)}
    settings = section_protocol(job, "evaluate.curve").settings()
    return OfflineCurve(files, cc.every, settings, on_point=on_point)


def _save_curve(points: list[CurvePoint], run_dir: Path, name: str, run: TrainingRun | None) -> None:
    """The held-out curve as ``heldout_curve.csv`` and ``.png`` in ``run_dir`` (and in MLflow, ``plots/``)."""
    csv_path = write_curve_csv(points, run_dir / "heldout_curve.csv", label=name)
    png_path = plot_curves({name: points}, run_dir / "heldout_curve.png", title=f"{name}: held-out sequence")
    if run is not None:
        run.log_artifact(csv_path, "plots")
        run.log_artifact(png_path, "plots")


def _log_curve_point(run: TrainingRun, point: CurvePoint) -> None:
    """Log a held-out curve point at its step (learning steps); a figure the point lacks (NaN: no GT depth)
    is not logged."""
    figures = {
        "heldout/abs_rel": point.abs_rel,
        "heldout/abs_rel_ratio": point.abs_rel_ratio,
        "heldout/mae": point.mae,
        "heldout/rsat": point.rsat,
        "heldout/cm_loss": point.cm_loss,
    }
    run.log_metrics({k: v for k, v in figures.items() if math.isfinite(v)}, step=point.step)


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
    min_events: int = MIN_EVENTS_PER_BIN,
    resume: Path | None = None,
    ckpt_dir: Path | None = None,
) -> StageResult:
    """Online learning on the stream of ``stream_files``; checkpoints evaluated on ``heldout_files``.

    ``learn``: false freezes the network (forward and loss only). ``init_checkpoint``: the network's
    starting weights (None: from scratch). ``resume``: a checkpoint of this stage to continue from
    (weights, Adam state, stream position, hidden state, the held-out curve so far; ``init_checkpoint`` is
    then ignored). Checkpoints go to ``ckpt_dir`` (default ``<run_dir>/checkpoints``).
    """
    sc = cfg.schedule
    ckpt_dir = ckpt_dir or run_dir / "checkpoints"
    if run is not None:
        write_run_record(ckpt_dir, run.record)
    net, backend = build_net(cfg.model), build_backend(cfg.backend, cfg.loss.motion)
    module = hydra.utils.instantiate(sc.module)(net, backend, learning, learn=learn)
    module.job = job_record(cfg, run)
    checkpoint = None
    if resume is not None:
        checkpoint = load_checkpoint(resume)
        module.resume_from(checkpoint, resume)
    elif init_checkpoint is not None:
        load_weights(net, init_checkpoint)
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
    on_point = None if run is None else functools.partial(_log_curve_point, run)
    settings = run_protocol(job_config(cfg), ONLINE_SCHEDULE).settings()
    curve = HeldOutCurve(heldout_files, sc.heldout.every, ckpt_dir, settings, on_point=on_point)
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
    _fit(trainer, module, train_dataloaders=loader)
    last = ckpt_dir / LAST
    trainer.save_checkpoint(last, weights_only=False)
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
    _save_curve(curve.points, run_dir, name, run)
    if run is not None:
        run.log_metrics(throughput, step=module.windows_seen)
        if cfg.logger.log_checkpoints:
            run.log_artifact(last, "checkpoints")
    return result
