"""The ``loss`` config group is the one home of the CM loss settings: a setting overridden once on the command
line reaches every consumer (training and its held-out evaluation, evdepth-eval, evdepth-infer, evdepth-fly's
online learning, evdepth-bench's learning step), and the old homes are gone, so training and evaluation
cannot use different windows."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import DictConfig, OmegaConf

from evdepth.apps.eval_config import eval_protocol
from evdepth.apps.infer import settings_of
from evdepth.bench.study_config import study_config_from_dict
from evdepth.components import build_backend
from evdepth.eval.protocol import OFFLINE_SCHEDULE, ONLINE_SCHEDULE, run_protocol
from evdepth.train.job_settings import learning_config

#: One override per setting, each unlike its default (conf/loss/default.yaml).
OVERRIDES = {
    "window": 4,
    "base": 3,
    "geo_weight": 0.2,
    "geo_direction": "earlier_to_later",
    "motion": "linear",
    "guard.weight": 0.5,
    "guard.max_rotation": 0.3,
    "guard.max_translation": 0.4,
}
COMMAND_LINE = [f"loss.{key}={value}" for key, value in OVERRIDES.items()]


def _compose(app: str, overrides: list[str]) -> DictConfig:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name=app, overrides=overrides)


def _learned(learning) -> dict[str, object]:
    """The loss settings of a :class:`~evdepth.train.recurrent.LearningConfig`, by loss-group key."""
    return {
        "window": learning.window,
        "base": learning.base,
        "geo_weight": learning.geo_weight,
        "geo_direction": learning.geo_direction,
        "guard.weight": learning.guard_weight,
        "guard.max_rotation": learning.guard_rotation,
        "guard.max_translation": learning.guard_translation,
    }


def _without_motion() -> dict[str, object]:
    return {k: v for k, v in OVERRIDES.items() if k != "motion"}


@pytest.mark.parametrize("schedule", ["offline", "online", "pretrain_online"])
def test_training_and_its_held_out_evaluation_see_each_loss_setting(schedule):
    cfg = _compose("train", [f"schedule={schedule}", *COMMAND_LINE])
    assert _learned(learning_config(cfg.schedule, cfg.loss)) == _without_motion()
    assert build_backend(cfg.backend, cfg.loss.motion).motion == "linear"
    plain = OmegaConf.to_container(cfg, resolve=True)
    stage = ONLINE_SCHEDULE if schedule != "offline" else OFFLINE_SCHEDULE
    protocol = run_protocol(plain, stage)
    assert (protocol.window, protocol.base) == (4, 3)
    if schedule == "pretrain_online":
        pretrain = learning_config(cfg.schedule.pretrain, cfg.loss, "schedule.pretrain")
        assert _learned(pretrain) == _without_motion()
        assert (pretrain.lr, cfg.schedule.lr) == (1e-4, 1e-5)  # the offline and the online optimiser
        assert run_protocol(plain, OFFLINE_SCHEDULE).base == 3


def test_evaluation_inference_flight_and_bench_see_each_loss_setting():
    evaluated = _compose("eval", COMMAND_LINE)
    protocol = eval_protocol(evaluated)
    assert (protocol.window, protocol.base) == (4, 3)
    assert build_backend(evaluated.backend, evaluated.loss.motion).motion == "linear"

    inferred = _compose("infer", COMMAND_LINE)
    assert settings_of(inferred).window == 4
    assert build_backend(inferred.backend, inferred.loss.motion).motion == "linear"

    flown = _compose("fly", COMMAND_LINE)
    assert _learned(learning_config(flown.online, flown.loss, "online")) == _without_motion()
    assert build_backend(flown.backend, flown.loss.motion).motion == "linear"

    bench = _compose("bench", COMMAND_LINE)
    study = study_config_from_dict(OmegaConf.to_container(bench.bench, resolve=True))
    step = study.pipeline
    assert (step.num_bins, step.base, step.geo_weight, step.motion) == (4, 3, 0.2, "linear")
    assert study.cm.motion == "linear"


@pytest.mark.parametrize(
    ("app", "old_key"),
    [
        ("train", "schedule.base=3"),
        ("train", "schedule.window=5"),
        ("train", "schedule.geo_weight=0.1"),
        ("train", "backend.base=3"),
        ("train", "backend.motion=linear"),
        ("eval", "base=3"),
        ("eval", "window=5"),
        ("infer", "window=5"),
        ("fly", "online.window=5"),
    ],
)
def test_the_former_homes_of_the_loss_settings_are_gone(app, old_key):
    """``schedule.base=3`` once trained with base 3 while evdepth-eval read ``backend.base``: now an error."""
    with pytest.raises(ConfigCompositionException, match="Could not override"):
        _compose(app, [old_key])
