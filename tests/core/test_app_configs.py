"""Every app's config composes, and every option of every group instantiates what it configures (no
training, no data): the network (``model``), the CM backend (``backend`` with ``loss.motion``), the learning
settings (``schedule`` with ``loss``) and the schedule's Lightning module, the offline datamodule
(``data``), the Lightning Trainer (``trainer``; a GPU one only where a GPU exists), the synthetic world
(``dataset.sim``). About 30 s on 2 CPU cores."""

from __future__ import annotations

from pathlib import Path

import hydra
import lightning as L
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import DictConfig, OmegaConf

import evdepth.conf
import evdepth.model
from evdepth.backends import CMBackend
from evdepth.bench.study_config import study_config_from_dict
from evdepth.components import build_backend, build_net
from evdepth.conf import dataset_config
from evdepth.errors import EvdepthInputError
from evdepth.sim.config import SimConfig
from evdepth.train.job_settings import build_datamodule, build_trainer, learning_config
from evdepth.train.offline import OfflineSchedule
from evdepth.train.recurrent import RecurrentSchedule
from evdepth.train.step import LearningConfig
from evdepth.train.training_data import DataPosition, OrderedDataModule

CONF = Path(evdepth.conf.__file__).parent
#: The option groups of evdepth-train (the app that composes them all).
TRAIN_GROUPS = [
    "dataset",
    "model",
    "backend",
    "loss",
    "schedule",
    "trainer",
    "logger",
    "callbacks",
    "experiment",
]
TRAIN_OPTIONS = [(g, p.stem) for g in TRAIN_GROUPS for p in sorted((CONF / g).glob("*.yaml"))]
#: The groups the other apps choose from, each option composed in each app.
APP_GROUPS = {
    "eval": ["backend", "loss", "model"],
    "infer": ["backend", "loss", "model"],
    "fly": ["backend", "loss"],
}
APP_OPTIONS = [
    (a, g, p.stem) for a, gs in APP_GROUPS.items() for g in gs for p in sorted((CONF / g).glob("*.yaml"))
]


def _compose(app: str, overrides: list[str]) -> DictConfig:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name=app, overrides=overrides)


def _instantiate_parts(cfg: DictConfig) -> None:
    """Build what the config's sections configure (each must build, with its own types)."""
    assert isinstance(build_net(cfg.model), evdepth.model.DepthPoseNet)
    backend = build_backend(cfg.backend, cfg.loss.motion)
    assert isinstance(backend, CMBackend) and backend.name == cfg.backend.name
    if (cfg.get("dataset") or {}).get("kind") == "synthetic":
        SimConfig.from_mapping(OmegaConf.to_container(cfg.dataset.sim, resolve=True))


@pytest.mark.parametrize(("group", "option"), TRAIN_OPTIONS, ids=[f"{g}={o}" for g, o in TRAIN_OPTIONS])
def test_every_train_option_instantiates(group, option, tmp_path):
    recipe = group == "experiment" and option in ("mvsec", "dsec", "uzh_fpv")
    cfg = _compose("train", [f"{group}={option}", *([f"data_root={tmp_path}"] if recipe else [])])
    OmegaConf.to_container(cfg, resolve=True)
    _instantiate_parts(cfg)
    assert isinstance(learning_config(cfg.schedule, cfg.loss), LearningConfig)
    assert issubclass(hydra.utils.instantiate(cfg.schedule.module).func, RecurrentSchedule)
    if cfg.schedule.kind == "pretrain_online":
        learning_config(cfg.schedule.pretrain, cfg.loss, "schedule.pretrain")
        assert hydra.utils.instantiate(cfg.schedule.pretrain.module).func is OfflineSchedule
        SimConfig.from_mapping(OmegaConf.to_container(cfg.schedule.stream_dataset.sim, resolve=True))
    datamodule = build_datamodule(
        cfg.data,
        position=DataPosition(),
        dataset=dataset_config(
            "synthetic"
        ),  # a recipe's real data is not there: its slicing is what is built
        cache_root=tmp_path,
        window=cfg.loss.window,
        seed=cfg.seed,
    )
    assert isinstance(datamodule, OrderedDataModule) and datamodule.slice_len == cfg.data.slice_len
    if cfg.trainer.accelerator != "gpu" or torch.cuda.is_available():
        trainer = _trainer(cfg, tmp_path)
        assert isinstance(trainer, L.Trainer) and trainer.max_steps == cfg.trainer.max_steps
        assert trainer.max_epochs == cfg.trainer.max_epochs and trainer.world_size == cfg.trainer.devices


def _trainer(cfg: DictConfig, run_dir: Path, **job: object) -> L.Trainer:
    """The config's Trainer with the arguments evdepth-train adds (no logger, no callbacks here)."""
    return build_trainer(
        cfg.trainer,
        logger=False,
        callbacks=[],
        default_root_dir=str(run_dir),
        enable_progress_bar=False,
        **job,
    )


def test_the_trainer_keys_the_stage_sets_replace_the_groups():
    cfg = _compose("train", ["trainer.max_epochs=7"])
    assert _trainer(cfg, Path("."), max_epochs=1).max_epochs == 1


@pytest.mark.parametrize(
    ("overrides", "error"),
    [
        (["+trainer.max_stepz=5"], r"trainer\.max_stepz: field 'max_stepz': expected an argument of Trainer"),
        (["trainer._target_=lightning.NoTrainer"], r"trainer: field '_target_'.*importable Trainer"),
        (["trainer._partial_=false"], r"trainer: field '_partial_': expected true.*found False"),
    ],
)
def test_a_bad_trainer_key_is_named(overrides, error):
    cfg = _compose("train", overrides)
    with pytest.raises(EvdepthInputError, match=error):
        _trainer(cfg, Path("."))


@pytest.mark.parametrize(
    ("app", "group", "option"), APP_OPTIONS, ids=[f"{a}:{g}={o}" for a, g, o in APP_OPTIONS]
)
def test_every_option_of_the_other_apps_instantiates(app, group, option):
    cfg = _compose(app, [f"{group}={option}"])
    OmegaConf.to_container(cfg, resolve=True)
    _instantiate_parts(cfg)
    if app == "fly":
        assert isinstance(learning_config(cfg.online, cfg.loss, "online"), LearningConfig)


@pytest.mark.parametrize("app", ["data", "bench"])
def test_the_data_and_bench_apps_compose(app):
    cfg = _compose(app, [])
    plain = OmegaConf.to_container(cfg, resolve=True)
    if app == "data":
        SimConfig.from_mapping(plain["dataset"]["sim"])
    else:
        study = study_config_from_dict(plain["bench"])
        assert (
            study.pipeline.num_bins == plain["loss"]["window"]
            and study.pipeline.lr == plain["schedule"]["lr"]
        )
