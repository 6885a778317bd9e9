"""The producer of converted datasets (the real-data sources), for the dataset store (data/store.py).

A real dataset is converted once into the store and reused: sequence ``i`` of a split is the ``i``-th
recording of that split in the reader's order (``dataset.sequences``). Its key
(:func:`~evdepth.data.store.store_key`) adds to the config a digest of the reader and converter code (the
package :mod:`evdepth.data.sources` and :mod:`evdepth.geometry.distortion`) and every recording's input files
with their sizes and modification times, so a changed reader, config or input file converts again. Reuse
checks every file's recorded size; a missing or damaged file (or one failing the index check) is converted
again, the others are kept. Conversions run in ``spawn`` worker processes
(:func:`~evdepth.data.store.run_workers`), each of which asks the reader for its recording again
(recordings hold open callables, which do not pickle).
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path

from tqdm import tqdm

import evdepth
from evdepth.data.sources import reader_module
from evdepth.data.sources.convert import DEFAULT_COUNT_REMAP, DEFAULT_GT_TIMING, convert_recording
from evdepth.data.sources.recording import Recording
from evdepth.data.store import (
    MANIFEST,
    SPLITS,
    CachedDataset,
    check_writable,
    dataset_root,
    existing_entry,
    manifest_files,
    read_manifest,
    remove_dead_writers,
    run_workers,
    sequence_path,
    source_digest,
    store_key,
    write_manifest,
)
from evdepth.errors import input_error

log = logging.getLogger(__name__)
#: Code whose changes must convert the data again: the readers and converter, and the rectification maps.
CODE_PACKAGE = "evdepth.data.sources"
CODE_MODULE_FILES = ("geometry/distortion.py",)


def code_digest() -> str:
    """16 hex digits of the sources of the readers, the converter and the distortion model."""
    digest = hashlib.sha256(source_digest(CODE_PACKAGE).encode())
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
    """The store key of a source dataset (module docstring)."""
    inputs = [[split, rec.name, _input_stats(rec)] for split, rec in recordings]
    return store_key(cfg, reader_code=code_digest(), inputs=inputs)


def split_bin_cap(cfg: dict, split: str) -> int | None:
    """The bin cap of ``split``'s conversions: ``bin_cap`` if ``split`` is one of ``bin_cap_splits`` (absent:
    every split), else None (uniform bins)."""
    splits = cfg.get("bin_cap_splits", list(SPLITS))
    if not isinstance(splits, list | tuple) or not set(splits) <= set(SPLITS):
        expected = f"a list of splits among {list(SPLITS)}"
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


def ensure_converted(
    cfg: dict, cache_root: str | os.PathLike | None, num_workers: int, progress: bool
) -> CachedDataset:
    """The converted dataset of the validated source config ``cfg`` in the store, converting what is
    missing."""
    recordings = reader_module(cfg["kind"]).recordings(cfg)
    for split in SPLITS:
        split_bin_cap(cfg, split)  # a bad bin_cap_splits fails before any conversion
    key = converted_key(cfg, recordings)
    root = dataset_root(cache_root, cfg["name"], key)
    remove_dead_writers(root)
    places: list[tuple[str, int]] = []  # (split, index within the split) of each recording
    counts = dict.fromkeys(SPLITS, 0)
    for split, _ in recordings:
        places.append((split, counts[split]))
        counts[split] += 1
    manifest = read_manifest(root / MANIFEST)
    listed = manifest.get("recordings", {}) if manifest and manifest.get("key") == key else {}
    entries: dict[int, dict] = {}
    todo = []
    for position, (split, index) in enumerate(places):
        path = sequence_path(root, split, index)
        known = listed.get(str(position))
        found = existing_entry(path, known)
        if found is None or known is None:
            todo.append((position, path))
        else:
            entries[position] = known
    if todo:
        check_writable(root)
    bar = tqdm(total=len(todo), desc=f"converting {root.name}", unit="rec", disable=not progress or not todo)

    def record(result: tuple[int, dict]) -> None:
        position, summary = result
        split, index = places[position]
        entries[position] = {"file": str(sequence_path(root, split, index).relative_to(root)), **summary}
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
            run_workers(_convert_task, [(cfg, i, str(p)) for i, p in todo], num_workers, root, record)
    finally:
        bar.close()
    splits = {s: [entries[i] for i, (split, _) in enumerate(places) if split == s] for s in SPLITS}
    recorded = {str(i): e for i, e in entries.items()}
    manifest = write_manifest(root, cfg, key, splits, recordings=recorded)
    return CachedDataset(root, key, manifest_files(root, manifest), manifest, generated=len(todo))
