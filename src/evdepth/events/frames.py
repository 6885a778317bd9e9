"""The network's input per bin: a 2-channel event count frame (negative, positive), docs/design.md §2."""

from __future__ import annotations

import numpy as np

from evdepth.errors import input_error

NEGATIVE_CHANNEL = 0
POSITIVE_CHANNEL = 1


def nearest_pixel(v: np.ndarray, size: int, field: str, source: str = "events") -> np.ndarray:
    """Index of the nearest pixel centre for coordinates ``v`` along an axis of ``size`` pixels.

    Pixel centres are the integers 0 ... size-1. Rounding is half up (``floor(v + 0.5)``), and the
    index is clamped to [0, size-1]. Accepted coordinates are the open interval (-1, size): every
    coordinate closer than one pixel to the centre range. That interval holds both the sensor range
    [0, size) of :meth:`Events.validate` and its mirror under the left-right flip v -> size-1-v.

    Args:
        v: (N,) float coordinates in pixels.
        size: number of pixels along the axis.
        field: name of the coordinate ("x" or "y") for error messages.
        source: name of the event stream for error messages.

    Returns:
        (N,) int64 pixel indices in [0, size-1].
    """
    v = np.asarray(v, dtype=np.float64)
    bad = ~((v > -1.0) & (v < size))  # also catches NaN
    if np.any(bad):
        i = int(np.argmax(bad))
        raise input_error(
            source, field, f"coordinates in (-1, {size}) (sensor of {size} px)", f"{field}[{i}]={v[i]!r}"
        )
    return np.clip(np.floor(v + 0.5), 0, size - 1).astype(np.int64)


def count_frame(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, height: int, width: int, source: str = "count_frame"
) -> np.ndarray:
    """Count events per pixel and polarity.

    Each event is counted once at its nearest pixel (:func:`nearest_pixel`: round half up, clamped
    to the sensor; coordinates at or beyond one pixel outside the sensor raise).

    Args:
        x: (N,) column coordinates in pixels.
        y: (N,) row coordinates in pixels.
        p: (N,) polarity, -1 or +1 (any negative value counts as negative, positive as positive).
        height: H, sensor rows.
        width: W, sensor columns.
        source: name of the event stream for error messages.

    Returns:
        (2, H, W) float32 counts: channel 0 = negative events, channel 1 = positive events.

    Raises:
        EvdepthInputError: mismatched lengths, polarity 0 or NaN, out-of-sensor coordinates.
    """
    if int(height) != height or height < 1:
        raise input_error(source, "height", "a positive integer", height)
    if int(width) != width or width < 1:
        raise input_error(source, "width", "a positive integer", width)
    height, width = int(height), int(width)
    x = np.asarray(x)
    y = np.asarray(y)
    p = np.asarray(p)
    if x.ndim != 1:
        raise input_error(source, "x", "a 1-D array of coordinates", f"shape {x.shape}")
    n = x.shape[0]
    for name, arr in (("y", y), ("p", p)):
        if arr.ndim != 1 or arr.shape[0] != n:
            raise input_error(source, name, f"a 1-D array of length {n} like 'x'", f"shape {arr.shape}")
    p64 = p.astype(np.float64)
    bad_p = ~((p64 < 0) | (p64 > 0))
    if np.any(bad_p):
        i = int(np.argmax(bad_p))
        raise input_error(source, "p", "polarity -1 or +1", f"p[{i}]={p[i]!r}")
    col = nearest_pixel(x, width, "x", source)
    row = nearest_pixel(y, height, "y", source)
    channel = np.where(p64 > 0, POSITIVE_CHANNEL, NEGATIVE_CHANNEL)
    flat = (channel * height + row) * width + col
    counts = np.bincount(flat, minlength=2 * height * width)
    return counts.reshape(2, height, width).astype(np.float32)
