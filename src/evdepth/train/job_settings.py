"""The training-only parts of a job built from its config: learning settings, the datamodule, the Lightning
Trainer, dataset files.

The network and the CM backend come from :mod:`evdepth.components` (shared with evdepth-eval).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from omegaconf import DictConfig, OmegaConf

from evdepth.data.cache import ensure_dataset
from evdepth.data.datamodule import EventDataModule
from evdepth.errors import input_error
from evdepth.tracking.run_lifecycle import JobTags
from evdepth.train.step import VARIANTS, LearningConfig

if TYPE_CHECKING:
    import lightning as L


def learning_config(optim_cfg: DictConfig, loss_cfg: DictConfig, prefix: str = "schedule") -> LearningConfig:
    """:class:`LearningConfig` from an optimiser section (``schedule``, ``schedule.pretrain``, fly's
    ``online``: ``lr``, ``grad_clip``, ``fused_adam``, offline's ``variant``) and the ``loss`` section (the
    window, base, λ_geo, its direction and the warp-out guard). ``prefix`` is the optimiser section's key,
    named by the errors. A section without ``variant`` (the online schedules) learns self-supervised.
    """
    loss = {
        "geo_weight": loss_cfg.geo_weight,
        "window": loss_cfg.window,
        "base": loss_cfg.base,
        "geo_direction": loss_cfg.geo_direction,
        "guard_weight": loss_cfg.guard.weight,
        "guard_rotation": loss_cfg.guard.max_rotation,
        "guard_translation": loss_cfg.guard.max_translation,
    }
    optim = {k: optim_cfg[k] for k in ("lr", "grad_clip", "fused_adam")}
    optim["variant"] = optim_cfg.get("variant", VARIANTS[0])
    sources = {k: f"{prefix}.{k}" for k in optim} | {k: f"loss.{k}" for k in ("geo_weight", "window", "base")}
    sources |= {"geo_direction": "loss.geo_direction"}
    return LearningConfig(**optim, **loss, sources=sources)


def job_tags(cfg: DictConfig) -> JobTags:
    """What the runs of the training job ``cfg`` are tagged with (:mod:`evdepth.tracking.run_lifecycle`)."""
    return JobTags(
        schedule=cfg.schedule.kind,
        dataset=cfg.dataset.get("name"),
        backend=cfg.backend.name,
        motion=cfg.loss.motion,
        accelerator=cfg.trainer.accelerator,
        devices=str(cfg.trainer.devices),
        strategy=str(cfg.trainer.strategy),
    )


def build_datamodule(data_cfg: DictConfig, **job: object) -> EventDataModule:
    """The offline stage's datamodule: the ``data`` section (``_target_`` with ``_partial_: true``; its
    slices, batches, workers and augmentation) instantiated with the job's parts ``job`` (``position``,
    ``dataset``, ``cache_root``, ``window``, ``seed``), by default an
    :class:`~evdepth.train.training_data.OrderedDataModule`.
    """
    return hydra.utils.instantiate(data_cfg, _convert_="all")(**job)


def build_trainer(trainer_cfg: DictConfig, **job: object) -> L.Trainer:
    """The Lightning Trainer of the ``trainer`` group (``_target_: lightning.Trainer`` with ``_partial_:
    true``; conf/trainer/*.yaml) called with the job's own arguments ``job`` (its logger, callbacks,
    plugins, run dir, and the keys a stage fixes, e.g. the online stage's ``max_epochs=1``), which replace
    the group's keys of the same name.

    Raises:
        EvdepthInputError: a ``_target_`` that does not import, or a key that is not an argument of the
            target (named ``trainer.<key>``).
    """
    if trainer_cfg.get("_partial_") is not True:
        partial = trainer_cfg.get("_partial_")
        raise input_error("trainer", "_partial_", "true (the job adds its logger and callbacks)", partial)
    try:
        make = hydra.utils.instantiate(trainer_cfg)
    except hydra.errors.InstantiationException as e:
        raise input_error("trainer", "_target_", "an importable Trainer class (lightning.Trainer)", e) from e
    accepted = inspect.signature(make.func).parameters
    for key in sorted({*make.keywords, *job}):
        if key not in accepted:
            raise input_error(f"trainer.{key}", key, f"an argument of {make.func.__name__}", "unknown")
    return make(**job)


def dataset_files(
    dataset_cfg: DictConfig | Mapping[str, Any],
    cache_root: str,
    split: str,
    count: int | None,
    source: str,
    generate_workers: int = 2,
) -> list[Path]:
    """The first ``count`` (None: all) files of ``split`` of a dataset (generated if not cached); the
    dataset config is a config section or plain containers."""
    if isinstance(dataset_cfg, DictConfig):
        dataset_cfg = OmegaConf.to_container(dataset_cfg, resolve=True)
    cached = ensure_dataset(
        dataset_cfg,
        cache_root,
        num_workers=generate_workers,
        progress=False,
    )
    files = list(cached.files.get(split, []))
    if not files:
        raise input_error(
            f"{source}.split", "split", f"a split with sequences in {cached.root}", f"'{split}' with none"
        )
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise input_error(f"{source}.sequences", "sequences", "null or an integer >= 1", repr(count))
        if count > len(files):
            raise input_error(
                f"{source}.sequences",
                "sequences",
                f"at most the {len(files)} sequences of split '{split}'",
                count,
            )
        files = files[:count]
    return files
