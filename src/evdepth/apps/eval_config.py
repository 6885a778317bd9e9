"""``evdepth-eval``'s settings from the training run of its checkpoint (docs/design.md §8).

A checkpoint of ``evdepth-train`` records its job's resolved config (``checkpoint["evdepth"]["config"]``;
its MLflow run holds the same as the ``config.yaml`` artifact). By default ``evdepth-eval`` evaluates what
that run's own held-out evaluation evaluated, the way it did: the eval keys of :data:`PROTOCOL_KEYS` take
the run's :func:`~evdepth.eval.protocol.run_protocol` (the function training reads them with), and ``model``,
``backend`` and ``loss`` (the loss window ``loss.window`` / ``loss.base`` the network learned with, its motion
model) the run's sections.

A key set on the command line keeps the user's value: a group choice (``dataset=mvsec``, ``backend=kernel``)
or a whole value (``max_bins=5``) replaces the run's, a key inside a section (``dataset.splits.test=2``,
``loss.base=2``) changes that key of the run's section. Where the command line names the data
(``dataset=<name>`` or ``data_path=``), the run's choice within its data (``split``, ``max_sequences``,
``max_bins``) is not taken.

A run recorded before the ``loss`` group (its loss settings in ``schedule`` and ``backend``) is read in the
current layout (:func:`upgrade_run_config`).

A checkpoint without a recorded config (a plain state dict) says nothing about its data: the command line
must name it (``dataset=<name>`` or ``data_path=<file or folder>``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, ListConfig, OmegaConf

from evdepth.errors import input_error
from evdepth.eval.disparity_metrics import ScaleGrid
from evdepth.eval.protocol import EvalSettings, HeldOutProtocol, run_protocol

#: Eval keys of the held-out protocol -> the :class:`~evdepth.eval.protocol.HeldOutProtocol` field.
PROTOCOL_KEYS = {
    "dataset": "dataset",
    "split": "split",
    "max_sequences": "sequences",
    "max_bins": "max_bins",
}
#: Sections taken from the run as they are: its network, its CM backend and its loss (window, base, motion).
RUN_SECTIONS = ("model", "backend", "loss")
#: The run's choice of data within its dataset, not taken when the command line names the data (a
#: ``dataset=`` group choice or ``data_path``).
DATA_CHOICE = ("split", "max_sequences", "max_bins")


@dataclass
class RunSettings:
    """The eval config to run and what of it came from the training run.

    ``taken``: eval key -> the run's value (a section as a short description); ``kept``: the keys the run
    would set that the command line set; ``source``: where the run's config was read (None: nowhere, the
    config as composed).
    """

    cfg: DictConfig
    taken: dict[str, Any] = field(default_factory=dict)
    kept: list[str] = field(default_factory=list)
    source: str | None = None


def command_line_keys(overrides: Sequence[str]) -> set[str]:
    """The config keys (groups and dotted keys) that the command-line ``overrides`` set, ``hydra.*`` left
    out."""
    parsed = OverridesParser.create().parse_overrides(list(overrides))
    return {o.key_or_group for o in parsed if o.key_or_group.split(".")[0] != "hydra"}


def eval_protocol(cfg: DictConfig) -> HeldOutProtocol:
    """The held-out protocol of the eval config ``cfg`` (its :data:`PROTOCOL_KEYS` and the loss window)."""
    values = OmegaConf.to_container(cfg, resolve=True)
    window = {"window": values["loss"]["window"], "base": values["loss"]["base"]}
    return HeldOutProtocol(**{name: values[key] for key, name in PROTOCOL_KEYS.items()}, **window)


def disparity_scales(cfg: DictConfig) -> tuple[str, ...]:
    """``disparity.scales``, plus ``approx`` whenever ``disparity.approx_ratio`` is set."""
    scales = tuple(str(s) for s in cfg.disparity.scales)
    if cfg.disparity.approx_ratio is not None and "approx" not in scales:
        scales += ("approx",)
    return scales


def city_scales(cfg: DictConfig) -> dict[str, float] | None:
    """``disparity.city_scales`` as {sequence-name prefix: factor} (None: no per-city row)."""
    scales = cfg.disparity.get("city_scales")
    return None if scales is None else {str(k): float(v) for k, v in scales.items()}


def eval_settings(cfg: DictConfig, protocol: HeldOutProtocol) -> EvalSettings:
    """How the eval config ``cfg`` scores: the settings of ``protocol`` (:func:`eval_protocol`) with its
    ``images``, ``cutoffs``, ``max_depth`` and ``disparity`` sections."""
    disparity = cfg.disparity
    return protocol.settings(
        image_every=cfg.images.every,
        max_image_windows=cfg.images.max_windows,
        cutoffs=tuple(float(c) for c in cfg.cutoffs),
        max_depth=cfg.max_depth,
        focal_baseline=disparity.focal_baseline,
        disparity_scales=disparity_scales(cfg),
        disparity_ratio=disparity.approx_ratio,
        best_grid=ScaleGrid(**disparity.best_grid),
        city_scales=city_scales(cfg),
    )


def run_values(train_cfg: Mapping[str, Any], schedule: str | None, source: str) -> dict[str, Any]:
    """The eval config values that the training run of ``train_cfg`` sets (eval key -> value), for a
    checkpoint of the schedule module ``schedule``; ``source`` names the config in errors."""
    train_cfg = upgrade_run_config(train_cfg)
    protocol = run_protocol(train_cfg, schedule, source)
    values = {key: getattr(protocol, name) for key, name in PROTOCOL_KEYS.items()}
    for key in RUN_SECTIONS:
        if not isinstance(train_cfg.get(key), Mapping):
            raise input_error(source, key, "the section in the training run's recorded config", "missing")
        values[key] = train_cfg[key]
    return values


#: The backend section's target (conf/backend/*.yaml), given to a run recorded before it had one.
BACKEND_TARGET = "evdepth.backends.get_backend"
#: Where a run recorded before the ``loss`` group kept each loss setting: ``loss`` key -> (section, key) of
#: its config (``schedule.window`` interpolated ``backend.window``, so both held the same value).
LEGACY_LOSS_KEYS = {
    "window": ("schedule", "window"),
    "base": ("schedule", "base"),
    "geo_weight": ("schedule", "geo_weight"),
    "geo_direction": ("schedule", "geo_direction"),
    "guard": ("schedule", "guard"),
    "motion": ("backend", "motion"),
}


def upgrade_run_config(train_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A training run's recorded config in the current layout: a run recorded before the ``loss`` group
    kept its loss settings in ``schedule`` (window, base, λ_geo, its direction, the guard) and ``backend``
    (motion, and a copy of window and base), and its backend section had no ``_target_``; they move to
    ``loss`` and the backend becomes ``{_target_, name}``, so its checkpoints evaluate as they did. A config
    in the current layout is returned as it is (a copy)."""
    cfg = copy.deepcopy(dict(train_cfg))
    backend = cfg.get("backend")
    if "loss" not in cfg and isinstance(cfg.get("schedule"), Mapping) and isinstance(backend, Mapping):
        loss = {}
        for key, (section, old) in LEGACY_LOSS_KEYS.items():
            value = cfg[section].get(old, backend.get(old) if section == "schedule" else None)
            if value is not None:
                loss[key] = value
        cfg["loss"] = loss
    if isinstance(backend, Mapping) and "_target_" not in backend:
        cfg["backend"] = {"_target_": BACKEND_TARGET, "name": backend.get("name")}
    return cfg


