"""The producer of generated datasets (the synthetic world) in the dataset store (:mod:`evdepth.data.store`).

Generators: ``GENERATORS[kind](cfg, seed) -> Sequence`` (picklable module-level functions; they run in
worker processes); :func:`ensure_generated` takes another one for tests. The key (:func:`dataset_key`)
covers the config and a digest of the generator's source code (``GENERATOR_PACKAGES``: ``evdepth.sim`` for
the synthetic world), so that a changed simulator regenerates instead of reusing stale sequences.
Sequence ``i`` of split ``s`` depends only on the hashed config and its seed, which is derived from
(dataset seed, split, index) with :class:`numpy.random.SeedSequence` and not from the split sizes, so asking
for more sequences later generates only the missing ones, and asking for fewer reuses a prefix.

Resuming: every sequence file is written atomically, so an interrupted generation keeps the finished
sequences and a later call generates only the rest. When generation stops on an error or Ctrl-C, the worker
processes are killed and the temporary files of the sequences they were writing removed
(:func:`~evdepth.data.store.run_workers`); those of a process killed otherwise (SIGKILL) are removed by the
next run on the dataset (:func:`~evdepth.data.store.remove_dead_writers`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
from tqdm import tqdm

import evdepth
from evdepth.data.format import FORMAT_VERSION, write_sequence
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
    size_matches,
    source_digest,
    store_key,
    write_manifest,
)
from evdepth.errors import input_error
from evdepth.events.sequence import Sequence

# Each split's component of a sequence's SeedSequence spawn key (stable: changing it changes data).
_SPLIT_CODES = {"train": 0, "val": 1, "test": 2}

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


def dataset_key(cfg: Mapping) -> str:
    """12 hex digits identifying the generated content of a validated dataset config (module docstring)."""
    package = GENERATOR_PACKAGES.get(cfg.get("kind"))
    return store_key(cfg, **({} if package is None else {"generator_code": source_digest(package)}))


def sequence_seed(dataset_seed: int, split: str, index: int) -> int:
    """Seed of sequence ``index`` of ``split``: 63 bits of SeedSequence(dataset_seed, (split, index))."""
    ss = np.random.SeedSequence(entropy=int(dataset_seed), spawn_key=(_SPLIT_CODES[split], int(index)))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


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


def _generate_task(args: tuple) -> tuple[str, int, dict]:
    return _generate_one(*args)


def _manifest_covers(manifest: dict | None, key: str, splits: Mapping[str, int], root: Path) -> bool:
    if not manifest or manifest.get("key") != key or manifest.get("format_version") != FORMAT_VERSION:
        return False
    for split, n in splits.items():
        entries = manifest.get("splits", {}).get(split, [])
        if len(entries) < n or not all(size_matches(root / e["file"], e.get("size")) for e in entries[:n]):
            return False
    return True


def _contiguous(entries: dict[int, dict], index: int) -> bool:
    """Whether sequences 0..index all exist (a manifest lists a prefix of each split)."""
    return all(i in entries for i in range(index + 1))


def ensure_generated(
    cfg: dict,
    cache_root: str | os.PathLike | None,
    num_workers: int,
    generator: Generator | None = None,
    progress: bool = True,
) -> CachedDataset:
    """The generated dataset of the validated config ``cfg`` in the store, generating whatever is missing
    (arguments as :func:`evdepth.data.cache.ensure_dataset`; ``generator`` default ``GENERATORS[kind]``)."""
    generator = generator or GENERATORS[cfg["kind"]]
    key = dataset_key(cfg)
    root = dataset_root(cache_root, cfg["name"], key)
    remove_dead_writers(root)
    splits = cfg["splits"]
    manifest = read_manifest(root / MANIFEST)

    if _manifest_covers(manifest, key, splits, root):
        return CachedDataset(root, key, manifest_files(root, manifest, splits), manifest, generated=0)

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
            if index >= splits.get(split, 0) and size_matches(root / e["file"], e.get("size")):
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
            tasks = [(generator, cfg, s, i, seed, str(p), key) for s, i, seed, p in todo]
            run_workers(_generate_task, tasks, num_workers, root, record)
    finally:
        bar.close()

    listing = {s: [entries[s][i] for i in sorted(entries[s]) if _contiguous(entries[s], i)] for s in SPLITS}
    manifest = write_manifest(root, cfg, key, listing)
    return CachedDataset(root, key, manifest_files(root, manifest, splits), manifest, generated=len(todo))
