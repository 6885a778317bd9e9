"""What every real-data reader returns: a rectified camera and a streamed recording (docs/design.md §9.4).

A reader (``evdepth.data.sources.<kind>``) turns a dataset's files into :class:`Recording` values; the
converter (:mod:`evdepth.data.sources.convert`) streams each one into one sequence file of
:mod:`evdepth.data.format`. Conventions:

- raw pixels are the sensor's integer (x = column, y = row) coordinates, ``0 <= x < raw_width``;
- the **output image** is the rectified image after an optional crop and subsampling (the network's
  grid): ``height x width`` pixels with centres at integer coordinates and pinhole intrinsics ``K``;
- ``raw_to_rect[y, x]`` is the output-pixel (x, y) of raw pixel (x, y) (NaN where undefined), used to
  rectify events; ``rect_to_raw[v, u]`` is the raw-sensor (x, y) that output pixel (u, v) samples
  (NaN where undefined), used to remap count frames counted on raw pixels (``cv2.remap``);
- crops and subsampling are applied by :func:`crop_and_subsample` only, so K and both maps agree.
  Subsampling by ``s`` treats pixels as areas: output pixel u covers the rectified pixels
  ``s·u … s·u + s − 1`` of the crop (``u_out = (u_crop + 0.5) / s − 0.5``, as
  :func:`~evdepth.geometry.intrinsics.resize_intrinsics` with ``pixel_area=True``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from evdepth.checks import check_int
from evdepth.errors import input_error
from evdepth.geometry.intrinsics import crop_intrinsics, resize_intrinsics


@dataclass(frozen=True)
class CropBox:
    """A crop of the rectified image in pixels: rows ``top:bottom`` and columns ``left:right`` (exclusive)."""

    top: int
    left: int
    bottom: int
    right: int

    @property
    def height(self) -> int:
        return self.bottom - self.top

    @property
    def width(self) -> int:
        return self.right - self.left

    @staticmethod
    def from_config(value: object, height: int, width: int, source: str) -> CropBox:
        """A crop from a config list ``[top, left, bottom, right]`` (or null: the whole height x width image).

        Raises a clear error naming ``source`` unless ``0 <= top < bottom <= height`` and
        ``0 <= left < right <= width``.
        """
        if value is None:
            return CropBox(0, 0, height, width)
        if not isinstance(value, list | tuple) or len(value) != 4:
            raise input_error(source, "crop", "null or [top, left, bottom, right] in pixels", repr(value))
        top, left, bottom, right = (check_int(source, "crop", v) for v in value)
        if not (0 <= top < bottom <= height and 0 <= left < right <= width):
            expected = f"0 <= top < bottom <= {height} and 0 <= left < right <= {width}"
            raise input_error(source, "crop", expected, repr(list(value)))
        return CropBox(top, left, bottom, right)


@dataclass
class RectifiedCamera:
    """The rectified output camera of a recording and its maps to and from the raw sensor.

    Attributes:
        K: (3, 3) float64 pinhole intrinsics of the output image [px].
        height, width: output image size [px].
        raw_height, raw_width: sensor size [px].
        raw_to_rect: (raw_height, raw_width, 2) float32 output-pixel (x, y) of each raw pixel, NaN where
            undefined (outside the output image is allowed: such events are counted as outside).
        rect_to_raw: (height, width, 2) float32 raw-sensor (x, y) sampled by each output pixel, NaN where
            undefined.
        subsample: the output pixel is ``subsample x subsample`` rectified pixels (1 = none); count
            frames sum that block of raw counts before remapping (:mod:`evdepth.events.frames`).
    """

    K: np.ndarray
    height: int
    width: int
    raw_height: int
    raw_width: int
    raw_to_rect: np.ndarray
    rect_to_raw: np.ndarray
    subsample: int = 1

    def __post_init__(self) -> None:
        source = "RectifiedCamera"
        for name in ("height", "width", "raw_height", "raw_width", "subsample"):
            setattr(self, name, check_int(source, name, getattr(self, name), low=1))
        self.K = np.asarray(self.K, dtype=np.float64)
        if self.K.shape != (3, 3) or not np.all(np.isfinite(self.K)):
            raise input_error(source, "K", "a finite (3, 3) intrinsics matrix", f"shape {self.K.shape}")
        self.raw_to_rect = np.asarray(self.raw_to_rect, dtype=np.float32)
        self.rect_to_raw = np.asarray(self.rect_to_raw, dtype=np.float32)
        for name, shape in (
            ("raw_to_rect", (self.raw_height, self.raw_width, 2)),
            ("rect_to_raw", (self.height, self.width, 2)),
        ):
            if getattr(self, name).shape != shape:
                raise input_error(source, name, f"shape {shape}", getattr(self, name).shape)


def crop_and_subsample(camera: RectifiedCamera, crop: CropBox, subsample: int = 1) -> RectifiedCamera:
    """The camera of the ``crop`` of ``camera``'s output image, subsampled by ``subsample`` (see module).

    Args:
        camera: the rectified camera before cropping (usually ``subsample == 1``).
        crop: the crop, in pixels of ``camera``'s output image; its size must be divisible by ``subsample``.
        subsample: integer factor >= 1 (2: every 2 x 2 block of rectified pixels is one output pixel).

    Returns:
        A new camera: K shifted by the crop and scaled by ``1 / subsample`` (pixel-area convention),
        ``raw_to_rect`` shifted and scaled the same way, ``rect_to_raw`` sampled (bilinearly) at the new
        pixel centres, ``subsample`` multiplied.
    """
    source = "crop_and_subsample"
    s = check_int(source, "subsample", subsample, low=1)
    if not (0 <= crop.top < crop.bottom <= camera.height and 0 <= crop.left < crop.right <= camera.width):
        expected = f"a crop inside the {camera.height} x {camera.width} image"
        raise input_error(source, "crop", expected, crop)
    if crop.height % s or crop.width % s:
        raise input_error(
            source, "crop", f"a size divisible by subsample={s}", f"{crop.height} x {crop.width}"
        )
    K = resize_intrinsics(crop_intrinsics(camera.K, crop.left, crop.top), 1 / s, 1 / s, pixel_area=True)
    offset = np.array([crop.left, crop.top], dtype=np.float64)
    raw_to_rect = ((camera.raw_to_rect - offset + 0.5) / s - 0.5).astype(np.float32)
    height, width = crop.height // s, crop.width // s
    # Output pixel (u, v) is at crop coordinate s (u + 0.5) - 0.5, i.e. uncropped coordinate + offset.
    u = s * (np.arange(width, dtype=np.float32) + 0.5) - 0.5 + crop.left
    v = s * (np.arange(height, dtype=np.float32) + 0.5) - 0.5 + crop.top
    map_x, map_y = np.meshgrid(u, v)
    rect_to_raw = cv2.remap(
        camera.rect_to_raw,
        map_x,
        map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(float("nan"), float("nan")),
    )
    return replace(
        camera,
        K=K,
        height=height,
        width=width,
        raw_to_rect=raw_to_rect,
        rect_to_raw=rect_to_raw,
        subsample=camera.subsample * s,
    )


@dataclass
class EventChunk:
    """A time-ordered chunk of raw events, all arrays (N,).

    ``t`` float64 [s]; ``x``, ``y`` integer raw pixel coordinates; ``p`` int8 polarity in {-1, +1}.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    p: np.ndarray

    def __len__(self) -> int:
        return int(self.t.shape[0])


