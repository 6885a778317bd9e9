"""Structured event values shared by the whole framework.

Conventions (docs/design.md §2):
- ``t`` is in seconds (float64), sorted non-decreasing;
- ``x``, ``y`` are pixel coordinates (float32, column and row; float after rectification);
- ``p`` is the polarity in {-1, +1} (int8). Datasets that store 0/1 are converted at the reader.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.errors import input_error


@dataclass
class Events:
    """A flat list of N events, all arrays of shape (N,)."""

    t: np.ndarray  # float64 seconds
    x: np.ndarray  # float32 pixels (column)
    y: np.ndarray  # float32 pixels (row)
    p: np.ndarray  # int8, -1 or +1

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64)
        self.x = np.asarray(self.x, dtype=np.float32)
        self.y = np.asarray(self.y, dtype=np.float32)
        self.p = np.asarray(self.p, dtype=np.int8)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __getitem__(self, index: slice | np.ndarray) -> Events:
        return Events(self.t[index], self.x[index], self.y[index], self.p[index])

    @staticmethod
    def empty() -> Events:
        return Events(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))

    @staticmethod
    def concatenate(parts: list[Events]) -> Events:
        if not parts:
            return Events.empty()
        return Events(
            np.concatenate([e.t for e in parts]),
            np.concatenate([e.x for e in parts]),
            np.concatenate([e.y for e in parts]),
            np.concatenate([e.p for e in parts]),
        )

    def check_times(self, source: str = "events") -> int:
        """Raise :class:`~evdepth.errors.EvdepthInputError` unless x, y, p have the length of t and the
        timestamps are finite and sorted; returns N. ``source`` names the file or stream in the message."""
        n = len(self)
        for name in ("x", "y", "p"):
            if getattr(self, name).shape != (n,):
                raise input_error(source, name, f"shape ({n},) like 't'", getattr(self, name).shape)
        if n == 0:
            return 0
        if not np.all(np.isfinite(self.t)):
            raise input_error(source, "t", "finite timestamps", "NaN or inf")
        if np.any(np.diff(self.t) < 0):
            i = int(np.argmax(np.diff(self.t) < 0))
            raise input_error(
                source,
                "t",
                "timestamps sorted non-decreasing",
                f"t[{i}]={self.t[i]!r} > t[{i + 1}]={self.t[i + 1]!r}",
            )
        return n

    def validate(self, height: int, width: int, source: str = "events") -> None:
        """Raise :class:`~evdepth.errors.EvdepthInputError` unless the events are well formed.

        Checks equal lengths, finite sorted timestamps, polarity in {-1, +1} and coordinates in
        [0, width) x [0, height). ``source`` names the file or stream in the message.
        """
        if self.check_times(source) == 0:
            return
        bad_p = ~np.isin(self.p, (-1, 1))
        if np.any(bad_p):
            raise input_error(source, "p", "polarity -1 or +1", f"value {int(self.p[bad_p][0])}")
        for name, size in (("x", width), ("y", height)):
            v = getattr(self, name)
            bad = ~((v >= 0) & (v < size))
            if np.any(bad):
                i = int(np.argmax(bad))
                raise input_error(source, name, f"coordinates in [0, {size})", f"{name}[{i}]={v[i]!r}")


@dataclass
class BinIndex:
    """Partition of a time-sorted event list into consecutive bins.

    ``offsets`` (n_bins + 1,) int64: bin i holds events ``offsets[i] : offsets[i + 1]``.
    ``t_edges`` (n_bins + 1,) float64 seconds: bin i spans ``[t_edges[i], t_edges[i + 1])``.
    Fixed-time bins have ``t_edges[i + 1] - t_edges[i] == bin_duration`` unless a bin was ended
    early by the event cap. Every event lies in exactly one bin (none is ever dropped).
    """

    offsets: np.ndarray
    t_edges: np.ndarray

    def __post_init__(self) -> None:
        self.offsets = np.asarray(self.offsets, dtype=np.int64)
        self.t_edges = np.asarray(self.t_edges, dtype=np.float64)

    @property
    def n_bins(self) -> int:
        return int(self.offsets.shape[0]) - 1

    def counts(self) -> np.ndarray:
        """(n_bins,) int64 number of events in each bin."""
        return np.diff(self.offsets)
