"""The dataset store: where cached datasets live, their keys, their manifest, and what of them is reused.

Layout: ``<cache_root>/<name>-<key>/{train,val,test}/seq_XXXX.h5`` (the format of
:mod:`evdepth.data.format`) plus ``<name>-<key>/manifest.json``, written atomically after every sequence
exists. ``key`` (:func:`store_key`) is the first 12 hex digits of the SHA-256 of the canonical JSON (sorted
keys, no whitespace) of ``{"dataset": <config>, "format_version": ..., "evdepth_version": ..., ...}``: the
resolved dataset config *except* the keys that only say how much of the dataset is used or how it is read
(:data:`READ_TIME_KEYS`), plus what its producer adds (the digest of the code that produces it, the input
files of a recording).

Two producers fill the store, beside each other: the synthetic world's generator
(:mod:`evdepth.data.generated`) and the real-data converters (:mod:`evdepth.data.converted`);
:func:`evdepth.data.cache.ensure_dataset` picks the one of a config's ``kind``. Both write every sequence file
atomically (a file that exists is complete), reuse a file only if it has the size the manifest records
(else its size and the index check of :class:`~evdepth.data.format.SequenceFile`, :func:`existing_entry`),
probe the folder for writing before any work (:func:`check_writable`), remove the temporary files of writers
killed earlier (:func:`remove_dead_writers`), and run their workers through :func:`run_workers`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import multiprocessing
import os
import signal
import tempfile
import threading
from collections import abc
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import evdepth
from evdepth.atomic import atomic_path, remove_dead_writers_temp_files, remove_temp_files
from evdepth.data.format import FORMAT_VERSION, SequenceFile
from evdepth.data.processes import worker_context
from evdepth.errors import EvdepthInputError, input_error

log = logging.getLogger(__name__)

SPLITS = ("train", "val", "test")
#: Dataset keys that say how much of a dataset is used or how it is read, not what it holds: not in its key.
READ_TIME_KEYS = ("splits", "min_events_per_bin")
MANIFEST = "manifest.json"
#: The files of a producer's package whose edits change what it produces.
SOURCE_PATTERNS = ("*.py", "*.cpp", "*.h")


def plain_config(cfg: object) -> object:
    """A plain, JSON-ready copy of a (possibly OmegaConf) config: Mappings -> dict, sequences -> list."""
    if isinstance(cfg, Mapping):
        return {str(k): plain_config(v) for k, v in cfg.items()}
    if isinstance(cfg, abc.Sequence) and not isinstance(cfg, str | bytes):  # list, tuple, ListConfig
        return [plain_config(v) for v in cfg]
    if isinstance(cfg, np.generic):
        return cfg.item()
    return cfg


def source_digest(package: str) -> str:
    """SHA-256 (16 hex digits) of the sources of ``package`` (Python, and the C++ of a compiled part such as
    the synthetic world's renderer): changes with any edit of its code."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise input_error(
            "dataset.kind", "generator", f"an importable generator package '{package}'", "no such package"
        )
    root = Path(next(iter(spec.submodule_search_locations)))
    digest = hashlib.sha256()
    for path in sorted(p for pattern in SOURCE_PATTERNS for p in root.rglob(pattern)):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def store_key(cfg: Mapping, **producer: Any) -> str:
    """12 hex digits identifying a dataset's content (module docstring): the plain config ``cfg`` without
    :data:`READ_TIME_KEYS`, the format and evdepth versions and the ``producer``'s entries."""
    content = {k: v for k, v in plain_config(cfg).items() if k not in READ_TIME_KEYS}
    doc = {
        "dataset": content,
        "format_version": FORMAT_VERSION,
        "evdepth_version": evdepth.__version__,
        **producer,
    }
    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def default_cache_root() -> Path:
    """``$EVDEPTH_DATA_DIR`` or ``data_cache`` relative to the current directory."""
    return Path(os.environ.get("EVDEPTH_DATA_DIR", "data_cache"))


def dataset_root(cache_root: str | os.PathLike | None, name: str, key: str) -> Path:
    """The absolute folder ``<cache_root>/<name>-<key>`` (``cache_root`` None: :func:`default_cache_root`)."""
    root = Path(cache_root if cache_root is not None else default_cache_root()).expanduser().resolve()
    return root / f"{name}-{key}"


def sequence_path(dataset_dir: Path, split: str, index: int) -> Path:
    """The file of sequence ``index`` of ``split`` in the dataset folder ``dataset_dir``."""
    return dataset_dir / split / f"seq_{index:04d}.h5"


@dataclass
class CachedDataset:
    """A dataset in the store: ``files[split]`` lists the sequence files of each split, in order."""

    root: Path
    key: str
    files: dict[str, list[Path]]
    manifest: dict
    generated: int  # sequences produced by the call that returned this (0 = fully reused)


