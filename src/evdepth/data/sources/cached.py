"""Convert a real dataset once into the dataset cache and reuse it (``ensure_dataset`` for source kinds).

Layout as for the synthetic world: ``<cache_root>/<name>-<key>/{train,val,test}/seq_XXXX.h5`` plus
``manifest.json``; sequence ``i`` of a split is the ``i``-th recording of that split in the reader's order
(``dataset.sequences``). ``key`` = 12 hex digits of the SHA-256 of the canonical JSON of the dataset config
(without :data:`~evdepth.data.cache.READ_TIME_KEYS`), the format and evdepth versions, a digest of the
reader and converter code (the package :mod:`evdepth.data.sources` and :mod:`evdepth.geometry.distortion`)
and every recording's input files with their sizes and modification times, so a changed reader, config
or input file converts again. Reuse checks every file's recorded size; a missing or damaged file (or one
failing the index check) is converted again, the others are kept. Conversions run in ``spawn`` worker
processes, each of which asks the reader for its recording again (recordings hold open callables, which
do not pickle).
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import signal
from pathlib import Path

from tqdm import tqdm

import evdepth
from evdepth.atomic import atomic_path, remove_temp_files
from evdepth.data import cache
from evdepth.data.format import FORMAT_VERSION
from evdepth.data.processes import worker_context
from evdepth.data.sources import reader_module
from evdepth.data.sources.convert import DEFAULT_COUNT_REMAP, DEFAULT_GT_TIMING, convert_recording
from evdepth.data.sources.recording import Recording
from evdepth.errors import input_error

log = logging.getLogger(__name__)
#: Code whose changes must convert the data again: the readers and converter, and the rectification maps.
CODE_PACKAGE = "evdepth.data.sources"
CODE_MODULE_FILES = ("geometry/distortion.py",)


def code_digest() -> str:
    """16 hex digits of the sources of the readers, the converter and the distortion model."""
    digest = hashlib.sha256(cache.source_digest(CODE_PACKAGE).encode())
    package_root = Path(evdepth.__file__).parent
    for name in CODE_MODULE_FILES:
        digest.update(name.encode() + b"\0" + (package_root / name).read_bytes())
    return digest.hexdigest()[:16]


def _input_stats(rec: Recording) -> list[list]:
    stats = []
    for path in rec.input_files:
        try:
            st = os.stat(path)
        except OSError as e:
            raise input_error(
                path, "file", "a readable input file of the recording", f"unreadable ({e})"
            ) from e
        stats.append([str(path), st.st_size, st.st_mtime_ns])
    return stats


def converted_key(cfg: dict, recordings: list[tuple[str, Recording]]) -> str:
    """The cache key of a source dataset (module docstring)."""
    content = {k: v for k, v in cfg.items() if k not in cache.READ_TIME_KEYS}
    doc = {
        "dataset": content,
        "format_version": FORMAT_VERSION,
        "evdepth_version": evdepth.__version__,
        "reader_code": code_digest(),
        "inputs": [[split, rec.name, _input_stats(rec)] for split, rec in recordings],
    }
    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()[:12]


def split_bin_cap(cfg: dict, split: str) -> int | None:
    """The bin cap of ``split``'s conversions: ``bin_cap`` if ``split`` is one of ``bin_cap_splits`` (absent:
    every split), else None (uniform bins)."""
    splits = cfg.get("bin_cap_splits", list(cache.SPLITS))
    if not isinstance(splits, list | tuple) or not set(splits) <= set(cache.SPLITS):
        expected = f"a list of splits among {list(cache.SPLITS)}"
        raise input_error("dataset.bin_cap_splits", "bin_cap_splits", expected, repr(splits))
    return cfg["bin_cap"] if split in splits else None


def _convert(cfg: dict, split: str, rec: Recording, path: str) -> dict:
    """Convert ``rec`` of ``split`` into ``path``; its manifest summary."""
    report = convert_recording(
        rec,
        path,
        bin_duration=cfg["bin_duration"],
        bin_cap=split_bin_cap(cfg, split),
        gt_timing=cfg.get("gt_timing", DEFAULT_GT_TIMING),
        count_remap=cfg.get("count_remap", DEFAULT_COUNT_REMAP),
    )
    return {
        "recording": rec.name,
        "n_bins": report.bins,
        "n_events": report.events_written,
        "events_read": report.events_read,
        "events_outside": report.events_outside,
        "depth_frames": report.depth_frames,
        "seconds": report.seconds,
        "size": os.path.getsize(path),
    }


def _convert_one(cfg: dict, position: int, path: str) -> tuple[int, dict]:
    """Worker: convert recording ``position`` of the reader's list (asked for again: recordings hold
    callables, which do not pickle) into ``path``."""
    split, rec = reader_module(cfg["kind"]).recordings(cfg)[position]
    return position, _convert(cfg, split, rec, path)


def _convert_task(args: tuple) -> tuple[int, dict]:
    return _convert_one(*args)


def _worker_init() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def ensure_converted(
    cfg: dict, cache_root: str | os.PathLike | None, num_workers: int, progress: bool
) -> cache.CachedDataset:
    """The cached conversion of the validated source config ``cfg``, converting what is missing."""
    recordings = reader_module(cfg["kind"]).recordings(cfg)
    for split in cache.SPLITS:
        split_bin_cap(cfg, split)  # a bad bin_cap_splits fails before any conversion
    key = converted_key(cfg, recordings)
    root = Path(cache_root if cache_root is not None else cache.default_cache_root()).expanduser().resolve()
    root = root / f"{cfg['name']}-{key}"
    cache.remove_dead_writers(root)
    places: list[tuple[str, int]] = []  # (split, index within the split) of each recording
    counts = dict.fromkeys(cache.SPLITS, 0)
    for split, _ in recordings:
        places.append((split, counts[split]))
        counts[split] += 1
    manifest_path = root / cache.MANIFEST
    manifest = cache.read_manifest(manifest_path)
    listed = manifest.get("recordings", {}) if manifest and manifest.get("key") == key else {}
    entries: dict[int, dict] = {}
    todo = []
    for position, (split, index) in enumerate(places):
        path = cache.sequence_path(root, split, index)
        known = listed.get(str(position))
        found = cache.existing_entry(path, known)
        if found is None or known is None:
            todo.append((position, path))
        else:
            entries[position] = known
    if todo:
        cache.check_writable(root)
    bar = tqdm(total=len(todo), desc=f"converting {root.name}", unit="rec", disable=not progress or not todo)

    def record(result: tuple[int, dict]) -> None:
        position, summary = result
        split, index = places[position]
        entries[position] = {
            "file": str(cache.sequence_path(root, split, index).relative_to(root)),
            **summary,
        }
        log.info(
            "%s: %d of %d events written, %d rectify outside the image (counted, not in the file), %.1f s",
            summary["recording"],
            summary["n_events"],
            summary["events_read"],
            summary["events_outside"],
            summary["seconds"],
        )
        bar.update(1)

    try:
        if num_workers <= 1 or len(todo) <= 1:
            for position, path in todo:
                record((position, _convert(cfg, *recordings[position], str(path))))
        else:
            pool = worker_context("spawn").Pool(
                processes=min(num_workers, len(todo)), initializer=_worker_init
            )
            try:
                for result in pool.imap_unordered(_convert_task, [(cfg, i, str(p)) for i, p in todo]):
                    record(result)
                pool.close()
            except BaseException:
                # Kill the workers, then remove the temporary files of the conversions they were writing.
                workers = {p.pid for p in multiprocessing.active_children()}
                pool.terminate()
                pool.join()
                remove_temp_files(root, workers)
                raise
            finally:
                pool.join()
    finally:
        bar.close()
    splits = {s: [entries[i] for i, (split, _) in enumerate(places) if split == s] for s in cache.SPLITS}
    manifest = {
        "name": cfg["name"],
        "key": key,
        "format_version": FORMAT_VERSION,
        "evdepth_version": evdepth.__version__,
        "config": cfg,
        "recordings": {str(i): e for i, e in entries.items()},
        "splits": splits,
    }
    with atomic_path(manifest_path) as tmp:
        tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True))
    files = {s: [root / e["file"] for e in splits[s]] for s in cache.SPLITS}
    return cache.CachedDataset(root, key, files, manifest, generated=len(todo))
