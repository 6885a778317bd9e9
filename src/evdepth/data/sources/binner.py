"""Bin an event stream arriving in chunks into exactly the bins of :func:`~evdepth.events.binning.bin_events`.

A recording is too long to hold its timestamps in memory, so :class:`StreamBinner` takes them chunk by
chunk and keeps only the events of the bin still open. Its result equals ``bin_events`` on the whole
stream (same ``bin_duration``, ``cap``, ``t_start``, ``t_end``): uniform bins from ``t_start``; a bin that
would hold more than ``cap`` events ends right before its ``cap + 1``-th event (before the whole group of
events tied with it, if possible) and the next bin starts at that event's time with a full duration.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from evdepth.checks import check_int, check_positive
from evdepth.errors import input_error
from evdepth.events.types import BinIndex

#: Memory [bytes] one bin costs while a recording converts, an upper estimate: its edge and offset in the
#: binner's lists (Python floats and ints), the final index arrays, and the GT poses of its edge.
BYTES_PER_BIN = 512


def available_memory() -> int | None:
    """Memory [bytes] the system can give a process now (Linux ``MemAvailable``: free memory plus the page
    cache it may reclaim), None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_bin_count(bin_duration: float, t_start: float, t_end: float, source: str) -> int:
    """The number of uniform bins of ``bin_duration`` [s] over ``[t_start, t_end)``, refused up front when
    their index would not fit the machine's available memory (a typo such as ``bin_duration=1e-9`` would
    otherwise grow memory until the machine runs out).

    Raises:
        EvdepthInputError: naming ``dataset.bin_duration``, the bin count, its memory and what is available.
    """
    bins = math.ceil(max(t_end - t_start, 0.0) / bin_duration)
    free = available_memory()
    if free is not None and bins * BYTES_PER_BIN > free:
        raise input_error(
            "dataset.bin_duration",
            "bin_duration",
            f"bins whose index fits the {free / 1e9:.1f} GB of available memory",
            f"{bin_duration!r} s: {bins:.3g} bins over the {t_end - t_start:.6g} s of {source} "
            f"(~{bins * BYTES_PER_BIN / 1e9:.3g} GB)",
        )
    return bins


class StreamBinner:
    """Incremental fixed-time (optionally capped) binning of a time-sorted stream.

    Args:
        bin_duration: nominal bin length [s] (> 0).
        cap: null or the maximum number of events per bin.
        t_start, t_end: the span [s] the bins cover; every event must lie in ``[t_start, t_end)``.
        source: the stream, named in errors.
    """

    def __init__(
        self, bin_duration: float, cap: int | None, t_start: float, t_end: float, source: str = "events"
    ) -> None:
        self.bin_duration = check_positive(source, "bin_duration", bin_duration)
        check_bin_count(self.bin_duration, float(t_start), float(t_end), source)
        self.cap = check_int(source, "bin_cap", cap, low=1, allow_none=True)
        self.source = source
        self.t_end = float(t_end)
        self._offsets = [0]
        self._edges = [float(t_start)]
        # Timestamps from the first event of the open bin (global index ``_base``) to the last one seen.
        self._buffer = np.zeros(0, dtype=np.float64)
        self._base = 0
        self._seen = 0
        # Edges closer than this to ``t_end`` are snapped to it (as bin_events does).
        self._snap = 1e-9 * self.bin_duration
        self._finished = False

    def _done(self) -> bool:
        return self.t_end - self._edges[-1] <= self._snap

    def add(self, t: np.ndarray) -> None:
        """Take the next chunk of timestamps (N,) [s], sorted and not before any earlier one."""
        if self._finished:
            raise input_error(self.source, "t", "events added before finish()", "a late chunk")
        t = np.asarray(t, dtype=np.float64)
        if t.size == 0:
            return
        if t[0] < self._edges[0] or t[-1] >= self.t_end:
            expected = f"timestamps in [t_start={self._edges[0]!r}, t_end={self.t_end!r})"
            raise input_error(self.source, "t", expected, f"[{t[0]!r}, {t[-1]!r}]")
        self._buffer = np.concatenate([self._buffer, t]) if self._buffer.size else t
        self._seen += t.size
        self._advance(final=False)

    def _advance(self, final: bool) -> None:
        """Close every bin whose end the events seen so far decide (all bins if ``final``)."""
        buf = self._buffer
        begin = self._offsets[-1] - self._base  # first event of the open bin, in ``buf``
        while not self._done():
            nominal_end = self._edges[-1] + self.bin_duration
            if nominal_end > self.t_end - self._snap:
                nominal_end = self.t_end
            stop = begin + int(np.searchsorted(buf[begin:], nominal_end, side="left"))
            if self.cap is not None and stop - begin > self.cap:
                stop = begin + self.cap
                tie_start = begin + int(np.searchsorted(buf[begin:], buf[stop], side="left"))
                if tie_start > begin:
                    stop = tie_start
                edge = float(buf[stop])
            elif stop < buf.size or final:
                edge = nominal_end
            else:
                break  # the open bin may still receive events
            self._offsets.append(self._base + stop)
            self._edges.append(edge)
            begin = stop
        self._buffer = buf[begin:].copy() if begin else buf
        self._base += begin

    def finish(self) -> BinIndex:
        """Close the remaining bins up to ``t_end`` and return the bin index of the whole stream."""
        if not self._finished:
            self._advance(final=True)
            self._finished = True
        return BinIndex(np.asarray(self._offsets, dtype=np.int64), np.asarray(self._edges, dtype=np.float64))

    @property
    def edges_so_far(self) -> int:
        """Number of bin edges decided so far (grows as chunks arrive)."""
        return len(self._edges)
