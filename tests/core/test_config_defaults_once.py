"""No default is written twice: where a structured config of the ConfigStore (``conf/__init__.py``) lands, no
YAML file of ``conf/`` sets a key to that dataclass's default while the key still holds it. A file that sets a
default back after an earlier layer changed it (``experiment/fly_smoke.yaml`` on ``fly.yaml``) is no repeat.

Every YAML file is visited in a composition: Hydra's defaults list (its internal ``create_defaults_list``, the
layers in merge order, nothing merged or resolved), one config repository for all: about 4 s on 2 CPU
cores."""

from __future__ import annotations

import copy
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
from hydra import initialize_config_module
from hydra._internal.config_repository import CachingConfigRepository
from hydra._internal.defaults_list import create_defaults_list
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import OmegaConf

import evdepth.conf

CONF = Path(evdepth.conf.__file__).parent
APPS = ["train", "fly", "eval", "infer", "data", "bench"]
#: The config files of conf/ but Hydra's own (hydra/launcher), as config paths ("fly", "dataset/mvsec").
CONFIG_PATHS = sorted(
    p.relative_to(CONF).with_suffix("").as_posix()
    for p in CONF.rglob("*.yaml")
    if p.relative_to(CONF).parts[0] != "hydra"
)

#: A layer of a composition: (config path, package, values); values None: a registered structured config.
Layer = tuple[str, str, Any]


def _registered() -> dict[str, dict[str, Any]]:
    """Config path (``controller/default``) -> the defaults of each structured config this project stores."""

    def walk(node: Mapping) -> Iterator:
        for value in node.values():
            yield from walk(value) if isinstance(value, Mapping) else [value]

    return {
        f"{stored.group}/{stored.name.removesuffix('.yaml')}": OmegaConf.to_container(stored.node)
        for stored in walk(ConfigStore.instance().repo)
        if stored.group is not None and not stored.group.startswith("hydra")
    }


def _same(a: Any, b: Any) -> bool:
    return isinstance(a, bool) == isinstance(b, bool) and a == b


def repeated_defaults(layers: list[Layer], registered: Mapping[str, Mapping[str, Any]]) -> set[str]:
    """``"<config path>: <key>"`` of each key a YAML layer sets to its structured config's default while the
    composition so far holds that default (layers in merge order)."""
    current: dict[str, tuple[Mapping[str, Any], dict[str, Any]]] = {}  # landing -> (defaults, values so far)
    repeats = set()

    def merge(path: str, key: str, written: Any, defaults: Any, now: dict[str, Any]) -> None:
        for name, value in written.items():
            if name not in defaults:
                continue
            if isinstance(value, Mapping) and isinstance(defaults[name], Mapping):
                merge(path, f"{key}.{name}", value, defaults[name], now.setdefault(name, {}))
                continue
            if _same(value, defaults[name]) and _same(now.get(name), defaults[name]):
                repeats.add(f"{path}: {key}.{name}")
            now[name] = value

    for path, package, values in layers:
        if values is None:
            current[package] = registered[path], copy.deepcopy(dict(registered[path]))
            continue
        for landing, (defaults, now) in current.items():
            if package and landing != package and not landing.startswith(package + "."):
                continue
            written = values
            for name in filter(None, landing.removeprefix(package).split(".")):
                written = written.get(name) if isinstance(written, Mapping) else None
            if isinstance(written, Mapping):
                merge(path, landing, written, defaults, now)
    return repeats


def _layers(repo, app: str, overrides: list[str], registered: Mapping[str, Any]) -> list[Layer]:
    """The layers of ``app`` with ``overrides``, in merge order (Hydra's defaults list)."""
    parsed = OverridesParser.create().parse_overrides(overrides)
    layers = []
    for entry in create_defaults_list(repo, app, parsed, prepend_hydra=False, skip_missing=False).defaults:
        path = entry.config_path
        if path is None or path.startswith("hydra/"):
            continue
        if path in registered:
            layers.append((path, entry.package, None))
        else:
            values = OmegaConf.to_container(OmegaConf.load(CONF / f"{path}.yaml"))
            values.pop("defaults", None)
            layers.append((path, entry.package, values))
    return layers


def _compositions(path: str) -> Iterator[tuple[str, list[str]]]:
    """The compositions (app, overrides) that may include config ``path``, to try in turn."""
    if "/" not in path:
        yield path, []
        return
    group, option = path.rsplit("/", 1)
    for app in APPS:
        yield app, [f"{group}={option}"]


def test_no_yaml_file_repeats_a_structured_configs_default():
    """Each file is checked in the first app that composes it; an experiment in every app that does (an
    experiment of evdepth-fly may set back what fly.yaml changed, which is a repeat in evdepth-train)."""
    registered = _registered()
    assert set(registered) >= {"dataset/sim/default", "bench/default", "controller/default", "pilot/default"}
    repeats: dict[str, set[str]] = {}
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        repo = CachingConfigRepository(GlobalHydra.instance().hydra.config_loader.repository)
        for path in CONFIG_PATHS:
            for app, overrides in _compositions(path):
                try:
                    layers = _layers(repo, app, overrides, registered)
                except HydraException:
                    continue  # the app has no such group
                own = {r for r in repeated_defaults(layers, registered) if r.startswith(f"{path}: ")}
                repeats[path] = repeats.get(path, own) & own
                if not path.startswith("experiment/"):
                    break
    assert set(repeats) == set(CONFIG_PATHS), f"never composed: {sorted(set(CONFIG_PATHS) - set(repeats))}"
    found = sorted(r for rs in repeats.values() for r in rs)
    assert not found, "defaults written again (the dataclass holds them; drop them):\n" + "\n".join(found)


@pytest.mark.parametrize(
    ("layers", "expected"),
    [
        ([("a", "", {"c": {"n": 8, "s": 3.0}})], {"a: c.n"}),  # n repeats the default
        ([("a", "c", {"n": 4}), ("b", "", {"c": {"n": 8}})], set()),  # b sets it back after a changed it
        ([("a", "c", {"n": 8, "s": 12})], {"a: c.n", "a: c.s"}),  # 12 == 12.0
        ([("a", "c", {"on": 1, "n": "${x.n}", "t": {"w": 1, "r": 5}})], {"a: c.t.w"}),  # 1 is not True
    ],
)
def test_a_repeated_default_is_found_and_a_change_or_reference_is_not(layers, expected):
    registered = {"c/default": {"n": 8, "s": 12.0, "on": True, "t": {"w": 1, "r": 10}}}
    assert repeated_defaults([("c/default", "c", None), *layers], registered) == expected