_ABSENT = object()


def _user_value(cfg: DictConfig, key: str) -> tuple[bool, Any]:
    """(present, plain value) of the dotted ``key`` in the composed ``cfg``."""
    node = OmegaConf.select(cfg, key, default=_ABSENT)
    if node is _ABSENT:
        return False, None
    if isinstance(node, DictConfig | ListConfig):
        return True, OmegaConf.to_container(node, resolve=True)
    return True, node


def _set_in(section: dict[str, Any], key: str, present: bool, value: Any) -> None:
    """Set (or, when not ``present``, remove) the dotted ``key`` in the nested dict ``section``."""
    *parents, leaf = key.split(".")
    for part in parents:
        section = section.setdefault(part, {})
    if present:
        section[leaf] = value
    else:
        section.pop(leaf, None)


def summary(key: str, value: Any) -> str:
    """A short description of the run's ``value`` of eval key ``key`` (a section by its name)."""
    if key == "dataset":
        size = f" {value['height']}x{value['width']}" if {"height", "width"} <= set(value) else ""
        return f"{value.get('name', value.get('kind'))}{size}"
    if key == "backend":
        return str(value.get("name"))
    if key == "loss":
        return f"window {value.get('window')}, base {value.get('base')}, {value.get('motion')} motion"
    if key == "model":
        return str(value.get("_target_", "?")).rsplit(".", 1)[-1]
    return "null" if value is None else str(value)


def with_run_settings(
    cfg: DictConfig,
    train_cfg: Mapping[str, Any],
    schedule: str | None,
    user_keys: set[str],
    source: str,
) -> RunSettings:
    """``cfg`` (the composed eval config) with the training run's values (module docstring) where the
    command line (``user_keys``, :func:`command_line_keys`) did not set them."""
    values = OmegaConf.to_container(cfg, resolve=True)
    settings = RunSettings(cfg, source=source)
    for key, value in run_values(train_cfg, schedule, source).items():
        if key in user_keys:
            settings.kept.append(key)
            continue
        if key in DATA_CHOICE and names_data(cfg, user_keys):
            continue
        if isinstance(value, Mapping):
            section = copy.deepcopy(dict(value))
            inner = sorted(k for k in user_keys if k.startswith(f"{key}."))
            for dotted in inner:
                _set_in(section, dotted[len(key) + 1 :], *_user_value(cfg, dotted))
            settings.kept += inner
            values[key] = section
        else:
            values[key] = value
        settings.taken[key] = summary(key, value)
    settings.cfg = OmegaConf.create(values)
    OmegaConf.set_struct(settings.cfg, True)
    return settings


def names_data(cfg: DictConfig, user_keys: set[str]) -> bool:
    """Whether the command line names the data: a ``dataset=`` group choice or ``data_path``."""
    return "dataset" in user_keys or cfg.data_path is not None


def require_named_data(cfg: DictConfig, user_keys: set[str], ckpt: str) -> None:
    """A clear error unless the command line names the data of a checkpoint that records no config."""
    if not names_data(cfg, user_keys):
        raise input_error(
            ckpt,
            "evdepth.config",
            "a checkpoint of evdepth-train (it records its run's dataset) or the data named on the command "
            "line: dataset=<name> or data_path=<file or folder>",
            "no recorded training config (a plain state dict)",
        )


def describe(taken: Mapping[str, str], kept: Sequence[str], source: str | None) -> str | None:
    """One line: which settings came from the run (and which the command line set); None if none did."""
    if source is None:
        return None
    line = f"from the training run ({source}): " + (
        ", ".join(f"{k}={v}" for k, v in taken.items()) or "nothing"
    )
    return line + (f"; set on the command line: {', '.join(kept)}" if kept else "")
