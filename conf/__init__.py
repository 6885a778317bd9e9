"""The Hydra configs of the evdepth apps (``pkg://evdepth.conf``), and the structured configs they build on.

Importing this package (Hydra does, to read the configs: ``@hydra.main(config_path="pkg://evdepth.conf")``,
``initialize_config_module("evdepth.conf")``) registers in Hydra's ConfigStore the dataclasses whose fields
are their defaults' one home:

- ``dataset/sim/default``: :class:`evdepth.sim.config.SimConfig`, the synthetic world;
  ``dataset/synthetic.yaml`` puts it at ``dataset.sim`` (``defaults: [sim: default]``) and the variants hold
  only what they change.
- ``bench/default``: :class:`evdepth.bench.study_config.StudyConfig` in the layout of the ``bench`` section
  (:func:`~evdepth.bench.study_config.study_config_to_dict`); ``bench.yaml`` puts it at ``bench``
  (``defaults: [bench: default]``) and holds what the app changes and the references to the ``loss`` and
  ``schedule`` groups. Stored as plain values, not typed: a grid axis (``bench.backend``, ...) takes one value
  as well as a list (a ``-m`` sweep sets one), which a typed list field would refuse;
  :func:`~evdepth.bench.study_config.study_config_from_dict` checks the section, naming the key.
- ``controller/default``: :class:`evdepth.fly.controller.ControllerConfig`, the paper's yaw controller, and
  ``pilot/default``: :class:`evdepth.fly.pilot.PilotConfig`, the safety pilot; ``fly.yaml`` selects both
  (``evdepth-fly --cfg job --package controller`` prints the parameters). Typed: a bad type or an unknown key
  fails at composition, naming the key; ``OmegaConf.to_object`` builds the dataclass, whose checks name the
  key of a bad value.

The dataclasses themselves import neither Hydra nor OmegaConf (``jobs/gpu_speed_study.py`` runs the
benchmark on a machine with torch only).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from evdepth.bench.study_config import StudyConfig, study_config_to_dict
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.pilot import PilotConfig
from evdepth.sim.config import SimConfig


def _overridable(frozen: type) -> DictConfig:
    """The structured config of a frozen dataclass, writable (OmegaConf makes a frozen one read-only, which
    refuses every override); the frozen dataclass is what ``OmegaConf.to_object`` builds from it."""
    node = OmegaConf.structured(frozen)
    OmegaConf.set_readonly(node, False)
    return node


_STORE = ConfigStore.instance()
_STORE.store(group="dataset/sim", name="default", node=SimConfig)
_STORE.store(group="bench", name="default", node=study_config_to_dict(StudyConfig()))
_STORE.store(group="controller", name="default", node=_overridable(ControllerConfig))
_STORE.store(group="pilot", name="default", node=_overridable(PilotConfig))

#: The folder of the ``dataset`` group.
DATASET_DIR = Path(__file__).resolve().parent / "dataset"


def dataset_config(dataset: str | Path) -> dict[str, Any]:
    """A dataset config as plain containers, for scripts outside the Hydra apps: an option of the ``dataset``
    group (its name, or its file ``conf/dataset/<name>.yaml``) composed as the apps compose it (its defaults
    list, the :class:`SimConfig` defaults), so its cache key is theirs; any other YAML file as it is."""
    path = Path(dataset)
    if path.suffix != ".yaml":
        path = DATASET_DIR / f"{dataset}.yaml"
    if path.parent.name != DATASET_DIR.name or not (DATASET_DIR / path.name).is_file():
        return OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    from hydra import compose, initialize_config_module

    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return OmegaConf.to_container(compose(config_name=f"dataset/{path.stem}").dataset, resolve=True)
