"""Partition a time-sorted event stream into fixed-time bins, optionally capped in event count."""

from __future__ import annotations

import numpy as np

from evdepth.errors import input_error
from evdepth.events.types import BinIndex


def bin_events(
    t: np.ndarray,
    bin_duration: float,
    cap: int | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
    source: str = "events",
) -> BinIndex:
    """Cut events into consecutive bins of ``bin_duration`` seconds (docs/design.md §2).

    Args:
        t: (N,) float64 timestamps in seconds, sorted non-decreasing.
        bin_duration: nominal bin length in seconds (> 0).
        cap: optional maximum number of events per bin. A bin that would hold more is ended early,
            right before its ``cap + 1``-th event, and the next bin starts at that event's timestamp
            with a full ``bin_duration``. Capping never drops events. Events sharing that timestamp
            all go to the next bin (the bin then holds fewer than ``cap``), so bins stay half-open;
            only if more than ``cap`` events share one timestamp is that group split, and the bin
            then ends at (and includes events at) that timestamp.
        t_start: start of the first bin (default: the first timestamp, or 0 if there are none).
        t_end: end of the covered span (default: just past the last event). All events must lie in
            ``[t_start, t_end)``; the bins cover it completely, the last one possibly shorter.
        source: name of the stream, used in error messages.

    Returns:
        A :class:`BinIndex` whose bins hold every event exactly once.
    """
    t = np.asarray(t, dtype=np.float64)
    if not bin_duration > 0:
        raise input_error(source, "bin_duration", "a positive number of seconds", bin_duration)
    if cap is not None and (int(cap) != cap or cap < 1):
        raise input_error(source, "bin_cap", "null or a positive integer", cap)
    if t.size and np.any(np.diff(t) < 0):
        raise input_error(source, "t", "timestamps sorted non-decreasing", "unsorted timestamps")
    start = float(t[0]) if (t_start is None and t.size) else float(t_start or 0.0)
    if t_end is None:
        # Just past the last event, so that it falls inside the half-open last bin.
        end = float(np.nextafter(t[-1], np.inf)) if t.size else start
    else:
        end = float(t_end)
    if t.size and (t[0] < start or t[-1] >= end):
        raise input_error(
            source, "t", f"timestamps in [t_start={start!r}, t_end={end!r})", f"[{t[0]!r}, {t[-1]!r}]"
        )

    offsets = [0]
    edges = [start]
    begin = 0
    # Edges closer than this to ``end`` are snapped to it, so float round-off never makes a sliver bin.
    snap = 1e-9 * bin_duration
    while end - edges[-1] > snap:
        nominal_end = edges[-1] + bin_duration
        if nominal_end > end - snap:
            nominal_end = end
        stop = int(np.searchsorted(t, nominal_end, side="left"))
        if cap is not None and stop - begin > cap:
            stop = begin + int(cap)
            # Split before the whole group of events tied with the first one left out, so the bin
            # stays half-open ([start, t[stop]) holds no event at t[stop]); impossible only when
            # more than ``cap`` events share one timestamp.
            tie_start = int(np.searchsorted(t, t[stop], side="left"))
            if tie_start > begin:
                stop = tie_start
            edge = float(t[stop])
        else:
            edge = nominal_end
        offsets.append(stop)
        edges.append(edge)
        begin = stop
    return BinIndex(np.asarray(offsets, dtype=np.int64), np.asarray(edges, dtype=np.float64))
