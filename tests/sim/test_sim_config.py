"""SimConfig validation and the dataset YAML files that carry a `sim:` block."""

import dataclasses
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from evdepth.errors import EvdepthInputError
from evdepth.sim.config import SCENE_FAMILIES, SimConfig

CONF = Path(__file__).resolve().parents[2] / "conf" / "dataset"
TOP_KEYS = {
    "kind",
    "name",
    "height",
    "width",
    "bin_duration",
    "bin_cap",
    "min_events_per_bin",
    "sequence_duration",
    "splits",
    "seed",
    "sim",
}


def test_defaults_are_valid_and_documented_families_exist():
    cfg = SimConfig()
    assert cfg.scene in SCENE_FAMILIES and cfg.texture_family == "noise" and cfg.layout == "room"


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"scene": "moon_base"}, "scene"),
        ({"motion": "teleport"}, "motion"),
        ({"contrast_pos": -0.1}, "contrast_pos"),
        ({"texture_size": 1000}, "texture_size"),
        ({"refractory": -1e-3}, "refractory"),
        ({"room_height": "high"}, "room_height"),
        ({"n_boxes": 2.5}, "n_boxes"),
        ({"box_size_max": 0.1}, "box_size_max"),
        ({"wall_margin": 5.0}, "wall_margin"),
        ({"supersample": 0}, "supersample"),
        ({"texture_rotation": "yes"}, "texture_rotation"),
        ({"noise_rate": float("nan")}, "noise_rate"),
    ],
)
def test_invalid_values_raise_naming_the_field(overrides, field):
    with pytest.raises(EvdepthInputError, match=f"'{field}'"):
        SimConfig(**overrides)


def test_unknown_scene_lists_the_valid_families():
    with pytest.raises(EvdepthInputError) as info:
        SimConfig(scene="moon_base")
    for family in SCENE_FAMILIES:
        assert family in str(info.value)


def test_unknown_mapping_key_is_an_error():
    with pytest.raises(EvdepthInputError, match="'contrast'"):
        SimConfig.from_mapping({"contrast": 0.2})


def test_integer_values_for_float_fields_are_accepted():
    assert SimConfig(room_length=7).room_length == 7.0


@pytest.mark.parametrize("path", sorted(CONF.glob("synthetic*.yaml")), ids=lambda p: p.stem)
def test_dataset_yaml_composes_and_builds_a_sim_config(path):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        composed = compose(config_name=f"dataset/{path.stem}").dataset
    assert set(composed.keys()) == TOP_KEYS
    assert composed.kind == "synthetic"
    cfg = SimConfig.from_mapping(OmegaConf.to_container(composed.sim), source=str(path))
    assert cfg.scene in SCENE_FAMILIES


def test_the_sim_defaults_are_the_dataclass_s_and_a_misspelt_key_is_named():
    """``dataset.sim`` is SimConfig as a structured config (conf/__init__.py): defaults written once."""
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        composed = compose(config_name="train").dataset.sim
        assert OmegaConf.to_container(composed) == vars(SimConfig())
        with pytest.raises(ConfigCompositionException, match="contrast"):
            compose(config_name="train", overrides=["dataset.sim.contrast=0.2"])
        with pytest.raises(ConfigCompositionException, match="n_boxes"):
            compose(config_name="train", overrides=["dataset.sim.n_boxes=many"])


def test_variants_are_distinct_domains():
    scenes = set()
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        for path in sorted(CONF.glob("synthetic*.yaml")):
            scenes.add(compose(config_name=f"dataset/{path.stem}").dataset.sim.scene)
    assert len(scenes) >= 4


@pytest.mark.parametrize("path", sorted(CONF.glob("synthetic*.yaml")), ids=lambda p: p.stem)
def test_dataset_yaml_reads_with_plain_yaml_too(path):
    """Numbers must be YAML 1.1 floats (e.g. 1.0e-6, not 1e-06) so that any YAML reader gets numbers."""
    sim = yaml.safe_load(path.read_text()).get("sim") or {}
    types = {f.name: f.type for f in dataclasses.fields(SimConfig)}
    numbers = {k: v for k, v in sim.items() if types[k] in ("float", "int")}
    assert all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers.values()), numbers