def size_matches(path: Path, size: object) -> bool:
    """Whether ``path`` is a file of ``size`` bytes (the manifest's record of it)."""
    try:
        return path.stat().st_size == size
    except OSError:
        return False


def existing_entry(path: Path, listed: Mapping | None) -> dict | None:
    """Summary of an already written sequence file, or None if it must be produced again: missing, not the
    size the manifest entry ``listed`` records (if any), or failing the index check."""
    if not path.is_file() or (
        listed is not None and "size" in listed and not size_matches(path, listed["size"])
    ):
        return None
    try:
        with SequenceFile(path, check="index") as f:
            return {"n_bins": f.n_bins, "n_events": f.n_events, "size": path.stat().st_size}
    except EvdepthInputError:
        return None


def remove_dead_writers(root: Path) -> int:
    """Remove the temporary files that writers killed earlier (SIGKILL, a crash) left in the dataset folder
    ``root`` (:func:`~evdepth.atomic.remove_dead_writers_temp_files`), with a warning naming the folder, how
    many and how large; returns how many. Files of writers still running are kept."""
    if not root.is_dir():
        return 0
    removed = remove_dead_writers_temp_files(root)
    if removed:
        log.warning(
            "%s: removed %d temporary file(s) of killed writers (%.1f MB), e.g. %s",
            root,
            len(removed),
            sum(size for _, size in removed) / 1e6,
            removed[0][0].relative_to(root),
        )
    return len(removed)


def check_writable(root: Path) -> None:
    """A clear error naming ``cache_root`` if the dataset folder ``root`` cannot be created and written."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=root):
            pass
    except OSError as e:
        raise input_error(
            "cache_root", "cache_root", "a folder the dataset can be written to", f"{root}: {e}"
        ) from e


def read_manifest(path: Path) -> dict | None:
    """The JSON manifest at ``path``, or None if it is missing or unreadable (then it is rebuilt)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_manifest(
    root: Path, cfg: dict, key: str, splits: Mapping[str, list[dict]], **producer: Any
) -> dict:
    """Write the manifest of the dataset folder ``root`` atomically and return it: name, key, versions,
    the config, the entries of every split (``{"file": <relative path>, "size": <bytes>, ...}``, in order)
    and the ``producer``'s own entries (a converted dataset's ``recordings``)."""
    manifest = {
        "name": cfg["name"],
        "key": key,
        "format_version": FORMAT_VERSION,
        "evdepth_version": evdepth.__version__,
        "config": cfg,
        **producer,
        "splits": {s: list(splits.get(s, [])) for s in SPLITS},
    }
    with atomic_path(root / MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    return manifest


def manifest_files(root: Path, manifest: Mapping, counts: Mapping[str, int] | None = None) -> dict:
    """``{split: [file, ...]}`` of ``manifest``'s entries (the first ``counts[split]`` of each; None: all)."""
    listed = manifest.get("splits", {})
    if counts is None:
        return {s: [root / e["file"] for e in listed.get(s, [])] for s in SPLITS}
    return {s: [root / e["file"] for e in listed.get(s, [])[:n]] for s, n in counts.items()}


def load_dataset(root: str | os.PathLike) -> CachedDataset:
    """Open a cached dataset folder (``<cache_root>/<name>-<key>``) through its manifest."""
    root = Path(root)
    manifest = read_manifest(root / MANIFEST)
    if manifest is None:
        raise input_error(
            str(root / MANIFEST),
            "manifest",
            "a readable JSON manifest of a generated dataset",
            "missing or invalid",
        )
    return CachedDataset(root, manifest.get("key", ""), manifest_files(root, manifest), manifest, generated=0)


def _worker_init() -> None:
    """A producer's worker: Ctrl-C is the parent's to handle (it stops the workers itself)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_workers(
    task: Callable[[tuple], Any],
    tasks: list[tuple],
    num_workers: int,
    root: Path,
    record: Callable[[Any], None],
) -> None:
    """``record(task(args))`` for every ``args`` of ``tasks``, in ``min(num_workers, len(tasks))`` spawned
    worker processes (in the order they finish); ``task`` must be a picklable module-level function.

    On an error or Ctrl-C every worker is killed at once and the temporary files of the sequences they were
    writing in ``root`` are removed (the finished ones stay, atomic, for the next call); a second Ctrl-C does
    not interrupt that clean-up. The error is raised again.
    """
    # spawn: the parent may hold threads (tqdm, torch), which fork would copy in an undefined state.
    pool = worker_context("spawn").Pool(processes=min(num_workers, len(tasks)), initializer=_worker_init)
    try:
        for result in pool.imap_unordered(task, tasks):
            record(result)
        pool.close()
    except BaseException:
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            workers = {p.pid for p in multiprocessing.active_children()}
            pool.terminate()
            pool.join()
            remove_temp_files(root, workers)
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        raise
    pool.join()
