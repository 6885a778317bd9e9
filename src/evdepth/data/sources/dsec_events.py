"""DSEC event files (:mod:`evdepth.data.sources.dsec`): the layout check of ``events/left/events.h5`` and
its events streamed in chunks cut at millisecond boundaries."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter DSEC files are compressed with)
import numpy as np

from evdepth.data.sources.recording import EventChunk
from evdepth.errors import input_error

#: Timestamps are integer µs; dividing (not multiplying by 1e-6) gives the nearest float64 seconds.
MICROSECONDS_PER_SECOND = 1e6


def open_h5(path: Path) -> h5py.File:
    """``path`` opened read-only; a missing or unreadable (truncated) file is an error naming it."""
    if not path.is_file():
        raise input_error(str(path), path.name, "an existing HDF5 file", "no such file")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise input_error(str(path), path.name, "a readable (complete) HDF5 file", str(error)) from None


@dataclass(frozen=True)
class DsecEventFileInfo:
    """Summary of one ``events.h5``: ``n_events``; ``t_offset_us`` (int64 µs); ``t_first_us`` and
    ``t_last_us``, the first and last event times [µs] including the offset."""

    n_events: int
    t_offset_us: int
    t_first_us: int
    t_last_us: int


def _event_datasets(f: h5py.File, path: Path) -> dict[str, h5py.Dataset]:
    datasets = {}
    for name in ("t", "x", "y", "p"):
        key = f"events/{name}"
        if key not in f:
            raise input_error(str(path), key, "a dataset of the DSEC events layout", "missing")
        datasets[name] = f[key]
    n = datasets["t"].shape[0]
    for name, dataset in datasets.items():
        if dataset.shape != (n,):
            raise input_error(str(path), f"events/{name}", f"shape ({n},) like events/t", dataset.shape)
    for name, dataset in datasets.items():  # a float t or x would be truncated (a NaN t read as -2^63)
        if dataset.dtype.kind not in "iu":
            expected = "integers (µs timestamps, pixel coordinates, polarity 0/1), as DSEC stores them"
            raise input_error(str(path), f"events/{name}", expected, f"dtype {dataset.dtype}")
    for key in ("ms_to_idx", "t_offset"):
        if key not in f:
            raise input_error(str(path), key, "a dataset of the DSEC events layout", "missing")
        if f[key].dtype.kind not in "iu" or f[key].size == 0:
            raise input_error(
                str(path), key, "non-empty integers", f"dtype {f[key].dtype}, {f[key].size} values"
            )
    return datasets


def read_event_file_info(path: Path) -> DsecEventFileInfo:
    """Check the layout of an ``events.h5`` and return its :class:`DsecEventFileInfo`."""
    path = Path(path)
    with open_h5(path) as f:
        datasets = _event_datasets(f, path)
        n = datasets["t"].shape[0]
        if n == 0:
            raise input_error(str(path), "events/t", "at least one event", "none")
        t_offset = int(np.asarray(f["t_offset"][()]).reshape(-1)[0])
        ms_to_idx = f["ms_to_idx"]
        if ms_to_idx.ndim != 1 or ms_to_idx.shape[0] == 0 or int(ms_to_idx[-1]) > n:
            expected = f"a non-empty 1-d index of events <= {n}"
            raise input_error(str(path), "ms_to_idx", expected, f"shape {ms_to_idx.shape}")
        return DsecEventFileInfo(
            n_events=n,
            t_offset_us=t_offset,
            t_first_us=t_offset + int(datasets["t"][0]),
            t_last_us=t_offset + int(datasets["t"][n - 1]),
        )


def chunk_bounds(ms_to_idx: np.ndarray, n_events: int, chunk_events: int) -> list[tuple[int, int]]:
    """Event ranges [start, stop) covering 0 … n_events, cut at millisecond boundaries of ``ms_to_idx``.

    Each range holds whole milliseconds and at most ``chunk_events`` events, except a single millisecond
    with more events than that, which is cut by count. No event is left out.
    """
    boundaries = np.unique(np.concatenate([[0], np.asarray(ms_to_idx, dtype=np.int64), [n_events]]))
    boundaries = boundaries[(boundaries >= 0) & (boundaries <= n_events)]
    bounds, start = [], 0
    while start < n_events:
        limit = start + chunk_events
        stop = int(boundaries[np.searchsorted(boundaries, limit, side="right") - 1])
        if stop <= start:
            stop = min(limit, n_events)
        bounds.append((start, stop))
        start = stop
    return bounds


def iter_events(path: Path, chunk_events: int, raw_height: int, raw_width: int) -> Iterator[EventChunk]:
    """Stream the events of an ``events.h5`` in chunks of at most ``chunk_events`` (see
    :func:`chunk_bounds`), times in seconds including ``t_offset``, polarity 0/1 → −1/+1.

    Raises :class:`~evdepth.errors.EvdepthInputError` naming the file, the field and the event index
    when timestamps go backwards, a coordinate lies outside the raw sensor or a polarity is not 0/1.
    """
    path = Path(path)
    with open_h5(path) as f:
        datasets = _event_datasets(f, path)
        n = datasets["t"].shape[0]
        t_offset = int(np.asarray(f["t_offset"][()]).reshape(-1)[0])
        ms_to_idx = np.asarray(f["ms_to_idx"][...], dtype=np.int64)
        previous_us = None
        for start, stop in chunk_bounds(ms_to_idx, n, chunk_events):
            t_us = np.asarray(datasets["t"][start:stop], dtype=np.int64)
            x = np.asarray(datasets["x"][start:stop], dtype=np.int64)
            y = np.asarray(datasets["y"][start:stop], dtype=np.int64)
            p = np.asarray(datasets["p"][start:stop])
            _check_chunk(path, start, t_us, previous_us, x, y, p, raw_height, raw_width)
            previous_us = int(t_us[-1])
            t = (t_us + t_offset).astype(np.float64) / MICROSECONDS_PER_SECOND
            yield EventChunk(t=t, x=x, y=y, p=np.where(p > 0, 1, -1).astype(np.int8))


def _check_chunk(
    path: Path,
    start: int,
    t_us: np.ndarray,
    previous_us: int | None,
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    raw_height: int,
    raw_width: int,
) -> None:
    steps = np.diff(t_us, prepend=t_us[0] if previous_us is None else previous_us)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        before = int(t_us[i - 1]) if i > 0 else previous_us
        expected = "non-decreasing timestamps [µs]"
        raise input_error(
            str(path), "events/t", expected, f"{int(t_us[i])} after {before} at event {start + i}"
        )
    for name, values, size in (("x", x, raw_width), ("y", y, raw_height)):
        bad = (values < 0) | (values >= size)
        if np.any(bad):
            i = int(np.argmax(bad))
            expected = f"raw pixel coordinates in [0, {size})"
            raise input_error(str(path), f"events/{name}", expected, f"{int(values[i])} at event {start + i}")
    bad = (p != 0) & (p != 1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise input_error(str(path), "events/p", "polarity 0 or 1", f"{p[i]} at event {start + i}")
