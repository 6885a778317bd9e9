"""The network's input per bin: a 2-channel event count frame (negative, positive), docs/design.md §2.

:func:`count_frame` counts events at their nearest pixel (simulated or already-rectified data);
:class:`RawRemap` counts recorded events on raw sensor pixels and remaps the image onto the rectified
grid (real data, docs/design.md §9.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evdepth.errors import input_error

NEGATIVE_CHANNEL = 0
POSITIVE_CHANNEL = 1
# Where RawRemap sends output pixels without a raw pixel (NaN in rect_to_raw): far outside any sensor.
_OUTSIDE = -1.0e6
#: RawRemap's interpolations: name -> OpenCV flag. ``nearest`` keeps integer counts (the authors' remap).
REMAP_INTERPOLATIONS: dict[str, int] = {"nearest": cv2.INTER_NEAREST, "bilinear": cv2.INTER_LINEAR}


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


@dataclass
class RawRemap:
    """Count frames of rectified data the way the paper builds them: counted on raw pixels, then remapped.

    Rectified event coordinates are not on a pixel grid, so counting them at their nearest output pixel
    leaves line artefacts where the rectification stretches the image (some output pixels get no raw
    pixel, others two). Instead each bin's events are counted on the raw sensor grid (integer raw
    coordinates), and the count image is resampled onto the output grid with ``cv2.remap`` through
    ``rect_to_raw``: ``interpolation="nearest"`` takes the count of the raw pixel nearest to each sampled
    position (integer counts, the authors' ``cv2.INTER_NEAREST``; it also decides which output pixels hold
    events for the event-masked metrics), ``"bilinear"`` blends the four around it (OpenCV quantises the
    positions to 1/32 pixel, ``cv2.INTER_BITS``). With subsampling ``s`` an output pixel stands for an
    ``s x s`` block of rectified pixels, so the raw counts are first summed over ``s x s`` blocks (a box sum
    centred on the sampled position); for an undistorted camera this is exactly the count of the block.

    Attributes:
        rect_to_raw: (H, W, 2) float32 raw-sensor (x, y) [px] each output pixel samples; NaN = no raw pixel
            (the output pixel stays 0).
        raw_height, raw_width: sensor size [px].
        subsample: output pixel size in rectified pixels (1 = none).
        source: the file or stream, named in errors.
        interpolation: ``"nearest"`` or ``"bilinear"`` (:data:`REMAP_INTERPOLATIONS`).
    """

    rect_to_raw: np.ndarray
    raw_height: int
    raw_width: int
    subsample: int = 1
    source: str = "raw remap"
    interpolation: str = "bilinear"

    def __post_init__(self) -> None:
        self.rect_to_raw = np.asarray(self.rect_to_raw, dtype=np.float32)
        if self.rect_to_raw.ndim != 3 or self.rect_to_raw.shape[2] != 2:
            raise input_error(self.source, "rect_to_raw", "shape (H, W, 2)", self.rect_to_raw.shape)
        for name in ("raw_height", "raw_width", "subsample"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise input_error(self.source, name, "a positive integer", repr(value))
            setattr(self, name, int(value))
        if self.interpolation not in REMAP_INTERPOLATIONS:
            expected = f"one of {sorted(REMAP_INTERPOLATIONS)}"
            raise input_error(self.source, "interpolation", expected, repr(self.interpolation))
        # Box sums of s x s blocks are anchored at their top-left raw pixel, i.e. centred (s - 1) / 2 later.
        grid = self.rect_to_raw - 0.5 * (self.subsample - 1)
        # NaN becomes a position far outside the sensor: remap's constant border then gives 0 there.
        self._grid = np.where(np.isfinite(grid), grid, _OUTSIDE).astype(np.float32)

    @property
    def height(self) -> int:
        return int(self.rect_to_raw.shape[0])

    @property
    def width(self) -> int:
        return int(self.rect_to_raw.shape[1])

    def count_frame(self, x_raw: np.ndarray, y_raw: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The (2, H, W) float32 remapped count frame (negative, positive) of events at raw pixels.

        Args:
            x_raw, y_raw: (N,) integer raw pixel coordinates, in [0, raw_width) and [0, raw_height).
            p: (N,) polarity, -1 or +1.
        """
        x_raw, y_raw, p = np.asarray(x_raw), np.asarray(y_raw), np.asarray(p)
        n = x_raw.shape[0]
        for name, arr, size in (("x_raw", x_raw, self.raw_width), ("y_raw", y_raw, self.raw_height)):
            if arr.shape != (n,):
                raise input_error(self.source, name, f"shape ({n},) like x_raw", arr.shape)
            if n and not (int(arr.min()) >= 0 and int(arr.max()) < size):
                raise input_error(
                    self.source, name, f"raw pixels in [0, {size})", f"[{arr.min()}, {arr.max()}]"
                )
        if p.shape != (n,) or (n and not np.all((p == 1) | (p == -1))):
            raise input_error(self.source, "p", f"shape ({n},) of polarities -1 or +1", p.shape)
        channel = (p > 0).astype(np.int64)  # NEGATIVE_CHANNEL = 0, POSITIVE_CHANNEL = 1
        flat = (channel * self.raw_height + y_raw.astype(np.int64)) * self.raw_width + x_raw.astype(np.int64)
        counts = np.bincount(flat, minlength=2 * self.raw_height * self.raw_width).astype(np.float32)
        image = np.ascontiguousarray(counts.reshape(2, self.raw_height, self.raw_width).transpose(1, 2, 0))
        if self.subsample > 1:
            s = self.subsample
            image = cv2.boxFilter(
                image, -1, (s, s), anchor=(0, 0), normalize=False, borderType=cv2.BORDER_CONSTANT
            )
        out = cv2.remap(
            image,
            self._grid,
            None,
            interpolation=REMAP_INTERPOLATIONS[self.interpolation],
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
        return np.ascontiguousarray(out.transpose(2, 0, 1), dtype=np.float32)
