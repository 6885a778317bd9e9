"""The controller and pilot of conf/fly.yaml are instantiated from their ``_target_`` (Hydra), overridable."""

import pytest
from hydra import compose, initialize_config_module

from evdepth.apps.fly import flight_setup
from evdepth.errors import EvdepthInputError
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.pilot import PilotConfig


def compose_fly(*overrides):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        return compose("fly", overrides=list(overrides))


def test_controller_and_pilot_instantiate_with_the_papers_parameters():
    setup = flight_setup(compose_fly("pilot.distance=0.3"), n_bins=10)
    assert isinstance(setup.controller, ControllerConfig) and isinstance(setup.pilot, PilotConfig)
    c = setup.controller  # the paper's controller (§3.4, supplement)
    assert (c.n_bins, c.goal_gain, c.avoid_gain, c.alpha, c.sigma) == (8, 0.2, 1.0, 0.5, 12.0)
    assert setup.pilot.distance == 0.3


def test_bad_controller_value_and_target_are_named():
    with pytest.raises(EvdepthInputError, match="controller.sigma"):
        flight_setup(compose_fly("controller.sigma=-1"), n_bins=10)
    with pytest.raises(EvdepthInputError, match="pilot.*_target_"):
        flight_setup(compose_fly("pilot._target_=evdepth.fly.controller.ControllerConfig"), n_bins=10)
