"""Time inside a bin: the empty-bin rule and the normalised time tau (docs/design.md §2).

Inside a bin, time is normalised by the bin's first and last event,
``tau = (t - t_first) / (t_last - t_first)`` in [0, 1], and an event of bin i has bin time
``z = i + tau``. A bin with fewer than ``min_events`` events, or whose first and last events share
one timestamp, is *empty*: it contributes no events and a zero frame.
"""

from __future__ import annotations

import numpy as np

from evdepth.errors import input_error

#: The default empty-bin threshold of docs/design.md §2: a bin with fewer events is empty.
MIN_EVENTS_PER_BIN = 10


def is_empty_bin(t: np.ndarray, min_events: int = MIN_EVENTS_PER_BIN) -> bool:
    """Whether a bin with timestamps ``t`` is empty under the rule of docs/design.md §2.

    Args:
        t: (N,) timestamps of the bin's events in seconds, sorted non-decreasing.
        min_events: a bin with fewer events than this is empty (docs/design.md §2).

    Returns:
        True if ``N < min_events`` or ``t_last == t_first`` (which includes N <= 1).
    """
    t = np.asarray(t)
    if t.ndim != 1:
        raise input_error("bin", "t", "a 1-D array of timestamps", f"shape {t.shape}")
    if int(min_events) != min_events or min_events < 0:
        raise input_error("bin", "min_events", "a non-negative integer", min_events)
    n = int(t.shape[0])
    return n < min_events or n == 0 or bool(t[-1] == t[0])


def normalised_time(t: np.ndarray) -> np.ndarray:
    """Normalised time ``tau = (t - t_first) / (t_last - t_first)`` of the events of one bin.

    Args:
        t: (N,) timestamps in seconds, sorted non-decreasing, with ``t_last > t_first``
            (a bin with ``t_last == t_first`` is empty; check :func:`is_empty_bin` first).

    Returns:
        (N,) float64 tau in [0, 1]; the first event has tau = 0 and the last tau = 1 exactly.
        N = 0 gives an empty array.

    Raises:
        EvdepthInputError: if ``t`` is not 1-D, not finite, not sorted, or spans no time.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1:
        raise input_error("bin", "t", "a 1-D array of timestamps", f"shape {t.shape}")
    if t.shape[0] == 0:
        return np.zeros(0, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise input_error("bin", "t", "finite timestamps", "NaN or inf")
    if np.any(np.diff(t) < 0):
        raise input_error("bin", "t", "timestamps sorted non-decreasing", "unsorted timestamps")
    span = t[-1] - t[0]
    if not span > 0:
        raise input_error(
            "bin",
            "t",
            "t_last > t_first (a bin with t_last == t_first is empty)",
            f"all {t.shape[0]} events at t={t[0]!r}",
        )
    # Correctly rounded division of (t - t0) <= span never exceeds 1, so no clipping is needed.
    return (t - t[0]) / span
