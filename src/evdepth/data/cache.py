"""The front door of the dataset store: check a dataset config, and return its dataset, produced once.

:func:`ensure_dataset` returns the cached dataset of a ``dataset`` config from the store
(:mod:`evdepth.data.store`: layout, keys, manifest, reuse), producing whatever is missing by the producer of
its ``kind``: the synthetic world's generator (:mod:`evdepth.data.generated`) or, for a kind of
:data:`~evdepth.data.sources.SOURCES` (mvsec, dsec, uzh_fpv, aedat4, prophesee, rosbag), the real-data
converter (:mod:`evdepth.data.converted`), once per recording.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

from evdepth.checks import check_int, check_positive
from evdepth.data.generated import GENERATORS, Generator, ensure_generated
from evdepth.data.sources import SOURCES, reader_module
from evdepth.data.store import SPLITS, CachedDataset, plain_config
from evdepth.errors import input_error

_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def _positive_int(cfg: Mapping, key: str, allow_zero: bool = False, prefix: str = "dataset.") -> int:
    return check_int(f"{prefix}{key}", key, cfg.get(key), low=0 if allow_zero else 1)


def _positive_float(cfg: Mapping, key: str) -> float:
    return check_positive(f"dataset.{key}", key, cfg.get(key))


def validate_dataset_config(cfg: Mapping) -> dict:
    """Check a dataset config (the ``dataset`` Hydra group) and return it as a plain dict.

    Required keys: ``kind`` (one of :data:`GENERATORS` or of the real-data
    :data:`~evdepth.data.sources.SOURCES`), ``name`` (folder-safe), ``height``, ``width`` (pixels; null for a
    source whose reader takes the size from the file),
    ``bin_duration`` (s, > 0), ``bin_cap`` (null or events >= 1), ``min_events_per_bin`` (>= 0); for
    generated kinds also ``sequence_duration`` (s, > 0), ``splits`` ({train, val, test} counts >= 0,
    total > 0) and ``seed`` (integer >= 0); a source kind's other keys are checked by its reader's
    ``validate``. Errors name the config key and the value found.
    """
    cfg = plain_config(cfg)
    if not isinstance(cfg, dict):
        raise input_error("dataset", "dataset", "a mapping of dataset settings", type(cfg).__name__)
    kind = cfg.get("kind")
    if kind not in GENERATORS and kind not in SOURCES:
        known = f"one of {sorted([*GENERATORS, *SOURCES])} (known dataset kinds)"
        raise input_error("dataset.kind", "kind", known, repr(kind))
    name = cfg.get("name")
    if not isinstance(name, str) or not _NAME_PATTERN.match(name):
        raise input_error("dataset.name", "name", "a folder-safe name (letters, digits, _ . -)", repr(name))
    for key in ("height", "width"):
        # A single-sensor source may take its size from the file (null); its reader checks the key.
        if not (kind in SOURCES and cfg.get(key) is None):
            _positive_int(cfg, key)
    _positive_float(cfg, "bin_duration")
    if cfg.get("bin_cap") is not None:
        _positive_int(cfg, "bin_cap")
    _positive_int(cfg, "min_events_per_bin", allow_zero=True)
    if kind in SOURCES:
        validate = getattr(reader_module(kind), "validate", None)
        if validate is not None:
            validate(cfg)
        return cfg
    _positive_float(cfg, "sequence_duration")
    _positive_int(cfg, "seed", allow_zero=True)
    splits = cfg.get("splits")
    if not isinstance(splits, dict) or set(splits) - set(SPLITS):
        expected = f"a mapping with keys among {list(SPLITS)}"
        raise input_error("dataset.splits", "splits", expected, repr(splits))
    for split in SPLITS:
        splits.setdefault(split, 0)
        _positive_int(splits, split, allow_zero=True, prefix="dataset.splits.")
    if sum(splits.values()) == 0:
        raise input_error("dataset.splits", "splits", "at least one sequence in some split", repr(splits))
    return cfg


def split_is_empty(cfg: Mapping, split: str) -> bool:
    """Whether the dataset config ``cfg`` declares no sequence for ``split`` (without reading any data).

    Generated kinds count ``splits[split]``; source kinds list their recordings per split in
    ``sequences[split]``, or name the one split of a single recording in ``split``.
    """
    cfg = plain_config(cfg)
    if isinstance(cfg.get("splits"), dict):
        return int(cfg["splits"].get(split, 0)) == 0
    if isinstance(cfg.get("sequences"), dict):
        return not cfg["sequences"].get(split)
    return cfg.get("split", "train") != split


def ensure_dataset(
    cfg: Mapping,
    cache_root: str | os.PathLike | None = None,
    num_workers: int = 2,
    generator: Generator | None = None,
    progress: bool = True,
) -> CachedDataset:
    """Return the cached dataset of ``cfg``, producing whatever is missing.

    Args:
        cfg: the dataset config (see :func:`validate_dataset_config`; OmegaConf or plain mappings).
        cache_root: folder holding the cached datasets (default
            :func:`~evdepth.data.store.default_cache_root`); relative paths are relative to the current
            directory.
        num_workers: producer processes (``<= 1``: produce in this process).
        generator: ``(cfg, seed) -> Sequence``, default ``GENERATORS[cfg["kind"]]`` (given: the config is
            generated by it, whatever its kind); must be picklable (a module-level function) when
            ``num_workers > 1``.
        progress: show a tqdm progress bar while producing.

    Returns:
        A :class:`~evdepth.data.store.CachedDataset` with the first ``splits[s]`` files of every split ``s``
        (a source kind: every recording of its splits).
    """
    cfg = validate_dataset_config(cfg)
    check_int("num_workers", "num_workers", num_workers, low=0)
    if cfg["kind"] in SOURCES and generator is None:
        from evdepth.data.converted import ensure_converted  # here: the readers need OpenCV

        return ensure_converted(cfg, cache_root, num_workers, progress)
    return ensure_generated(cfg, cache_root, num_workers, generator, progress)