#: Microseconds per second: the event cameras' clock unit (integer µs; dividing, not multiplying by 1e-6,
#: gives the nearest float64 seconds).
MICROSECONDS_PER_SECOND = 1e6


def chunk_from_batches(batches: list[tuple[np.ndarray, ...]], t0_us: int) -> EventChunk:
    """One :class:`EventChunk` of decoded batches (t [µs], x, y, on: bool or 0/1); times [s] after
    ``t0_us``."""
    t, x, y, on = (np.concatenate(column) for column in zip(*batches, strict=True))
    return EventChunk(
        t=(t.astype(np.int64) - t0_us).astype(np.float64) / MICROSECONDS_PER_SECOND,
        x=x.astype(np.int64),
        y=y.astype(np.int64),
        p=np.where(on, 1, -1).astype(np.int8),
    )


@dataclass
class DepthFrame:
    """One GT depth map.

    ``t`` [s]; ``depth`` (height, width) float32 z-depth [m] on the output grid, 0 = invalid.
    """

    t: float
    depth: np.ndarray


@dataclass
class Recording:
    """One recording to convert into one sequence file.

    Attributes:
        name: short name (e.g. ``"outdoor_day2"``), used in logs and provenance.
        camera: the rectified output camera.
        t_start, t_end: the time span to convert [s]; events outside it are skipped and counted.
        events: returns a fresh iterator of :class:`EventChunk` (bounded size each) over the recording,
            time-ordered; called once per conversion.
        depth: returns an iterator of :class:`DepthFrame` (time-ordered), or None without GT depth.
        poses: (times (M,) [s], camera-to-world (M, 4, 4) float64), time-sorted, or None without poses.
        provenance: JSON-ready description (files, dataset, calibration, options) stored in the file.
        focal_baseline: stereo datasets: focal length [px] x baseline [m], disparity = focal_baseline / depth.
        events_source: the file the events come from, named in errors (default: ``name``).
        input_files: the files the recording reads; their sizes and modification times are part of the
            dataset cache key (default: every string value of ``provenance`` that names an existing file).
    """

    name: str
    camera: RectifiedCamera
    t_start: float
    t_end: float
    events: Callable[[], Iterator[EventChunk]]
    depth: Callable[[], Iterator[DepthFrame]] | None = None
    poses: tuple[np.ndarray, np.ndarray] | None = None
    provenance: dict = field(default_factory=dict)
    focal_baseline: float | None = None
    events_source: str = ""
    input_files: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.events_source:
            self.events_source = self.name
        if not self.input_files:
            values = [v for v in self.provenance.values() if isinstance(v, str)]
            self.input_files = tuple(sorted({v for v in values if os.path.isfile(v)}))
        if not (np.isfinite(self.t_start) and np.isfinite(self.t_end) and self.t_end > self.t_start):
            raise input_error(
                self.events_source,
                "t_start/t_end",
                "a finite span t_end > t_start [s]",
                (self.t_start, self.t_end),
            )


def check_event_times(
    source: str, t: np.ndarray, previous: int | None, first_event: int, max_gap: int | None = None
) -> None:
    """A clear error naming ``source`` and the event's index in the stream where integer timestamps ``t``
    (N,) [µs] go backwards (from ``previous``, the last timestamp of the chunk before, or None) or jump by
    more than ``max_gap`` µs (a decoder's unwrapping of a timestamp that went backwards, or an overflow)."""
    if not len(t):
        return
    steps = np.diff(t, prepend=t[0] if previous is None else previous)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        before = int(t[i - 1]) if i > 0 else previous
        found = f"{int(t[i])} after {before} at event {first_event + i}"
        raise input_error(source, "events.t", "non-decreasing timestamps [µs]", found)
    if max_gap is not None and np.any(steps > max_gap):
        i = int(np.argmax(steps > max_gap))
        before = int(t[i - 1]) if i > 0 else previous
        expected = (
            f"steps of at most {max_gap} µs between events (dataset.max_time_gap_s; a larger jump is a "
            "timestamp that went backwards or overflowed)"
        )
        raise input_error(
            source, "events.t", expected, f"{int(t[i])} after {before} at event {first_event + i}"
        )
