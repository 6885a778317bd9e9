"""The on-disk sequence format of evdepth (HDF5): writer, validating reader with O(1) window access.

Every data source (the synthetic world, MVSEC, DSEC, UZH-FPV, AEDAT4) is converted once into this
layout and read by one datamodule (docs/design.md §9).

Layout (format version ``FORMAT_VERSION`` = 1; n = number of bins, N = number of events, H x W = sensor):

===========================  =====================  =================================================
path                         dtype, shape           meaning
===========================  =====================  =================================================
``/events/t``                float64 (N,)           timestamps [s], sorted non-decreasing
``/events/x``                float32 (N,)           column [px], in [0, W)
``/events/y``                float32 (N,)           row [px], in [0, H)
``/events/p``                int8 (N,)              polarity, -1 or +1
``/bins/offsets``            int64 (n + 1,)         bin i: events ``offsets[i]:offsets[i+1]``, 0 ... N
``/bins/t_edges``            float64 (n + 1,)       bin i spans ``[t_edges[i], t_edges[i + 1]]`` [s]
``/calib/K``                 float64 (3, 3)         rectified pinhole intrinsics [px]
``/gt/depth`` (optional)     float32 (n + 1, H, W)  z-depth [m] at every bin edge, 0 = invalid
``/gt/rel_pose`` (optional)  float32 (n, 6)         (axis-angle [rad], translation [m]), edge j+1 to j
``/gt/cam_pose`` (optional)  float64 (n + 1, 4, 4)  camera-to-world at every bin edge
``/gt/flow`` (optional)      float32 (n, 2, H, W)   forward flow [px/bin], on the grid of edge j
``/gt/flow_bwd`` (optional)  float32 (n, 2, H, W)   backward flow [px/bin], on the grid of edge j + 1
===========================  =====================  =================================================

Recorded (real) data adds, all optional (files without them read exactly as before):

==============================  =====================  ==============================================
path                            dtype, shape           meaning
==============================  =====================  ==============================================
``/events/x_raw``, ``y_raw``    uint16 (N,)            the event's raw sensor pixel (column, row)
``/calib/rect_to_raw``          float32 (H, W, 2)      raw (x, y) each pixel samples (NaN = none);
                                                       attributes ``raw_height``, ``raw_width``,
                                                       ``subsample`` (int), ``interpolation``
                                                       (``nearest`` / ``bilinear``; absent: bilinear)
``/gt/depth_edges``             int64 (m,)             the edges that have a GT depth frame,
                                                       strictly increasing in [0, n]
``/gt/depth_times``             float64 (m,)           timestamp [s] of each of those GT frames
==============================  =====================  ==============================================

``/events/x``, ``/events/y`` then hold the rectified coordinates, and the count frames of the network are
built from the raw ones (counted on raw pixels, remapped through ``rect_to_raw``:
:class:`evdepth.events.frames.RawRemap`); the raw coordinates, ``rect_to_raw`` and its attributes come
together or not at all. With ``depth_edges``, ``/gt/depth`` is *sparse*: only those edges were written
(one chunk each) and every other edge reads as zeros (= invalid, fill value 0), so a reader needs no
special case; ``depth_times - t_edges[depth_edges]`` is each frame's offset from its edge. Without
``depth_edges`` a ``/gt/depth`` holds a frame at every edge.

Root attributes: ``format_version`` (int), ``height``, ``width`` (int, pixels) and ``provenance``
(JSON text of :attr:`Sequence.attrs`: source, generator config, seed, software version, ...).
The conventions of every field are those of :class:`evdepth.events.sequence.Sequence`.

Storage: event arrays are chunked along N (``EVENT_CHUNK`` events per chunk) and GT maps one chunk
per bin edge / bin, so reading a window touches only the chunks it needs. Compression is off by
default: LZF and gzip make files of simulated sequences only slightly smaller (GT maps dominate; float
coordinates and timestamps hardly compress) and slow the reads of incompressible events, so
``write_sequence(..., compression="lzf" | "gzip")`` is an opt-in (figures: docs/benchmarks.md).

Validation: opening a :class:`SequenceFile` checks, with errors naming the file, the field and what was
expected, that the file is readable HDF5, that every group / dataset / attribute exists with the right
dtype and shape, the format version, the bin index (monotone offsets matching the event count, sorted
edges) and that the sequence is not empty. By default (``check="full"``) it also scans the event
arrays in chunks: sorted finite timestamps, every event inside its bin's time span, coordinates inside
the sensor and polarity in {-1, +1}. The scan reads 21 bytes per event, cheap against generating or
training on them (``jobs/bench_data.py``: ``open_full``), so it is on by default; ``check="index"`` skips
it for files already validated, e.g. those :func:`write_sequence` wrote (it runs the same checks).
GT maps are checked for finite (and, for depth, non-negative) values when read.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Literal

import h5py
import numpy as np

from evdepth.atomic import atomic_path
from evdepth.checks import check_int
from evdepth.disk_space import require_free_space
from evdepth.errors import EvdepthInputError, input_error
from evdepth.events.frames import RawRemap
from evdepth.events.sequence import GT_FIELDS, GT_SPECS, Sequence, gt_values
from evdepth.events.types import BinIndex, Events

FORMAT_VERSION = 1
# Events per HDF5 chunk: big enough for fast sequential reads, small enough that a 10-bin window
# (typically 10^4-10^5 events) reads only a few chunks.
EVENT_CHUNK = 1 << 16
# Events per slice of the full-array scan at open, bounding its memory (~21 bytes per event).
SCAN_CHUNK = 1 << 22

_EVENT_FIELDS = {"t": np.float64, "x": np.float32, "y": np.float32, "p": np.int8}
_RAW_FIELDS = {"x_raw": np.uint16, "y_raw": np.uint16}
_RAW_ATTRS = ("raw_height", "raw_width", "subsample")
# The remap interpolation of the count frames (RawRemap.interpolation); files written before it was an
# attribute were remapped bilinearly.
_INTERPOLATION_ATTR = "interpolation"
LEGACY_INTERPOLATION = "bilinear"
_COMPRESSIONS = (None, "lzf", "gzip")
# h5py handles a forked child inherited from its parent (see SequenceFile._h5); never used again.
_INHERITED_HANDLES: list[h5py.File] = []


# ---------------------------------------------------------------------------------------------------
# Checks shared by the writer (numpy arrays) and the reader (h5py datasets): both slice the same way.
# ---------------------------------------------------------------------------------------------------


def _check_index(source: str, offsets: np.ndarray, t_edges: np.ndarray, n_events: int) -> None:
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


def _scan_events(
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


def _scan_raw(source: str, x_raw, y_raw, remap: RawRemap, chunk: int = SCAN_CHUNK) -> None:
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


def _check_gt_values(source: str, name: str, values: np.ndarray, first: int) -> None:
    if not np.all(np.isfinite(values)):
        i = first + int(np.argwhere(~np.isfinite(values))[0][0])
        raise input_error(source, f"gt/{name}", "finite values", f"NaN or inf at index {i}")
    if name == "depth" and np.any(values < 0):
        i = first + int(np.argwhere(values < 0)[0][0])
        raise input_error(source, "gt/depth", "depth >= 0 (0 = invalid)", f"negative depth at edge {i}")


def _check_size(source: str, height: object, width: object, prefix: str = "") -> tuple[int, int]:
    expected = "a positive integer number of pixels"
    return (
        check_int(source, prefix + "height", height, low=1, expected=expected),
        check_int(source, prefix + "width", width, low=1, expected=expected),
    )


# ---------------------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------------------


def write_sequence(path: str | os.PathLike, seq: Sequence, compression: str | None = None) -> Path:
    """Validate ``seq`` and write it to ``path`` in the layout of this module, atomically.

    Args:
        path: destination ``.h5`` file; its folder is created if needed.
        seq: the sequence; it is checked with the same rules the reader applies (so every written
            file opens), and GT arrays are cast to the on-disk dtypes.
        compression: ``None`` (default, fastest reads), ``"lzf"`` or ``"gzip"``.

    Returns:
        The path written.
    """
    path = Path(path)
    source = str(path)
    if compression not in _COMPRESSIONS:
        raise input_error(source, "compression", f"one of {list(_COMPRESSIONS)}", repr(compression))
    height, width = _check_size(source, seq.height, seq.width)
    ev, bins = seq.events, seq.bins
    n_ev = len(ev)
    for name in ("x", "y", "p"):
        if getattr(ev, name).shape != (n_ev,):
            found = getattr(ev, name).shape
            raise input_error(source, f"events/{name}", f"shape ({n_ev},) like events/t", found)
    _check_index(source, bins.offsets, bins.t_edges, n_ev)
    _scan_events(source, ev.t, ev.x, ev.y, ev.p, bins.offsets, bins.t_edges, height, width)
    K = np.asarray(seq.K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise input_error(source, "calib/K", "a finite (3, 3) intrinsics matrix", f"shape {K.shape}")
    gt = {}
    for name, value in gt_values(seq).items():
        spec = GT_SPECS[name]
        value = np.asarray(value, dtype=spec.dtype)
        expected = spec.shape(bins.n_bins, height, width)
        if value.shape != expected:
            raise input_error(source, f"gt/{name}", f"shape {expected}", value.shape)
        _check_gt_values(source, name, value, 0)
        gt[name] = value
    try:
        provenance = json.dumps(seq.attrs, sort_keys=True)
    except (TypeError, ValueError) as e:
        raise input_error(source, "attrs", "JSON-serialisable provenance attributes", e) from e

    opts = {} if compression is None else {"compression": compression}
    size = n_ev * sum(np.dtype(d).itemsize for d in _EVENT_FIELDS.values()) + sum(
        v.nbytes for v in gt.values()
    )
    require_free_space(Path(path).parent, size, f"the sequence file {Path(path).name}")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["height"] = height
        f.attrs["width"] = width
        f.attrs["provenance"] = provenance
        g = f.create_group("events")
        chunk = (min(EVENT_CHUNK, n_ev),)
        for name, dtype in _EVENT_FIELDS.items():
            g.create_dataset(name, data=np.asarray(getattr(ev, name), dtype=dtype), chunks=chunk, **opts)
        g = f.create_group("bins")
        g.create_dataset("offsets", data=bins.offsets.astype(np.int64))
        g.create_dataset("t_edges", data=bins.t_edges.astype(np.float64))
        f.create_group("calib").create_dataset("K", data=K)
        if gt:
            g = f.create_group("gt")
            for name, value in gt.items():
                # GT maps: one chunk per bin edge / bin, so that a window reads only its own frames.
                chunks = (1, *value.shape[1:]) if GT_SPECS[name].is_map else None
                g.create_dataset(name, data=value, chunks=chunks, **(opts if chunks else {}))
    return path


class SequenceWriter:
    """Stream a long recorded sequence into a file of this layout with bounded memory, atomically.

    Usage (every step checks its input with the reader's rules; errors name the file and field)::

        with SequenceWriter(path, height, width, K, raw=remap) as w:
            w.append_events(t, x, y, p, x_raw, y_raw)   # repeatedly, in time order
            w.set_bins(offsets, t_edges)                 # the bin index of all appended events
            w.write_depth(edge, depth, t)                # optional sparse GT depth, one edge at a time
            w.write_gt("rel_pose", rel_pose)             # optional dense GT fields
            w.set_provenance(attrs)
        # leaving the block without an error moves the file into place; an error removes it

    Args:
        path: destination ``.h5`` file (its folder is created).
        height, width: output image size [px].
        K: (3, 3) rectified intrinsics [px].
        raw: the raw-pixel remap of the file (``/calib/rect_to_raw``); with it every append needs the raw
            coordinates, without it none.
        compression: ``None``, ``"lzf"`` or ``"gzip"`` for the event arrays and GT maps.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        height: int,
        width: int,
        K: np.ndarray,
        *,
        raw: RawRemap | None = None,
        compression: str | None = None,
    ) -> None:
        self.path = Path(path)
        self._source = str(self.path)
        if compression not in _COMPRESSIONS:
            raise input_error(self._source, "compression", f"one of {list(_COMPRESSIONS)}", repr(compression))
        self.height, self.width = _check_size(self._source, height, width)
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise input_error(
                self._source, "calib/K", "a finite (3, 3) intrinsics matrix", f"shape {K.shape}"
            )
        if raw is not None and (raw.height, raw.width) != (self.height, self.width):
            expected = f"shape ({self.height}, {self.width}, 2) like the image"
            raise input_error(self._source, "calib/rect_to_raw", expected, raw.rect_to_raw.shape)
        self._raw = raw
        self._opts = {} if compression is None else {"compression": compression}
        self.n_events = 0
        self._last_t = -np.inf
        self._n_bins: int | None = None
        self._depth: dict[int, float] = {}
        self._provenance = "{}"
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        self._f = self._stack.enter_context(h5py.File(tmp, "w"))
        g = self._f.create_group("events")
        fields = {**_EVENT_FIELDS, **(_RAW_FIELDS if raw is not None else {})}
        for name, dtype in fields.items():
            g.create_dataset(
                name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(EVENT_CHUNK,), **self._opts
            )
        calib = self._f.create_group("calib")
        calib.create_dataset("K", data=K)
        if raw is not None:
            ds = calib.create_dataset("rect_to_raw", data=raw.rect_to_raw.astype(np.float32))
            for name in _RAW_ATTRS:
                ds.attrs[name] = int(getattr(raw, name))
            ds.attrs[_INTERPOLATION_ATTR] = raw.interpolation

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self._finish()
            self._stack.close()
        else:
            self._stack.__exit__(exc_type, exc, tb)

    def append_events(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        x_raw: np.ndarray | None = None,
        y_raw: np.ndarray | None = None,
    ) -> None:
        """Append N events (t [s] sorted, after every earlier event; x, y in [0, W) x [0, H); p = ±1)."""
        if self._n_bins is not None:
            raise input_error(self._source, "events", "events appended before set_bins", "a late append")
        cols = {"t": np.asarray(t), "x": np.asarray(x), "y": np.asarray(y), "p": np.asarray(p)}
        if (x_raw is None) != (self._raw is None) or (x_raw is None) != (y_raw is None):
            expected = "raw coordinates exactly when the writer has a raw remap"
            raise input_error(self._source, "events/x_raw", expected, "a mismatch")
        if x_raw is not None:
            cols |= {"x_raw": np.asarray(x_raw), "y_raw": np.asarray(y_raw)}
        n = cols["t"].shape[0]
        for name, value in cols.items():
            if value.shape != (n,):
                raise input_error(self._source, f"events/{name}", f"shape ({n},) like events/t", value.shape)
        if n == 0:
            return
        base = self.n_events
        offsets, edges = np.array([0, n]), np.array([cols["t"][0], cols["t"][-1]], dtype=np.float64)
        if not cols["t"][0] >= self._last_t:
            found = f"t[{base}]={float(cols['t'][0])!r} < t[{base - 1}]={self._last_t!r}"
            raise input_error(self._source, "events/t", "timestamps sorted non-decreasing", found)
        try:
            _scan_events(
                self._source,
                cols["t"],
                cols["x"],
                cols["y"],
                cols["p"],
                offsets,
                edges,
                self.height,
                self.width,
            )
            if self._raw is not None:
                _scan_raw(self._source, cols["x_raw"], cols["y_raw"], self._raw)
        except EvdepthInputError as e:
            raise input_error(self._source, "events", f"valid events (chunk from event {base})", e) from e
        require_free_space(
            self.path.parent, sum(v.nbytes for v in cols.values()), f"the events of {self.path.name}"
        )
        for name, value in cols.items():
            ds = self._f["events"][name]
            ds.resize((base + n,))
            ds[base:] = value.astype(ds.dtype, copy=False)
        self.n_events = base + n
        self._last_t = float(cols["t"][-1])

    def set_bins(self, offsets: np.ndarray, t_edges: np.ndarray) -> None:
        """The bin index (n + 1,) of all appended events (module docstring); no events may follow."""
        offsets = np.asarray(offsets, dtype=np.int64)
        t_edges = np.asarray(t_edges, dtype=np.float64)
        _check_index(self._source, offsets, t_edges, self.n_events)
        g = self._f.create_group("bins")
        g.create_dataset("offsets", data=offsets)
        g.create_dataset("t_edges", data=t_edges)
        self._n_bins = int(offsets.shape[0]) - 1

    def _gt_group(self) -> h5py.Group:
        if self._n_bins is None:
            raise input_error(self._source, "gt", "GT written after set_bins", "GT before the bin index")
        return self._f.require_group("gt")

    def write_depth(self, edge: int, depth: np.ndarray, t: float) -> None:
        """Sparse GT depth: the frame (H, W) [m] (0 = invalid) at time ``t`` [s] for edge ``edge``."""
        g = self._gt_group()
        edge = check_int(self._source, "gt/depth_edges", edge, low=0, high=self._n_bins)
        if edge in self._depth:
            raise input_error(
                self._source, "gt/depth_edges", "at most one GT frame per edge", f"edge {edge} twice"
            )
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != (self.height, self.width):
            raise input_error(
                self._source, "gt/depth", f"frames of shape {(self.height, self.width)}", depth.shape
            )
        _check_gt_values(self._source, "depth", depth[None], edge)
        require_free_space(self.path.parent, depth.nbytes, f"the GT depth of {self.path.name}")
        if "depth" not in g:
            g.create_dataset(
                "depth",
                shape=(self._n_bins + 1, self.height, self.width),
                dtype=np.float32,
                chunks=(1, self.height, self.width),
                fillvalue=0.0,
                **self._opts,
            )
        g["depth"][edge] = depth
        self._depth[edge] = float(t)

    def write_gt(self, name: str, value: np.ndarray) -> None:
        """A dense GT field (``rel_pose``, ``cam_pose``, ``flow``, ...) shaped as its :class:`GTSpec`."""
        g = self._gt_group()
        if name not in GT_SPECS or name in g:
            raise input_error(self._source, "gt", f"a new GT field among {list(GT_FIELDS)}", repr(name))
        spec = GT_SPECS[name]
        value = np.asarray(value, dtype=spec.dtype)
        expected = spec.shape(self._n_bins, self.height, self.width)
        if value.shape != expected:
            raise input_error(self._source, f"gt/{name}", f"shape {expected}", value.shape)
        _check_gt_values(self._source, name, value, 0)
        require_free_space(self.path.parent, value.nbytes, f"gt/{name} of {self.path.name}")
        chunks = (1, *value.shape[1:]) if spec.is_map else None
        g.create_dataset(name, data=value, chunks=chunks, **(self._opts if chunks else {}))

    def set_provenance(self, attrs: dict) -> None:
        """The provenance attributes (JSON-serialisable) of the file."""
        try:
            self._provenance = json.dumps(attrs, sort_keys=True)
        except (TypeError, ValueError) as e:
            raise input_error(self._source, "attrs", "JSON-serialisable provenance attributes", e) from e

    def _finish(self) -> None:
        if self._n_bins is None:
            raise input_error(self._source, "bins", "a bin index (set_bins) before closing", "none")
        if self._depth:
            edges = np.array(sorted(self._depth), dtype=np.int64)
            g = self._f["gt"]
            g.create_dataset("depth_edges", data=edges)
            g.create_dataset("depth_times", data=np.array([self._depth[e] for e in edges], dtype=np.float64))
        self._f.attrs["format_version"] = FORMAT_VERSION
        self._f.attrs["height"] = self.height
        self._f.attrs["width"] = self.width
        self._f.attrs["provenance"] = self._provenance


