"""Generate a dataset once, cache it on disk keyed by its config, and reuse (or resume) it later.

Layout: ``<cache_root>/<name>-<key>/{train,val,test}/seq_XXXX.h5`` (the format of
:mod:`evdepth.data.format`) plus ``<name>-<key>/manifest.json``, written atomically after every
sequence exists. ``key`` is the first 12 hex digits of the SHA-256 of the canonical JSON (sorted
keys, no whitespace) of ``{"dataset": <config>, "format_version": ..., "evdepth_version": ...}``.

What the key covers: the resolved dataset config *except* the keys that only say how much of the
dataset is used or how it is read (``READ_TIME_KEYS``: the split sizes and the empty-bin threshold),
plus a digest of the generator's source code (``GENERATOR_PACKAGES``: ``evdepth.sim`` for the
synthetic world), so that a changed simulator regenerates instead of reusing stale sequences.
Sequence ``i`` of split ``s`` depends only on the hashed config and its seed, which is derived from
(dataset seed, split, index) with :class:`numpy.random.SeedSequence` and not from the split sizes, so
asking for more sequences later generates only the missing ones, and asking for fewer reuses a prefix.

Resuming: every sequence file is written atomically, so a file that exists is complete; an
interrupted generation keeps the finished sequences and a later call generates only the rest.

Integrity on reuse: the manifest records every file's size in bytes; a cached dataset is reused as is only
if every requested file has its recorded size (one ``stat`` per file). Otherwise each file is checked —
its size, then the index check of :class:`~evdepth.data.format.SequenceFile` — and every file that fails
(truncated, overwritten, unreadable) is generated again. Before generating, the dataset folder is created
and probed for writing, so an unusable ``cache_root`` is one clear error before any worker starts.
When generation stops on an error or Ctrl-C, the worker processes are killed and the temporary files
of the sequences they were writing removed; temporary files of a process killed otherwise
(``.seq_XXXX.h5.<pid>.<id>.tmp``, e.g. by SIGKILL) are never read and never mistaken for sequences, and the
next run on the dataset removes those whose process no longer exists, with a warning naming the folder
(:func:`remove_dead_writers`).

Generators: ``GENERATORS[kind](cfg, seed) -> Sequence`` (picklable module-level functions; they run
in worker processes). ``ensure_dataset(..., generator=...)`` injects another one (tests, converters).

Real data: a ``kind`` of :data:`~evdepth.data.sources.SOURCES` (mvsec, dsec, uzh_fpv, aedat4, prophesee,
rosbag) is converted instead of generated, once per recording, by :mod:`evdepth.data.sources.cached` (its key
covers the reader code and the input files' sizes and times), into the same layout.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import multiprocessing
import os
import re
import signal
import tempfile
import threading
from collections import abc
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

import evdepth
from evdepth.atomic import atomic_path, remove_dead_writers_temp_files, remove_temp_files
from evdepth.checks import check_int, check_positive
from evdepth.data.format import FORMAT_VERSION, SequenceFile, write_sequence
from evdepth.data.processes import worker_context
from evdepth.data.sources import SOURCES, reader_module
from evdepth.errors import EvdepthInputError, input_error
from evdepth.events.sequence import Sequence

log = logging.getLogger(__name__)

SPLITS = ("train", "val", "test")
# Each split's component of a sequence's SeedSequence spawn key (stable: changing it changes data).
_SPLIT_CODES = {"train": 0, "val": 1, "test": 2}
READ_TIME_KEYS = ("splits", "min_events_per_bin")
MANIFEST = "manifest.json"
_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

Generator = Callable[[dict, int], Sequence]


def generate_synthetic(cfg: dict, seed: int) -> Sequence:
    """One sequence of the embedded synthetic world (:mod:`evdepth.sim`) for a ``kind: synthetic`` config."""
    from evdepth.sim.config import SimConfig
    from evdepth.sim.world import simulate_sequence

    sim_cfg = SimConfig.from_mapping(cfg.get("sim") or {}, source="dataset.sim")
    return simulate_sequence(
        sim_cfg,
        height=cfg["height"],
        width=cfg["width"],
        duration=cfg["sequence_duration"],
        bin_duration=cfg["bin_duration"],
        bin_cap=cfg["bin_cap"],
        seed=seed,
    )


GENERATORS: dict[str, Generator] = {"synthetic": generate_synthetic}
# The package whose source code each kind's generator runs: part of the cache key, so editing the
# simulator never serves sequences the old code generated.
GENERATOR_PACKAGES: dict[str, str] = {"synthetic": "evdepth.sim"}


def plain_config(cfg: object) -> object:
    """A plain, JSON-ready copy of a (possibly OmegaConf) config: Mappings -> dict, sequences -> list."""
    if isinstance(cfg, Mapping):
        return {str(k): plain_config(v) for k, v in cfg.items()}
    if isinstance(cfg, abc.Sequence) and not isinstance(cfg, str | bytes):  # list, tuple, ListConfig
        return [plain_config(v) for v in cfg]
    if isinstance(cfg, np.generic):
        return cfg.item()
    return cfg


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


#: The files of a generator package whose edits change what it generates.
SOURCE_PATTERNS = ("*.py", "*.cpp", "*.h")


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


def dataset_key(cfg: Mapping) -> str:
    """12 hex digits identifying the generated content of a validated dataset config (module docstring)."""
    content = {k: v for k, v in plain_config(cfg).items() if k not in READ_TIME_KEYS}
    doc = {"dataset": content, "format_version": FORMAT_VERSION, "evdepth_version": evdepth.__version__}
    package = GENERATOR_PACKAGES.get(content.get("kind"))
    if package is not None:
        doc["generator_code"] = source_digest(package)
    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def sequence_seed(dataset_seed: int, split: str, index: int) -> int:
    """Seed of sequence ``index`` of ``split``: 63 bits of SeedSequence(dataset_seed, (split, index))."""
    ss = np.random.SeedSequence(entropy=int(dataset_seed), spawn_key=(_SPLIT_CODES[split], int(index)))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def sequence_path(dataset_dir: Path, split: str, index: int) -> Path:
    return dataset_dir / split / f"seq_{index:04d}.h5"


@dataclass
class CachedDataset:
    """A generated dataset on disk: ``files[split]`` lists the sequence files of each split, in order."""

    root: Path
    key: str
    files: dict[str, list[Path]]
    manifest: dict
    generated: int  # sequences generated by the call that returned this (0 = fully reused)


def default_cache_root() -> Path:
    """``$EVDEPTH_DATA_DIR`` or ``data_cache`` relative to the current directory."""
    return Path(os.environ.get("EVDEPTH_DATA_DIR", "data_cache"))


def _generate_one(
    generator: Generator, cfg: dict, split: str, index: int, seed: int, path: str, key: str
) -> tuple[str, int, dict]:
    """Worker: generate one sequence, stamp its provenance, write it atomically; return its summary."""
    seq = generator(cfg, seed)
    if not isinstance(seq, Sequence):
        raise input_error(f"dataset.kind={cfg['kind']}", "generator", "a Sequence", type(seq).__name__)
    seq.attrs = {
        **seq.attrs,
        "dataset": {
            "name": cfg["name"],
            "key": key,
            "kind": cfg["kind"],
            "split": split,
            "index": index,
            "seed": seed,
            "evdepth_version": evdepth.__version__,
        },
    }
    write_sequence(path, seq)
    return split, index, {"n_bins": seq.n_bins, "n_events": len(seq.events), "size": os.path.getsize(path)}


def _size_matches(path: Path, size: object) -> bool:
    """Whether ``path`` is a file of ``size`` bytes (the manifest's record of it)."""
    try:
        return path.stat().st_size == size
    except OSError:
        return False


def existing_entry(path: Path, listed: Mapping | None) -> dict | None:
    """Summary of an already written sequence file, or None if it must be (re)generated: missing, not the
    size the manifest entry ``listed`` records (if any), or failing the index check."""
    if not path.is_file() or (
        listed is not None and "size" in listed and not _size_matches(path, listed["size"])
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


def _manifest_covers(manifest: dict | None, key: str, splits: Mapping[str, int], root: Path) -> bool:
    if not manifest or manifest.get("key") != key or manifest.get("format_version") != FORMAT_VERSION:
        return False
    for split, n in splits.items():
        entries = manifest.get("splits", {}).get(split, [])
        if len(entries) < n or not all(_size_matches(root / e["file"], e.get("size")) for e in entries[:n]):
            return False
    return True


def ensure_dataset(
    cfg: Mapping,
    cache_root: str | os.PathLike | None = None,
    num_workers: int = 2,
    generator: Generator | None = None,
    progress: bool = True,
) -> CachedDataset:
    """Return the cached dataset of ``cfg``, generating whatever is missing.

    Args:
        cfg: the dataset config (see :func:`validate_dataset_config`; OmegaConf or plain mappings).
        cache_root: folder holding the cached datasets (default :func:`default_cache_root`);
            relative paths are relative to the current directory.
        num_workers: generator processes (``<= 1``: generate in this process).
        generator: ``(cfg, seed) -> Sequence``, default ``GENERATORS[cfg["kind"]]``; must be picklable
            (a module-level function) when ``num_workers > 1``.
        progress: show a tqdm progress bar while generating.

    Returns:
        A :class:`CachedDataset` with the first ``splits[s]`` files of every split ``s``.
    """
    cfg = validate_dataset_config(cfg)
    check_int("num_workers", "num_workers", num_workers, low=0)
    if cfg["kind"] in SOURCES and generator is None:
        from evdepth.data.sources.cached import ensure_converted

        return ensure_converted(cfg, cache_root, num_workers, progress)
    generator = generator or GENERATORS[cfg["kind"]]
    key = dataset_key(cfg)
    root = Path(cache_root if cache_root is not None else default_cache_root()).expanduser().resolve()
    root = root / f"{cfg['name']}-{key}"
    remove_dead_writers(root)
    splits = cfg["splits"]
    manifest_path = root / MANIFEST
    manifest = read_manifest(manifest_path)

    if _manifest_covers(manifest, key, splits, root):
        files = {s: [root / e["file"] for e in manifest["splits"].get(s, [])[:n]] for s, n in splits.items()}
        return CachedDataset(root, key, files, manifest, generated=0)

    # Entries already known (manifest of an earlier, possibly larger request, or files on disk).
    listed = manifest.get("splits", {}) if manifest and manifest.get("key") == key else {}
    entries: dict[str, dict[int, dict]] = {s: {} for s in SPLITS}
    todo: list[tuple[str, int, int, Path]] = []
    for split in SPLITS:
        known = listed.get(split, [])
        for index in range(splits[split]):
            path = sequence_path(root, split, index)
            seed = sequence_seed(cfg["seed"], split, index)
            found = existing_entry(path, known[index] if index < len(known) else None)
            if found is None:
                todo.append((split, index, seed, path))
            else:
                entries[split][index] = {"file": str(path.relative_to(root)), "seed": seed, **found}
    for split, known in listed.items():  # keep sequences beyond the requested counts listed
        for index, e in enumerate(known):
            if index >= splits.get(split, 0) and _size_matches(root / e["file"], e.get("size")):
                entries[split].setdefault(index, e)
    if todo:
        check_writable(root)

    bar = tqdm(total=len(todo), desc=f"generating {root.name}", unit="seq", disable=not progress or not todo)

    def record(result: tuple[str, int, dict]) -> None:
        split, index, summary = result
        path = sequence_path(root, split, index)
        entries[split][index] = {
            "file": str(path.relative_to(root)),
            "seed": sequence_seed(cfg["seed"], split, index),
            **summary,
        }
        bar.update(1)

    try:
        if num_workers <= 1 or len(todo) <= 1:
            for split, index, seed, path in todo:
                record(_generate_one(generator, cfg, split, index, seed, str(path), key))
        else:
            _run_pool(generator, cfg, key, todo, num_workers, root, record)
    finally:
        bar.close()

    manifest = {
        "name": cfg["name"],
        "key": key,
        "format_version": FORMAT_VERSION,
        "evdepth_version": evdepth.__version__,
        "config": cfg,
        "splits": {
            s: [entries[s][i] for i in sorted(entries[s]) if _contiguous(entries[s], i)] for s in SPLITS
        },
    }
    with atomic_path(manifest_path) as tmp:
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    files = {s: [root / e["file"] for e in manifest["splits"][s][:n]] for s, n in splits.items()}
    return CachedDataset(root, key, files, manifest, generated=len(todo))


def _contiguous(entries: dict[int, dict], index: int) -> bool:
    """Whether sequences 0..index all exist (a manifest lists a prefix of each split)."""
    return all(i in entries for i in range(index + 1))


def _worker_init() -> None:
    """Generator worker: Ctrl-C is the parent's to handle (it stops the workers itself)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _generate_task(args: tuple) -> tuple[str, int, dict]:
    return _generate_one(*args)


def _run_pool(
    generator: Generator,
    cfg: dict,
    key: str,
    todo: list,
    num_workers: int,
    root: Path,
    record: Callable[[tuple[str, int, dict]], None],
) -> None:
    # spawn: the parent may hold threads (tqdm, torch), which fork would copy in an undefined state.
    ctx = worker_context("spawn")
    pool = ctx.Pool(processes=min(num_workers, len(todo)), initializer=_worker_init)
    try:
        tasks = [(generator, cfg, s, i, seed, str(p), key) for s, i, seed, p in todo]
        for result in pool.imap_unordered(_generate_task, tasks):
            record(result)
        pool.close()
    except BaseException:
        # An error or Ctrl-C: kill every worker now (SIGTERM), then remove the temporary files of the
        # sequences they were writing. Finished sequences stay (atomic files) for the next call.
        # A second Ctrl-C must not interrupt this clean-up half-way.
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
    files = {s: [root / e["file"] for e in manifest.get("splits", {}).get(s, [])] for s in SPLITS}
    return CachedDataset(root, manifest.get("key", ""), files, manifest, generated=0)
