"""The validating reader of the sequence format (:mod:`evdepth.data.format`): :class:`SequenceFile`."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Literal

import h5py
import numpy as np

from evdepth.checks import check_int
from evdepth.data.format.schema import (
    EVENT_FIELDS,
    FORMAT_VERSION,
    INTERPOLATION_ATTR,
    LEGACY_INTERPOLATION,
    RAW_ATTRS,
    RAW_FIELDS,
    check_gt_values,
    check_index,
    check_size,
    scan_events,
    scan_raw,
)
from evdepth.errors import EvdepthInputError, input_error
from evdepth.events.frames import RawRemap
from evdepth.events.sequence import GT_FIELDS, GT_SPECS, Sequence
from evdepth.events.types import BinIndex, Events

# h5py handles a forked child inherited from its parent (see SequenceFile._h5); never used again.
_INHERITED_HANDLES: list[h5py.File] = []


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
            self.height, self.width = check_size(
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
            ev = {k: self._dataset(f, f"events/{k}", d, (n_ev,)) for k, d in EVENT_FIELDS.items()}
            self.offsets = np.asarray(self._dataset(f, "bins/offsets", np.int64, None)[()])
            self.t_edges = np.asarray(self._dataset(f, "bins/t_edges", np.float64, None)[()])
            check_index(source, self.offsets, self.t_edges, n_ev)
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
                scan_events(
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
                    scan_raw(source, f["events/x_raw"], f["events/y_raw"], self.raw_remap)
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
        has_xy = [k for k in RAW_FIELDS if k in f["events"]]
        has_map = "rect_to_raw" in f["calib"]
        if not has_xy and not has_map:
            return None
        for k, dtype in RAW_FIELDS.items():
            self._dataset(f, f"events/{k}", dtype, (n_ev,))
        ds = self._dataset(f, "calib/rect_to_raw", np.float32, (self.height, self.width, 2))
        sizes = {}
        for name in RAW_ATTRS:
            if name not in ds.attrs:
                raise input_error(source, f"calib/rect_to_raw.attrs/{name}", "an attribute", "missing")
            value = ds.attrs[name]
            sizes[name] = check_int(source, f"calib/rect_to_raw.attrs/{name}", value.item(), low=1)
        interpolation = ds.attrs.get(INTERPOLATION_ATTR, LEGACY_INTERPOLATION)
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
        return {k: self._read(f"events/{k}", slice(a, b)) for k in EVENT_FIELDS}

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
        xr, yr = (self._read(f"events/{k}", slice(a, b)) for k in RAW_FIELDS)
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
            check_gt_values(str(self.path), name, value, start)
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