# ---------------------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------------------


class SequenceFile:
    """Validating reader of one sequence file with O(1) access to any window of bins.

    The bin index, K, size and attributes are loaded at open; events and GT are read on demand.
    The HDF5 handle is opened lazily in the process that reads: after ``fork`` (DataLoader workers)
    or unpickling (spawn) a fresh handle is opened, so no h5py handle is ever shared across processes.

    Args:
        path: the ``.h5`` file.
        check: ``"full"`` (default) also scans every event (sorted times, bin spans, coordinates,
            polarity); ``"index"`` checks only structure, dtypes, shapes and the bin index.
    """

    def __init__(self, path: str | os.PathLike, check: Literal["full", "index"] = "full") -> None:
        if check not in ("full", "index"):
            raise input_error(str(path), "check", "'full' or 'index'", repr(check))
        self.path = Path(path)
        self._file: h5py.File | None = None
        self._pid: int | None = None
        self._datasets: dict[str, h5py.Dataset] = {}
        self._validate(check)

    # -- opening and validation ----------------------------------------------------------------------

    def _open(self) -> h5py.File:
        source = str(self.path)
        if not self.path.is_file():
            raise input_error(source, "file", "an existing sequence file (.h5)", "no such file")
        try:
            if not h5py.is_hdf5(self.path):
                raise input_error(source, "file", "an HDF5 file", "not HDF5 (bad signature)")
            return h5py.File(self.path, "r")
        except EvdepthInputError:
            raise
        except OSError as e:
            raise input_error(source, "file", "a readable, complete HDF5 file", f"unreadable ({e})") from e

    def _dataset(self, f: h5py.File, name: str, dtype: type, shape: tuple[int, ...] | None) -> h5py.Dataset:
        source = str(self.path)
        group = name.rsplit("/", 1)[0]
        if not isinstance(f.get(group), h5py.Group):
            raise input_error(
                source,
                name,
                f"a dataset of dtype {np.dtype(dtype).name} in group '/{group}'",
                f"missing group '/{group}'",
            )
        obj = f[group].get(name.rsplit("/", 1)[1])
        if not isinstance(obj, h5py.Dataset):
            raise input_error(source, name, f"a dataset of dtype {np.dtype(dtype).name}", "missing dataset")
        if obj.dtype != np.dtype(dtype):
            raise input_error(source, name, f"dtype {np.dtype(dtype).name}", f"dtype {obj.dtype}")
        if shape is not None and obj.shape != shape:
            raise input_error(source, name, f"shape {shape}", f"shape {obj.shape}")
        return obj

    def _attr(self, f: h5py.File, name: str) -> object:
        if name not in f.attrs:
            raise input_error(str(self.path), f"attrs/{name}", "a root attribute", "missing attribute")
        value = f.attrs[name]
        return value.item() if isinstance(value, np.generic) else value

    def _validate(self, check: str) -> None:
        source = str(self.path)
        f = self._open()
        ok = False
        try:
            version = self._attr(f, "format_version")
            if isinstance(version, bool) or version != FORMAT_VERSION:
                raise input_error(
                    source,
                    "attrs/format_version",
                    f"format version {FORMAT_VERSION}",
                    f"{version!r} (unknown format version)",
                )
            self.height, self.width = _check_size(
                source, self._attr(f, "height"), self._attr(f, "width"), "attrs/"
            )
            raw = self._attr(f, "provenance")
            try:
                self.attrs = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
            except ValueError as e:
                raise input_error(source, "attrs/provenance", "JSON text", f"invalid JSON ({e})") from e
            t = self._dataset(f, "events/t", np.float64, None)
            if t.ndim != 1:
                raise input_error(source, "events/t", "a 1-D array (N,)", f"shape {t.shape}")
            n_ev = t.shape[0]
            ev = {k: self._dataset(f, f"events/{k}", d, (n_ev,)) for k, d in _EVENT_FIELDS.items()}
            self.offsets = np.asarray(self._dataset(f, "bins/offsets", np.int64, None)[()])
            self.t_edges = np.asarray(self._dataset(f, "bins/t_edges", np.float64, None)[()])
            _check_index(source, self.offsets, self.t_edges, n_ev)
            self.n_events = int(n_ev)
            self.K = np.asarray(self._dataset(f, "calib/K", np.float64, (3, 3))[()])
            if not np.all(np.isfinite(self.K)):
                raise input_error(source, "calib/K", "finite intrinsics", "NaN or inf")
            present = [k for k in GT_FIELDS if "gt" in f and k in f["gt"]]
            for k in present:
                spec = GT_SPECS[k]
                self._dataset(f, f"gt/{k}", spec.dtype, spec.shape(self.n_bins, self.height, self.width))
            self.gt_fields: tuple[str, ...] = tuple(present)
            self.depth_edges, self.depth_times = self._validate_depth_edges(f)
            self.raw_remap = self._validate_raw(f, n_ev)
            if check == "full":
                _scan_events(
                    source,
                    ev["t"],
                    ev["x"],
                    ev["y"],
                    ev["p"],
                    self.offsets,
                    self.t_edges,
                    self.height,
                    self.width,
                )
                if self.raw_remap is not None:
                    _scan_raw(source, f["events/x_raw"], f["events/y_raw"], self.raw_remap)
            ok = True
        except OSError as e:  # a read failing inside HDF5 (corrupt chunk, truncated data)
            raise input_error(source, "file", "a readable, complete HDF5 file", f"unreadable ({e})") from e
        finally:
            if not ok:
                f.close()
        self._file, self._pid, self._datasets = f, os.getpid(), {}

    def _validate_depth_edges(self, f: h5py.File) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The sparse-depth index (``gt/depth_edges``, ``gt/depth_times``); (None, None) if dense/absent."""
        source = str(self.path)
        if "gt" not in f or "depth_edges" not in f["gt"]:
            if "gt" in f and "depth_times" in f["gt"]:
                raise input_error(source, "gt/depth_edges", "a dataset next to gt/depth_times", "missing")
            return None, None
        if "depth" not in self.gt_fields:
            raise input_error(source, "gt/depth", "a GT depth dataset next to gt/depth_edges", "missing")
        edges = np.asarray(self._dataset(f, "gt/depth_edges", np.int64, None)[()])
        times = np.asarray(self._dataset(f, "gt/depth_times", np.float64, edges.shape)[()])
        if edges.ndim != 1 or (edges.size and (edges[0] < 0 or edges[-1] > self.n_bins)):
            raise input_error(source, "gt/depth_edges", f"a 1-D array of edges in [0, {self.n_bins}]", edges)
        if np.any(np.diff(edges) <= 0):
            raise input_error(source, "gt/depth_edges", "strictly increasing edges", edges)
        if not np.all(np.isfinite(times)):
            raise input_error(source, "gt/depth_times", "finite timestamps [s]", "NaN or inf")
        return edges, times

    def _validate_raw(self, f: h5py.File, n_ev: int) -> RawRemap | None:
        """The raw-pixel count-frame map of a recorded sequence; None if the file has no raw coordinates."""
        source = str(self.path)
        has_xy = [k for k in _RAW_FIELDS if k in f["events"]]
        has_map = "rect_to_raw" in f["calib"]
        if not has_xy and not has_map:
            return None
        for k, dtype in _RAW_FIELDS.items():
            self._dataset(f, f"events/{k}", dtype, (n_ev,))
        ds = self._dataset(f, "calib/rect_to_raw", np.float32, (self.height, self.width, 2))
        sizes = {}
        for name in _RAW_ATTRS:
            if name not in ds.attrs:
                raise input_error(source, f"calib/rect_to_raw.attrs/{name}", "an attribute", "missing")
            value = ds.attrs[name]
            sizes[name] = check_int(source, f"calib/rect_to_raw.attrs/{name}", value.item(), low=1)
        interpolation = ds.attrs.get(_INTERPOLATION_ATTR, LEGACY_INTERPOLATION)
        interpolation = interpolation.decode() if isinstance(interpolation, bytes) else str(interpolation)
        return RawRemap(np.asarray(ds[()]), source=source, interpolation=interpolation, **sizes)

    # -- handle management -----------------------------------------------------------------------------

    def _h5(self) -> h5py.File:
        if self._file is None or self._pid != os.getpid():
            if self._file is not None:
                # A handle inherited through fork belongs to the parent: keep it referenced so this
                # process never closes (or frees) it, and open one of its own.
                _INHERITED_HANDLES.append(self._file)
            self._file, self._pid, self._datasets = self._open(), os.getpid(), {}
        return self._file

    def close(self) -> None:
        """Close the handle of this process (a later read reopens it)."""
        if self._file is not None and self._pid == os.getpid():
            self._file.close()
        self._file, self._datasets = None, {}

    def __enter__(self) -> SequenceFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_file"], state["_pid"], state["_datasets"] = None, None, {}
        return state

    # -- metadata ----------------------------------------------------------------------------------------

    @property
    def n_bins(self) -> int:
        return int(self.offsets.shape[0]) - 1

    @property
    def bins(self) -> BinIndex:
        return BinIndex(self.offsets, self.t_edges)

    def _range(self, start: int, stop: int) -> tuple[int, int]:
        if not (
            isinstance(start, int | np.integer)
            and isinstance(stop, int | np.integer)
            and 0 <= start <= stop <= self.n_bins
        ):
            raise input_error(
                str(self.path),
                "bins",
                f"0 <= start <= stop <= n_bins={self.n_bins}",
                f"start={start!r}, stop={stop!r}",
            )
        return int(start), int(stop)

    # -- reads ---------------------------------------------------------------------------------------------

    def _read(self, name: str, sel: slice) -> np.ndarray:
        try:
            f = self._h5()
            ds = self._datasets.get(name)
            if ds is None:  # h5py path lookups are slow: resolve each dataset once
                ds = self._datasets[name] = f[name]
            return ds[sel]
        except OSError as e:
            raise input_error(str(self.path), name, "a readable dataset", f"read failed ({e})") from e

    def _read_events(self, a: int, b: int) -> dict[str, np.ndarray]:
        return {k: self._read(f"events/{k}", slice(a, b)) for k in _EVENT_FIELDS}

    def read_bins(self, start: int, stop: int) -> list[Events]:
        """Events of bins ``start .. stop - 1``, one :class:`Events` per bin (views of one read)."""
        start, stop = self._range(start, stop)
        a, b = int(self.offsets[start]), int(self.offsets[stop])
        cols = self._read_events(a, b)
        cuts = (self.offsets[start : stop + 1] - a).tolist()
        t, x, y, p = cols["t"], cols["x"], cols["y"], cols["p"]
        return [Events(t[i:j], x[i:j], y[i:j], p[i:j]) for i, j in zip(cuts[:-1], cuts[1:], strict=True)]

    def read_raw_xy(self, start: int, stop: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Raw sensor pixels (x_raw, y_raw), uint16, of the events of bins ``start .. stop - 1``, per bin.

        Only for files with raw coordinates (:attr:`raw_remap` not None).
        """
        start, stop = self._range(start, stop)
        if self.raw_remap is None:
            raise input_error(str(self.path), "events/x_raw", "raw event coordinates", "missing")
        a, b = int(self.offsets[start]), int(self.offsets[stop])
        xr, yr = (self._read(f"events/{k}", slice(a, b)) for k in _RAW_FIELDS)
        cuts = (self.offsets[start : stop + 1] - a).tolist()
        return [(xr[i:j], yr[i:j]) for i, j in zip(cuts[:-1], cuts[1:], strict=True)]

    def read_gt(self, start: int, stop: int, fields: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """GT of bins ``start .. stop - 1``: the fields this file has (of ``fields``, default all), by name.

        ``depth`` (stop - start + 1, H, W) and ``cam_pose`` (stop - start + 1, 4, 4) at edges
        ``start .. stop``; ``rel_pose`` (stop - start, 6), ``flow`` / ``flow_bwd`` (stop - start, 2, H, W)
        of the bins. Values are checked finite (depth also >= 0).
        """
        start, stop = self._range(start, stop)
        if fields is not None and set(fields) - set(GT_FIELDS):
            unknown = sorted(set(fields) - set(GT_FIELDS))
            raise input_error(str(self.path), "gt", f"GT fields among {list(GT_FIELDS)}", unknown)
        out = {}
        for name in self.gt_fields if fields is None else [k for k in self.gt_fields if k in fields]:
            value = self._read(f"gt/{name}", slice(start, GT_SPECS[name].stop(stop)))
            _check_gt_values(str(self.path), name, value, start)
            out[name] = value
        return out

    def read_sequence(self) -> Sequence:
        """The whole file as an in-memory :class:`Sequence`."""
        ev = self._read_events(0, self.n_events)
        gt = self.read_gt(0, self.n_bins)
        return Sequence(
            events=Events(**ev),
            bins=self.bins,
            K=self.K.copy(),
            height=self.height,
            width=self.width,
            attrs=dict(self.attrs),
            **gt,
        )

    def __repr__(self) -> str:
        return (
            f"SequenceFile({str(self.path)!r}, n_bins={self.n_bins}, n_events={self.n_events}, "
            f"{self.height}x{self.width}, gt={list(self.gt_fields)})"
        )
