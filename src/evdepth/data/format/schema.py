"""The schema of the sequence format (:mod:`evdepth.data.format`): field dtypes, chunking, and the checks
shared by the writer (numpy arrays) and the reader (h5py datasets): both slice the same way.
"""

from __future__ import annotations

import numpy as np

from evdepth.checks import check_int
from evdepth.errors import input_error
from evdepth.events.frames import RawRemap

FORMAT_VERSION = 1
# Events per HDF5 chunk: big enough for fast sequential reads, small enough that a 10-bin window
# (typically 10^4-10^5 events) reads only a few chunks.
EVENT_CHUNK = 1 << 16
# Events per slice of the full-array scan at open, bounding its memory (~21 bytes per event).
SCAN_CHUNK = 1 << 22

EVENT_FIELDS = {"t": np.float64, "x": np.float32, "y": np.float32, "p": np.int8}
RAW_FIELDS = {"x_raw": np.uint16, "y_raw": np.uint16}
RAW_ATTRS = ("raw_height", "raw_width", "subsample")
# The remap interpolation of the count frames (RawRemap.interpolation); files written before it was an
# attribute were remapped bilinearly.
INTERPOLATION_ATTR = "interpolation"
LEGACY_INTERPOLATION = "bilinear"
COMPRESSIONS = (None, "lzf", "gzip")


def check_index(source: str, offsets: np.ndarray, t_edges: np.ndarray, n_events: int) -> None:
    if offsets.ndim != 1 or offsets.shape[0] < 2:
        raise input_error(
            source,
            "bins/offsets",
            "shape (n_bins + 1,) with n_bins >= 1 (non-empty sequence)",
            f"shape {offsets.shape}",
        )
    if t_edges.shape != offsets.shape:
        raise input_error(source, "bins/t_edges", f"shape {offsets.shape} like bins/offsets", t_edges.shape)
    if n_events == 0:
        raise input_error(source, "events/t", "at least one event (non-empty sequence)", "0 events")
    if offsets[0] != 0:
        raise input_error(source, "bins/offsets", "offsets[0] == 0", f"offsets[0]={int(offsets[0])}")
    if offsets[-1] != n_events:
        raise input_error(
            source,
            "bins/offsets",
            f"offsets[-1] == number of events ({n_events})",
            f"offsets[-1]={int(offsets[-1])}",
        )
    steps = np.diff(offsets)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        raise input_error(
            source,
            "bins/offsets",
            "non-decreasing offsets",
            f"offsets[{i}]={int(offsets[i])} > offsets[{i + 1}]={int(offsets[i + 1])}",
        )
    if not np.all(np.isfinite(t_edges)):
        raise input_error(source, "bins/t_edges", "finite bin edges [s]", "NaN or inf")
    if np.any(np.diff(t_edges) < 0):
        i = int(np.argmax(np.diff(t_edges) < 0))
        raise input_error(
            source,
            "bins/t_edges",
            "non-decreasing bin edges",
            f"t_edges[{i}]={float(t_edges[i])!r} > t_edges[{i + 1}]={float(t_edges[i + 1])!r}",
        )


