"""Every option of every config group of evdepth-train composes and resolves; bad choices are named."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf
from train_helpers import compose_train, run_cli

import evdepth.conf
from evdepth.errors import EvdepthInputError
from evdepth.train.runner import train

CONF = Path(evdepth.conf.__file__).parent
GROUPS = ["dataset", "model", "backend", "loss", "schedule", "trainer", "logger", "callbacks", "experiment"]
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((CONF / g).glob("*.yaml"))]


@pytest.mark.parametrize(("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_group_option_composes_and_resolves(group, option):
    cfg = compose_train([f"{group}={option}"])
    plain = OmegaConf.to_container(cfg, resolve=True)
    assert plain["schedule"]["kind"] in ("offline", "online", "pretrain_online")
    if group == "experiment":
        assert (CONF / group / f"{option}.yaml").read_text().startswith("# @package _global_")


def test_the_experiments_exist():
    assert {"smoke", "main"} <= {p.stem for p in (CONF / "experiment").glob("*.yaml")}


@pytest.mark.parametrize(
    ("option", "target", "key", "value"),
    [
        ("local_joblib", "JoblibLauncher", "n_jobs", 2),
        ("slurm", "SlurmLauncher", "array_parallelism", 16),
    ],
)
def test_launcher_configs_select_the_plugins(option, target, key, value):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"hydra/launcher={option}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(target)
    assert cfg.hydra.launcher[key] == value


def test_unknown_group_option_is_named_with_the_available_ones():
    with pytest.raises(MissingConfigException) as info:
        compose_train(["schedule=nonsense"])
    assert "nonsense" in str(info.value) and "offline" in str(info.value)


def test_bad_schedule_values_are_named(tiny, tmp_path):
    with pytest.raises(EvdepthInputError, match="schedule.kind"):
        train(tiny("schedule.kind=sideways"), tmp_path / "a")
    with pytest.raises(EvdepthInputError, match="schedule.lr"):
        train(tiny("schedule.lr=-1", "logger=none"), tmp_path / "b")
    with pytest.raises(EvdepthInputError, match="nowhere.ckpt"):
        train(
            tiny(
                "schedule=online",
                "logger=none",
                f"schedule.init_checkpoint={tmp_path / 'nowhere.ckpt'}",
                "schedule.stream.sequences=1",
            ),
            tmp_path / "c",
        )


def test_help_lists_the_config_groups(tmp_path):
    proc = run_cli(["--help"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for line in (
        "schedule: offline, online, pretrain_online",
        "backend: batched, kernel, naive",
        "experiment:",
    ):
        assert line in proc.stdout, proc.stdout
