"""Writers of the sequence format (:mod:`evdepth.data.format`): a whole in-memory :class:`Sequence`
(:func:`write_sequence`) or a long recording streamed with bounded memory (:class:`SequenceWriter`)."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import h5py
import numpy as np

from evdepth.atomic import atomic_path
from evdepth.checks import check_int
from evdepth.data.format.schema import (
    COMPRESSIONS,
    EVENT_CHUNK,
    EVENT_FIELDS,
    FORMAT_VERSION,
    INTERPOLATION_ATTR,
    RAW_ATTRS,
    RAW_FIELDS,
    check_gt_values,
    check_index,
    check_size,
    scan_events,
    scan_raw,
)
from evdepth.disk_space import require_free_space
from evdepth.errors import EvdepthInputError, input_error
from evdepth.events.frames import RawRemap
from evdepth.events.sequence import GT_FIELDS, GT_SPECS, Sequence, gt_values


def write_sequence(path: str | os.PathLike, seq: Sequence, compression: str | None = None) -> Path:
    """Validate ``seq`` and write it to ``path`` in the layout of :mod:`evdepth.data.format`, atomically.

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
    if compression not in COMPRESSIONS:
        raise input_error(source, "compression", f"one of {list(COMPRESSIONS)}", repr(compression))
    height, width = check_size(source, seq.height, seq.width)
    ev, bins = seq.events, seq.bins
    n_ev = len(ev)
    for name in ("x", "y", "p"):
        if getattr(ev, name).shape != (n_ev,):
            found = getattr(ev, name).shape
            raise input_error(source, f"events/{name}", f"shape ({n_ev},) like events/t", found)
    check_index(source, bins.offsets, bins.t_edges, n_ev)
    scan_events(source, ev.t, ev.x, ev.y, ev.p, bins.offsets, bins.t_edges, height, width)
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
        check_gt_values(source, name, value, 0)
        gt[name] = value
    try:
        provenance = json.dumps(seq.attrs, sort_keys=True)
    except (TypeError, ValueError) as e:
        raise input_error(source, "attrs", "JSON-serialisable provenance attributes", e) from e

    opts = {} if compression is None else {"compression": compression}
    size = n_ev * sum(np.dtype(d).itemsize for d in EVENT_FIELDS.values()) + sum(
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
        for name, dtype in EVENT_FIELDS.items():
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
    """Stream a long recorded sequence into a file of the format with bounded memory, atomically.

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
        if compression not in COMPRESSIONS:
            raise input_error(self._source, "compression", f"one of {list(COMPRESSIONS)}", repr(compression))
        self.height, self.width = check_size(self._source, height, width)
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
        fields = {**EVENT_FIELDS, **(RAW_FIELDS if raw is not None else {})}
        for name, dtype in fields.items():
            g.create_dataset(
                name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(EVENT_CHUNK,), **self._opts
            )
        calib = self._f.create_group("calib")
        calib.create_dataset("K", data=K)
        if raw is not None:
            ds = calib.create_dataset("rect_to_raw", data=raw.rect_to_raw.astype(np.float32))
            for name in RAW_ATTRS:
                ds.attrs[name] = int(getattr(raw, name))
            ds.attrs[INTERPOLATION_ATTR] = raw.interpolation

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
            scan_events(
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
                scan_raw(self._source, cols["x_raw"], cols["y_raw"], self._raw)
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
        """The bin index (n + 1,) of all appended events (package docstring); no events may follow."""
        offsets = np.asarray(offsets, dtype=np.int64)
        t_edges = np.asarray(t_edges, dtype=np.float64)
        check_index(self._source, offsets, t_edges, self.n_events)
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
        check_gt_values(self._source, "depth", depth[None], edge)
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
        check_gt_values(self._source, name, value, 0)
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