def scan_events(
    source: str,
    t,
    x,
    y,
    p,
    offsets: np.ndarray,
    t_edges: np.ndarray,
    height: int,
    width: int,
    chunk: int = SCAN_CHUNK,
) -> None:
    """Full-array event checks, chunk by chunk (works on numpy arrays and h5py datasets alike)."""
    n = int(offsets[-1])
    nonempty = np.flatnonzero(np.diff(offsets) > 0)
    first_idx = offsets[:-1][nonempty]
    last_idx = offsets[1:][nonempty] - 1
    prev_t = -np.inf
    for a in range(0, n, chunk):
        b = min(a + chunk, n)
        tc = np.asarray(t[a:b])
        # Fast path: sorted (NaN fails every comparison) with finite ends means all finite and sorted.
        if not (tc[0] >= prev_t and np.isfinite(tc[0]) and np.isfinite(tc[-1]) and np.all(tc[1:] >= tc[:-1])):
            if not np.all(np.isfinite(tc)):
                i = a + int(np.argmax(~np.isfinite(tc)))
                raise input_error(source, "events/t", "finite timestamps", f"t[{i}]={float(t[i])!r}")
            d = np.diff(np.concatenate([[prev_t], tc]))
            i = a - 1 + int(np.argmax(d < 0))
            raise input_error(
                source,
                "events/t",
                "timestamps sorted non-decreasing",
                f"t[{i}]={float(t[i])!r} > t[{i + 1}]={float(t[i + 1])!r}",
            )
        prev_t = tc[-1]
        # Events of bin i must lie inside [t_edges[i], t_edges[i + 1]]: check each bin's first and last.
        for idx, edge, ok, rel in (
            (first_idx, t_edges[:-1][nonempty], np.greater_equal, ">="),
            (last_idx, t_edges[1:][nonempty], np.less_equal, "<="),
        ):
            sel = (idx >= a) & (idx < b)
            if np.any(sel):
                bad = ~ok(tc[idx[sel] - a], edge[sel])
                if np.any(bad):
                    k = int(np.flatnonzero(sel)[np.argmax(bad)])
                    i, bin_i = int(idx[k]), int(nonempty[k])
                    side = "t_edges[bin]" if rel == ">=" else "t_edges[bin + 1]"
                    raise input_error(
                        source,
                        "events/t",
                        f"events of bin {bin_i} at t {rel} {side}",
                        f"t[{i}]={float(t[i])!r} vs edge {float(edge[k])!r}",
                    )
        for name, arr, size in (("x", x, width), ("y", y, height)):
            vc = np.asarray(arr[a:b])
            if not (vc.min() >= 0 and vc.max() < size):  # NaN fails both
                bad = ~((vc >= 0) & (vc < size))
                i = a + int(np.argmax(bad))
                raise input_error(
                    source,
                    f"events/{name}",
                    f"coordinates in [0, {size})",
                    f"{name}[{i}]={float(vc[i - a])!r}",
                )
        pc = np.asarray(p[a:b])
        bad = (pc != 1) & (pc != -1)
        if np.any(bad):
            i = a + int(np.argmax(bad))
            raise input_error(source, "events/p", "polarity -1 or +1", f"p[{i}]={int(pc[i - a])}")


def scan_raw(source: str, x_raw, y_raw, remap: RawRemap, chunk: int = SCAN_CHUNK) -> None:
    """Raw coordinates on the sensor, chunk by chunk (numpy arrays or h5py datasets)."""
    n = x_raw.shape[0]
    for a in range(0, n, chunk):
        for name, arr, size in (("x_raw", x_raw, remap.raw_width), ("y_raw", y_raw, remap.raw_height)):
            vc = np.asarray(arr[a : min(a + chunk, n)])
            if vc.size and vc.max() >= size:
                i = a + int(np.argmax(vc >= size))
                raise input_error(
                    source, f"events/{name}", f"raw pixels in [0, {size})", f"{name}[{i}]={vc[i - a]}"
                )


def check_gt_values(source: str, name: str, values: np.ndarray, first: int) -> None:
    if not np.all(np.isfinite(values)):
        i = first + int(np.argwhere(~np.isfinite(values))[0][0])
        raise input_error(source, f"gt/{name}", "finite values", f"NaN or inf at index {i}")
    if name == "depth" and np.any(values < 0):
        i = first + int(np.argwhere(values < 0)[0][0])
        raise input_error(source, "gt/depth", "depth >= 0 (0 = invalid)", f"negative depth at edge {i}")


def check_size(source: str, height: object, width: object, prefix: str = "") -> tuple[int, int]:
    expected = "a positive integer number of pixels"
    return (
        check_int(source, prefix + "height", height, low=1, expected=expected),
        check_int(source, prefix + "width", width, low=1, expected=expected),
    )
