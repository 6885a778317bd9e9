"""Reading throughput of the data pipeline: open/validate, per loss window and per training batch.

Measures, on a generated (cached) dataset or on given sequence files:
- ``open_full`` / ``open_index``: opening a file with the full event scan / the index checks only;
- per window of T bins at a random start: ``window_read`` (SequenceFile.read_bins),
  ``window_frames`` (make_clip: count frames and checks), ``window_collate`` (collate_events),
  ``window_total`` (all three);
- per training batch of B slices of L bins (augmented, collated into a ClipBatch): in the main process
  (``batch_main``) and through a DataLoader with worker processes (``batch_loader``);
- with ``--compression``: ``window_read`` and the file size for each HDF5 compression.

Usage::

    python jobs/bench_data.py                                   # default dataset config (cached)
    python jobs/bench_data.py dataset=synthetic_checker dataset.splits.train=4
    python jobs/bench_data.py --files 'data_cache/*/train/*.h5' --compression

Writes a CSV (``--out``, default ``outputs/bench_data.csv``): metric, value, unit, n, details.
"""

from __future__ import annotations

import argparse
import functools
import glob
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from evdepth.bench.timing import TimingStats

CSV_COLUMNS = ("metric", "value", "unit", "n", "details")


def _files_from_config(overrides: list[str], num_workers: int) -> list[Path]:
    from hydra import compose, initialize_config_module

    from evdepth.data.cache import ensure_dataset

    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=overrides)
    cached = ensure_dataset(cfg.dataset, cfg.cache_root, num_workers=num_workers)
    return [p for split in ("train", "val", "test") for p in cached.files[split]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the evdepth-data config")
    parser.add_argument("--files", help="glob of sequence files to read instead of a dataset config")
    parser.add_argument("--window", type=int, default=10, help="T, bins per loss window")
    parser.add_argument("--slice-len", type=int, default=100, help="L, bins per training slice")
    parser.add_argument("--batch-size", type=int, default=8, help="B, slices per batch")
    parser.add_argument("--loader-workers", type=int, default=2, help="DataLoader workers")
    parser.add_argument("--repeats", type=int, default=200, help="timed windows")
    parser.add_argument("--batches", type=int, default=10, help="timed batches")
    parser.add_argument("--generate-workers", type=int, default=2, help="processes generating the dataset")
    parser.add_argument("--compression", action="store_true", help="also compare HDF5 compressions")
    parser.add_argument("--gt", default="depth,rel_pose", help="GT fields loaded with training slices")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="outputs/bench_data.csv")
    args = parser.parse_args()

    import torch
    from torch.utils.data import DataLoader

    from evdepth.bench.table import write_table
    from evdepth.bench.timing import SplitTimer, time_call
    from evdepth.data.datamodule import ClipDataset, collate_clips
    from evdepth.data.format import SequenceFile, write_sequence
    from evdepth.events.augment import AugmentConfig
    from evdepth.events.batch import collate_events
    from evdepth.events.clip import make_clip

    torch.set_num_threads(1)
    files = (
        sorted(Path(p) for p in glob.glob(args.files))
        if args.files
        else _files_from_config(args.overrides, args.generate_workers)
    )
    if not files:
        raise SystemExit(f"no sequence files found ({args.files or args.overrides})")
    rng = np.random.default_rng(args.seed)
    rows: list[dict] = []

    def record(metric: str, stats: TimingStats, per: float = 1.0, details: str = "") -> None:
        value = stats.median_ms * 1e3 / per
        cells = (metric, f"{value:.1f}", "us", stats.repeats, details)
        rows.append(dict(zip(CSV_COLUMNS, cells, strict=True)))
        print(f"{metric:16s} {value:12.1f} us  (median of {stats.repeats}) {details}")

    opened = [SequenceFile(p, check="index") for p in files]
    n_events = sum(f.n_events for f in opened)
    n_bins = sum(f.n_bins for f in opened)
    h, w = opened[0].height, opened[0].width
    print(f"{len(files)} files, {n_bins} bins, {n_events} events ({n_events / n_bins:.0f} per bin), {h}x{w}")
    sizes = f"{n_events / len(files):.0f} events/file"
    record(
        "open_full",
        time_call(lambda: [SequenceFile(p, check="full").close() for p in files], 3),
        per=n_events / 1e6,
        details=f"per million events; {sizes}",
    )
    record(
        "open_index",
        time_call(lambda: [SequenceFile(p, check="index").close() for p in files], 3),
        per=len(files),
        details="per file",
    )

    T = args.window
    starts = [
        (int(i), int(rng.integers(0, opened[i].n_bins - T + 1)))
        for i in rng.integers(0, len(opened), args.repeats)
    ]
    window, counts = SplitTimer(), []
    for i, s in starts:
        f = opened[i]
        with window.measure("window_read"):
            bins = f.read_bins(s, s + T)
        with window.measure("window_frames"):
            make_clip(bins, f.K, f.height, f.width, t_edges=f.t_edges[s : s + T + 1])
        with window.measure("window_collate"):
            collate_events([bins])
        counts.append(sum(len(b) for b in bins))
    details = f"T={T}, median {np.median(counts):.0f} events/window"
    for metric, stats in window.stats().items():
        record(metric, stats, details=details)
    record("window_total", window.total(), details=details)

    L, B = args.slice_len, args.batch_size
    gt = tuple(k for k in args.gt.split(",") if k)
    ds = ClipDataset(
        files, L, random_slices=True, augment_cfg=AugmentConfig(), seed=args.seed, check="index", gt_fields=gt
    )
    idx = rng.integers(0, len(ds), (args.batches, B))
    batch_details = f"B={B}, L={L}, T={T}, augmented, GT {'+'.join(gt) or 'none'}"
    main_batches = SplitTimer()
    for r in idx:
        with main_batches.measure("batch_main"):
            collate_clips([ds[int(k)] for k in r], T)
    record("batch_main", main_batches.stats()["batch_main"], details=batch_details)
    if len(ds) >= B:
        loader = DataLoader(
            ds,
            batch_size=B,
            shuffle=True,
            drop_last=True,
            num_workers=args.loader_workers,
            persistent_workers=args.loader_workers > 0,
            collate_fn=functools.partial(collate_clips, window=T),
        )

        def batches():
            while True:  # epochs after epoch (persistent workers), as a training run iterates
                yield from loader

        it = batches()
        next(it)  # worker start-up is not part of the steady state
        record(
            "batch_loader",
            time_call(lambda: next(it), args.batches),
            details=f"{batch_details}, {args.loader_workers} workers",
        )

    if args.compression:
        seq = opened[0].read_sequence()
        with tempfile.TemporaryDirectory() as tmp:
            for comp in (None, "lzf", "gzip"):
                path = write_sequence(Path(tmp) / f"{comp}.h5", seq, compression=comp)
                f = SequenceFile(path, check="index")
                reads = SplitTimer()
                for s in rng.integers(0, f.n_bins - T + 1, args.repeats):
                    with reads.measure("read"):
                        f.read_bins(int(s), int(s) + T)
                mb = path.stat().st_size / 1e6
                record(f"read_{comp or 'none'}", reads.stats()["read"], details=f"T={T}; file {mb:.2f} MB")
                f.close()

    out = write_table(rows, args.out, CSV_COLUMNS)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
