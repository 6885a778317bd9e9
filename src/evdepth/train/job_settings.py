"""The training-only parts of a job built from its config: learning settings and dataset files.

The network and the CM backend come from :mod:`evdepth.components` (shared with evdepth-eval).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from evdepth.data.cache import ensure_dataset
from evdepth.errors import input_error
from evdepth.train.recurrent import LearningConfig


def learning_config(schedule_cfg: DictConfig, **overrides: object) -> LearningConfig:
    """:class:`LearningConfig` from a ``schedule`` config (``overrides`` replace its keys).

    The warp-out guard comes from the ``guard`` sub-config (``weight``, ``max_rotation``,
    ``max_translation``; absent: off, the paper's loss); ``variant``, ``fused_adam`` and ``geo_direction``
    default to ``self_supervised``, true and ``later_to_earlier`` where a config lacks them (e.g. the
    ``online`` section of ``fly``).
    """
    values = {k: schedule_cfg.get(k) for k in ("lr", "grad_clip", "geo_weight", "window", "base")}
    values["variant"] = schedule_cfg.get("variant", "self_supervised")
    values["fused_adam"] = schedule_cfg.get("fused_adam", True)
    values["geo_direction"] = schedule_cfg.get("geo_direction", "later_to_earlier")
    guard = schedule_cfg.get("guard") or {}
    values["guard_weight"] = guard.get("weight", 0.0)
    for key in ("rotation", "translation"):
        if guard.get(f"max_{key}") is not None:
            values[f"guard_{key}"] = guard.get(f"max_{key}")
    return LearningConfig(**(values | overrides))


def dataset_files(
    dataset_cfg: DictConfig | Mapping[str, Any],
    cache_root: str,
    split: str,
    count: int | None,
    source: str,
    generate_workers: int = 2,
) -> list[Path]:
    """The first ``count`` (None: all) files of ``split`` of a dataset (generated if not cached); the
    dataset config is a config section or plain containers."""
    if isinstance(dataset_cfg, DictConfig):
        dataset_cfg = OmegaConf.to_container(dataset_cfg, resolve=True)
    cached = ensure_dataset(
        dataset_cfg,
        cache_root,
        num_workers=generate_workers,
        progress=False,
    )
    files = list(cached.files.get(split, []))
    if not files:
        raise input_error(
            f"{source}.split", "split", f"a split with sequences in {cached.root}", f"'{split}' with none"
        )
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise input_error(f"{source}.sequences", "sequences", "null or an integer >= 1", repr(count))
        if count > len(files):
            raise input_error(
                f"{source}.sequences",
                "sequences",
                f"at most the {len(files)} sequences of split '{split}'",
                count,
            )
        files = files[:count]
    return files
