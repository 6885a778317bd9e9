"""SimConfig validation and the dataset YAML files that carry a `sim:` block."""

from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_module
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


def test_default_yaml_sim_block_lists_every_field_with_its_default():
    raw = OmegaConf.to_container(OmegaConf.load(CONF / "synthetic.yaml"))
    assert raw["sim"] == vars(SimConfig())


def test_variants_are_distinct_domains():
    scenes = set()
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        for path in sorted(CONF.glob("synthetic*.yaml")):
            scenes.add(compose(config_name=f"dataset/{path.stem}").dataset.sim.scene)
    assert len(scenes) >= 4


def test_default_yaml_reads_with_plain_yaml_too():
    """Numbers must be YAML 1.1 floats (e.g. 1.0e-6, not 1e-06) so that any YAML reader gets numbers."""
    raw = yaml.safe_load((CONF / "synthetic.yaml").read_text())
    SimConfig.from_mapping(raw["sim"])
