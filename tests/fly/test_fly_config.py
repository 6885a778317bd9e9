"""The controller and pilot of evdepth-fly are structured configs (``controller/default``, ``pilot/default``
in Hydra's ConfigStore): composed with the paper's parameters, overridable, bad values and keys named."""

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException

from evdepth.apps.fly import flight_setup
from evdepth.errors import EvdepthInputError
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.pilot import PilotConfig


def compose_fly(*overrides):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        return compose("fly", overrides=list(overrides))


def test_controller_and_pilot_compose_with_the_papers_parameters_and_take_overrides():
    setup = flight_setup(compose_fly(), n_bins=10)
    assert isinstance(setup.controller, ControllerConfig) and isinstance(setup.pilot, PilotConfig)
    c = setup.controller  # the paper's controller (§3.4, supplement)
    assert (c.n_bins, c.goal_gain, c.avoid_gain, c.alpha, c.sigma) == (8, 0.2, 1.0, 0.5, 12.0)
    assert setup.pilot == PilotConfig()
    changed = flight_setup(compose_fly("pilot.distance=0.45", "controller.avoid_gain=2"), n_bins=10)
    assert changed.pilot.distance == 0.45 and changed.controller.avoid_gain == 2.0
    assert changed.controller.sigma == 12.0


@pytest.mark.parametrize("override", ["controller.sigma=-1", "pilot.min_bins=0"])
def test_a_bad_value_is_named_by_the_dataclass(override):
    with pytest.raises(EvdepthInputError, match=override.split("=")[0].replace(".", r"\.")):
        flight_setup(compose_fly(override), n_bins=10)


@pytest.mark.parametrize("override", ["controller.n_bins=2.5", "pilot.bogus=1", "pilot.distance=near"])
def test_a_bad_type_or_unknown_key_fails_at_composition_naming_it(override):
    with pytest.raises(ConfigCompositionException) as caught:
        compose_fly(override)
    assert f"full_key: {override.split('=')[0]}" in str(caught.value.__cause__)
