"""DSEC reader (Gehrig et al., RA-L 2021): the left event camera with its disparity ground truth.

Layout of one sequence folder ``<root>/<split folder>/<seq>/`` (as the DSEC archives unpack):

- ``events/left/events.h5``: ``events/{p,t,x,y}`` (uint8 0/1, uint32 µs after ``t_offset``, uint16
  column, uint16 row), ``ms_to_idx`` (uint64: index of the first event at or after each millisecond),
  ``t_offset`` (int64 µs, scalar); Blosc-compressed (``hdf5plugin``).
- ``events/left/rectify_map.h5``: ``rectify_map`` float32 (480, 640, 2), the rectified (x, y) in
  ``camRect0`` of each raw pixel, indexed [row, column].
- ``calibration/cam_to_cam.yaml``: ``intrinsics.cam0`` (raw, radtan), ``intrinsics.camRect0``
  (rectified K), ``extrinsics.R_rect0``, ``disparity_to_depth.cams_03`` (OpenCV Q).
- ``disparity/event/*.png`` (optional, absent in test sequences): uint16 disparity × 256 in ``camRect0``
  pixels, 0 = invalid; the sorted names pair with the lines of ``disparity/timestamps.txt`` (µs, the
  clock of ``t + t_offset``).

Times become seconds: ``(t + t_offset) · 1e-6``. Depth = f·b / disparity with f·b = ``Q[2,3] / Q[3,2]``
[px·m] of ``cams_03`` (the event-camera stereo pair). The rectify map is the raw → rectified map of the
camera; its inverse (the rectified → raw map for remapping count frames) comes from the radtan model
with ``R_rect0`` and the ``camRect0`` matrix (:mod:`evdepth.geometry.distortion`).
"""

from __future__ import annotations

import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter DSEC files are compressed with)
import numpy as np

from evdepth.checks import check_int
from evdepth.data.sources.recording import DepthFrame, EventChunk, Recording, RectifiedCamera
from evdepth.data.sources.sequence_lists import check_folder, dataset_root, sequence_lists
from evdepth.data.sources.text_files import read_yaml
from evdepth.errors import input_error
from evdepth.geometry.distortion import DistortedCamera, rectification_maps

EVENTS_FILE = Path("events") / "left" / "events.h5"
RECTIFY_MAP_FILE = Path("events") / "left" / "rectify_map.h5"
CALIBRATION_FILE = Path("calibration") / "cam_to_cam.yaml"
DISPARITY_FOLDER = Path("disparity") / "event"
DISPARITY_TIMESTAMPS_FILE = Path("disparity") / "timestamps.txt"
#: DSEC stores disparity as uint16 PNGs of disparity × 256 (0 = no ground truth).
DISPARITY_SCALE = 256.0
#: Timestamps are integer µs; dividing (not multiplying by 1e-6) gives the nearest float64 seconds.
MICROSECONDS_PER_SECOND = 1e6
RAW_CAMERA = "cam0"
RECTIFIED_CAMERA = "camRect0"
RECTIFICATION = "R_rect0"
STEREO_PAIR = "cams_03"


@dataclass(frozen=True)
class DsecCalibration:
    """The left event camera of one ``cam_to_cam.yaml``.

    ``K_raw`` (3, 3) and ``distortion`` (4,) (radtan k1, k2, p1, p2) of the raw sensor ``cam0`` of
    ``raw_height`` × ``raw_width`` px; ``R_rect`` (3, 3), the rotation from the cam0 frame into the
    rectified frame; ``K_rect`` (3, 3), the intrinsics of ``camRect0`` (``rect_height`` × ``rect_width``);
    ``focal_baseline`` [px·m], f·b of the event stereo pair (depth = f·b / disparity).
    """

    K_raw: np.ndarray
    distortion: np.ndarray
    R_rect: np.ndarray
    K_rect: np.ndarray
    raw_height: int
    raw_width: int
    rect_height: int
    rect_width: int
    focal_baseline: float


def _require(mapping: object, key: str, source: Path, field: str) -> object:
    if not isinstance(mapping, dict) or key not in mapping:
        raise input_error(str(source), field, "a key of the DSEC calibration layout", "it is missing")
    return mapping[key]


def _matrix(value: object, shape: tuple[int, ...], source: Path, field: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise input_error(str(source), field, f"a numeric array of shape {shape}", repr(value)) from None
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise input_error(str(source), field, f"a finite numeric array of shape {shape}", array.shape)
    return array


def _pinhole(camera: dict, source: Path, name: str) -> tuple[np.ndarray, int, int]:
    """K (3, 3) and (height, width) of one ``intrinsics.<name>`` entry."""
    fx, fy, cx, cy = _matrix(
        _require(camera, "camera_matrix", source, f"intrinsics.{name}.camera_matrix"),
        (4,),
        source,
        f"intrinsics.{name}.camera_matrix",
    )
    field = f"intrinsics.{name}.resolution"
    resolution = _matrix(_require(camera, "resolution", source, field), (2,), source, field)
    if np.any(resolution < 1) or np.any(resolution != np.round(resolution)):
        raise input_error(
            str(source), field, "[width, height]: whole numbers of pixels >= 1", resolution.tolist()
        )
    width, height = (int(v) for v in resolution)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return K, height, width


def read_calibration(path: Path) -> DsecCalibration:
    """Parse a DSEC ``cam_to_cam.yaml`` into the left event camera's :class:`DsecCalibration`.

    Raises :class:`~evdepth.errors.EvdepthInputError` naming the file and the key when a key is
    missing, the raw camera is not a radtan pinhole, or Q does not describe a rectified stereo pair.
    """
    path = Path(path)
    doc = read_yaml(path, "DSEC calibration file cam_to_cam.yaml")
    intrinsics = _require(doc, "intrinsics", path, "intrinsics")
    raw = _require(intrinsics, RAW_CAMERA, path, f"intrinsics.{RAW_CAMERA}")
    rect = _require(intrinsics, RECTIFIED_CAMERA, path, f"intrinsics.{RECTIFIED_CAMERA}")
    for key, expected in (("camera_model", "pinhole"), ("distortion_model", "radtan")):
        found = _require(raw, key, path, f"intrinsics.{RAW_CAMERA}.{key}")
        if found != expected:
            raise input_error(str(path), f"intrinsics.{RAW_CAMERA}.{key}", repr(expected), repr(found))
    K_raw, raw_height, raw_width = _pinhole(raw, path, RAW_CAMERA)
    K_rect, rect_height, rect_width = _pinhole(rect, path, RECTIFIED_CAMERA)
    distortion = _matrix(
        _require(raw, "distortion_coeffs", path, f"intrinsics.{RAW_CAMERA}.distortion_coeffs"),
        (4,),
        path,
        f"intrinsics.{RAW_CAMERA}.distortion_coeffs",
    )
    extrinsics = _require(doc, "extrinsics", path, "extrinsics")
    R_rect = _matrix(
        _require(extrinsics, RECTIFICATION, path, f"extrinsics.{RECTIFICATION}"),
        (3, 3),
        path,
        f"extrinsics.{RECTIFICATION}",
    )
    disparity_to_depth = _require(doc, "disparity_to_depth", path, "disparity_to_depth")
    field = f"disparity_to_depth.{STEREO_PAIR}"
    Q = _matrix(_require(disparity_to_depth, STEREO_PAIR, path, field), (4, 4), path, field)
    return DsecCalibration(
        K_raw=K_raw,
        distortion=distortion,
        R_rect=R_rect,
        K_rect=K_rect,
        raw_height=raw_height,
        raw_width=raw_width,
        rect_height=rect_height,
        rect_width=rect_width,
        focal_baseline=focal_baseline_from_q(Q, K_rect[0, 0], path, field),
    )


def focal_baseline_from_q(Q: np.ndarray, fx_rect: float, source: Path, field: str) -> float:
    """f·b [px·m] of an OpenCV disparity-to-depth matrix Q (4, 4): ``|Q[2,3] / Q[3,2]|``.

    OpenCV's Q maps (x, y, d, 1) to (X, Y, Z, W) with Z = Q[2,3] = f and W = Q[3,2]·d = d / b, so
    depth Z/W = f·b / d. ``Q[2,3]`` must be the rectified focal length ``fx_rect`` (relative 1e-6).
    """
    f, inverse_baseline = float(Q[2, 3]), float(Q[3, 2])
    if inverse_baseline == 0.0 or not np.isclose(abs(f), fx_rect, rtol=1e-6):
        expected = f"Q[2,3] = the rectified focal length {fx_rect} and Q[3,2] = 1/baseline != 0"
        raise input_error(str(source), field, expected, f"Q[2,3] = {f}, Q[3,2] = {inverse_baseline}")
    focal_baseline = abs(f / inverse_baseline)
    # Depth f·b / d over DSEC's disparities (1/256 .. 256 px) must be a positive float32, as the GT is stored.
    float32 = np.finfo(np.float32)
    deepest, nearest = focal_baseline * DISPARITY_SCALE, focal_baseline / DISPARITY_SCALE
    if not (deepest <= float32.max and nearest >= float32.tiny):
        expected = "f·b = |Q[2,3] / Q[3,2]| giving finite positive depths over DSEC's disparities [px·m]"
        raise input_error(str(source), field, expected, f"f·b = {focal_baseline!r}")
    return focal_baseline


def read_rectify_map(path: Path, raw_height: int, raw_width: int) -> np.ndarray:
    """The ``rectify_map`` of a ``rectify_map.h5``: float32 (raw_height, raw_width, 2), rectified (x, y)
    of each raw pixel (row, column). A map of another size is a calibration for another sensor."""
    path = Path(path)
    with _open_h5(path) as f:
        if "rectify_map" not in f:
            raise input_error(str(path), "rectify_map", "a dataset of the DSEC rectify-map layout", "missing")
        dataset = f["rectify_map"]
        if dataset.shape != (raw_height, raw_width, 2):
            expected = f"shape ({raw_height}, {raw_width}, 2) (the resolution of {RAW_CAMERA})"
            raise input_error(str(path), "rectify_map", expected, dataset.shape)
        return np.asarray(dataset[...], dtype=np.float32)


def _open_h5(path: Path) -> h5py.File:
    if not path.is_file():
        raise input_error(str(path), path.name, "an existing HDF5 file", "no such file")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise input_error(str(path), path.name, "a readable (complete) HDF5 file", str(error)) from None


@dataclass(frozen=True)
class DsecEventFileInfo:
    """Summary of one ``events.h5``: ``n_events``; ``t_offset_us`` (int64 µs); ``t_first_us`` and
    ``t_last_us``, the first and last event times [µs] including the offset."""

    n_events: int
    t_offset_us: int
    t_first_us: int
    t_last_us: int


def _event_datasets(f: h5py.File, path: Path) -> dict[str, h5py.Dataset]:
    datasets = {}
    for name in ("t", "x", "y", "p"):
        key = f"events/{name}"
        if key not in f:
            raise input_error(str(path), key, "a dataset of the DSEC events layout", "missing")
        datasets[name] = f[key]
    n = datasets["t"].shape[0]
    for name, dataset in datasets.items():
        if dataset.shape != (n,):
            raise input_error(str(path), f"events/{name}", f"shape ({n},) like events/t", dataset.shape)
    for name, dataset in datasets.items():  # a float t or x would be truncated (a NaN t read as -2^63)
        if dataset.dtype.kind not in "iu":
            expected = "integers (µs timestamps, pixel coordinates, polarity 0/1), as DSEC stores them"
            raise input_error(str(path), f"events/{name}", expected, f"dtype {dataset.dtype}")
    for key in ("ms_to_idx", "t_offset"):
        if key not in f:
            raise input_error(str(path), key, "a dataset of the DSEC events layout", "missing")
        if f[key].dtype.kind not in "iu" or f[key].size == 0:
            raise input_error(
                str(path), key, "non-empty integers", f"dtype {f[key].dtype}, {f[key].size} values"
            )
    return datasets


def read_event_file_info(path: Path) -> DsecEventFileInfo:
    """Check the layout of an ``events.h5`` and return its :class:`DsecEventFileInfo`."""
    path = Path(path)
    with _open_h5(path) as f:
        datasets = _event_datasets(f, path)
        n = datasets["t"].shape[0]
        if n == 0:
            raise input_error(str(path), "events/t", "at least one event", "none")
        t_offset = int(np.asarray(f["t_offset"][()]).reshape(-1)[0])
        ms_to_idx = f["ms_to_idx"]
        if ms_to_idx.ndim != 1 or ms_to_idx.shape[0] == 0 or int(ms_to_idx[-1]) > n:
            expected = f"a non-empty 1-d index of events <= {n}"
            raise input_error(str(path), "ms_to_idx", expected, f"shape {ms_to_idx.shape}")
        return DsecEventFileInfo(
            n_events=n,
            t_offset_us=t_offset,
            t_first_us=t_offset + int(datasets["t"][0]),
            t_last_us=t_offset + int(datasets["t"][n - 1]),
        )


def chunk_bounds(ms_to_idx: np.ndarray, n_events: int, chunk_events: int) -> list[tuple[int, int]]:
    """Event ranges [start, stop) covering 0 … n_events, cut at millisecond boundaries of ``ms_to_idx``.

    Each range holds whole milliseconds and at most ``chunk_events`` events, except a single millisecond
    with more events than that, which is cut by count. No event is left out.
    """
    boundaries = np.unique(np.concatenate([[0], np.asarray(ms_to_idx, dtype=np.int64), [n_events]]))
    boundaries = boundaries[(boundaries >= 0) & (boundaries <= n_events)]
    bounds, start = [], 0
    while start < n_events:
        limit = start + chunk_events
        stop = int(boundaries[np.searchsorted(boundaries, limit, side="right") - 1])
        if stop <= start:
            stop = min(limit, n_events)
        bounds.append((start, stop))
        start = stop
    return bounds


def iter_events(path: Path, chunk_events: int, raw_height: int, raw_width: int) -> Iterator[EventChunk]:
    """Stream the events of an ``events.h5`` in chunks of at most ``chunk_events`` (see
    :func:`chunk_bounds`), times in seconds including ``t_offset``, polarity 0/1 → −1/+1.

    Raises :class:`~evdepth.errors.EvdepthInputError` naming the file, the field and the event index
    when timestamps go backwards, a coordinate lies outside the raw sensor or a polarity is not 0/1.
    """
    path = Path(path)
    with _open_h5(path) as f:
        datasets = _event_datasets(f, path)
        n = datasets["t"].shape[0]
        t_offset = int(np.asarray(f["t_offset"][()]).reshape(-1)[0])
        ms_to_idx = np.asarray(f["ms_to_idx"][...], dtype=np.int64)
        previous_us = None
        for start, stop in chunk_bounds(ms_to_idx, n, chunk_events):
            t_us = np.asarray(datasets["t"][start:stop], dtype=np.int64)
            x = np.asarray(datasets["x"][start:stop], dtype=np.int64)
            y = np.asarray(datasets["y"][start:stop], dtype=np.int64)
            p = np.asarray(datasets["p"][start:stop])
            _check_chunk(path, start, t_us, previous_us, x, y, p, raw_height, raw_width)
            previous_us = int(t_us[-1])
            t = (t_us + t_offset).astype(np.float64) / MICROSECONDS_PER_SECOND
            yield EventChunk(t=t, x=x, y=y, p=np.where(p > 0, 1, -1).astype(np.int8))


def _check_chunk(
    path: Path,
    start: int,
    t_us: np.ndarray,
    previous_us: int | None,
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    raw_height: int,
    raw_width: int,
) -> None:
    steps = np.diff(t_us, prepend=t_us[0] if previous_us is None else previous_us)
    if np.any(steps < 0):
        i = int(np.argmax(steps < 0))
        before = int(t_us[i - 1]) if i > 0 else previous_us
        expected = "non-decreasing timestamps [µs]"
        raise input_error(
            str(path), "events/t", expected, f"{int(t_us[i])} after {before} at event {start + i}"
        )
    for name, values, size in (("x", x, raw_width), ("y", y, raw_height)):
        bad = (values < 0) | (values >= size)
        if np.any(bad):
            i = int(np.argmax(bad))
            expected = f"raw pixel coordinates in [0, {size})"
            raise input_error(str(path), f"events/{name}", expected, f"{int(values[i])} at event {start + i}")
    bad = (p != 0) & (p != 1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise input_error(str(path), "events/p", "polarity 0 or 1", f"{p[i]} at event {start + i}")


def read_disparity_timestamps(path: Path) -> np.ndarray:
    """The µs timestamps (int64 (M,), one per line, increasing) of a ``disparity/timestamps.txt``."""
    path = Path(path)
    if not path.is_file():
        raise input_error(str(path), "timestamps.txt", "an existing DSEC disparity timestamp file", "missing")
    try:
        stamps = np.loadtxt(path, dtype=np.int64, comments="#", ndmin=1)
    except ValueError as error:
        raise input_error(str(path), "timestamps", "one integer µs timestamp per line", str(error)) from None
    if stamps.ndim != 1 or np.any(np.diff(stamps) <= 0):
        raise input_error(str(path), "timestamps", "one increasing µs timestamp per line", stamps.shape)
    return stamps


def _file_kind(path: Path) -> str:
    """What ``path`` is, in words (for an error about a path that is not a regular file)."""
    try:
        mode = path.stat().st_mode
    except OSError as error:
        return f"unreadable ({error.strerror})"
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISDIR, "a folder"), (stat.S_ISSOCK, "a socket"))
    kinds += ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def require_regular_file(path: Path, field: str, expected: str) -> Path:
    """``path`` if it is a regular file (or a link to one); else a clear error naming it and what it is.
    Opening a FIFO would block for ever (``cv2.imread`` waits for a writer), a device would read for ever."""
    if not path.is_file():
        raise input_error(str(path), field, expected, _file_kind(path))
    return path


def disparity_frames(sequence: Path) -> list[tuple[int, Path]]:
    """(timestamp [µs], PNG path) of every disparity map of a sequence folder, in time order; [] when
    the sequence has no ``disparity/event`` folder (test sequences). The sorted PNG names pair with the
    lines of ``disparity/timestamps.txt``; different counts are an error, and so is a PNG name that is not a
    regular file (a FIFO would block the reader for ever)."""
    folder = Path(sequence) / DISPARITY_FOLDER
    if not folder.is_dir():
        return []
    pngs = [require_regular_file(png, "disparity", "a PNG file") for png in sorted(folder.glob("*.png"))]
    stamps_path = Path(sequence) / DISPARITY_TIMESTAMPS_FILE
    stamps = read_disparity_timestamps(stamps_path)
    if len(stamps) != len(pngs):
        expected = f"one timestamp per PNG of {folder} ({len(pngs)})"
        raise input_error(str(stamps_path), "timestamps", expected, f"{len(stamps)} lines")
    return [(int(t), png) for t, png in zip(stamps, pngs, strict=True)]


def read_disparity(path: Path, height: int, width: int) -> np.ndarray:
    """Disparity [px] float32 (height, width) of a DSEC uint16 PNG (value / 256), 0 = invalid."""
    image = cv2.imread(str(require_regular_file(Path(path), "disparity", "a PNG file")), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise input_error(str(path), "disparity", "a readable PNG", "unreadable or missing")
    if image.dtype != np.uint16 or image.shape != (height, width):
        expected = f"a uint16 image of shape ({height}, {width})"
        raise input_error(str(path), "disparity", expected, f"{image.dtype} {image.shape}")
    return image.astype(np.float32) / np.float32(DISPARITY_SCALE)


def depth_from_disparity(disparity: np.ndarray, focal_baseline: float) -> np.ndarray:
    """z-depth [m] float32 (same shape) = f·b [px·m] / disparity [px]; 0 where disparity is 0."""
    disparity = np.asarray(disparity, dtype=np.float32)
    depth = np.zeros_like(disparity)
    valid = disparity > 0
    depth[valid] = np.float32(focal_baseline) / disparity[valid]
    return depth


def camera_from_calibration(
    calibration: DsecCalibration, raw_to_rect: np.ndarray, source: str
) -> RectifiedCamera:
    """The rectified camera ``camRect0``: ``raw_to_rect`` from the DSEC rectify map (raw_height,
    raw_width, 2), ``rect_to_raw`` from the radtan model of ``cam0`` with ``R_rect0`` and ``K_rect``."""
    fx, fy, cx, cy = (
        calibration.K_raw[0, 0],
        calibration.K_raw[1, 1],
        calibration.K_raw[0, 2],
        calibration.K_raw[1, 2],
    )
    raw = DistortedCamera(
        fx=fx,
        fy=fy,
        cx=cx,
        cy=cy,
        model="radtan",
        coeffs=tuple(float(c) for c in calibration.distortion),
        width=calibration.raw_width,
        height=calibration.raw_height,
        source=f"{source}: intrinsics.{RAW_CAMERA}",
    )
    _, rect_to_raw = rectification_maps(
        raw, calibration.R_rect, calibration.K_rect, calibration.rect_height, calibration.rect_width
    )
    return RectifiedCamera(
        K=calibration.K_rect,
        height=calibration.rect_height,
        width=calibration.rect_width,
        raw_height=calibration.raw_height,
        raw_width=calibration.raw_width,
        raw_to_rect=raw_to_rect,
        rect_to_raw=rect_to_raw,
    )


def sequence_recording(folder: Path, cfg: dict) -> Recording:
    """The :class:`Recording` of one DSEC sequence folder (module docstring for the layout).

    ``cfg`` is the resolved ``dataset`` config: ``height``, ``width`` (the expected rectified size; a
    calibration for another resolution is an error) and ``chunk_events`` (events per HDF5 slice).
    Depth frames (when the folder has disparity GT) are f·b / disparity at the disparity timestamps.
    """
    folder = Path(folder)
    calibration_path = folder / CALIBRATION_FILE
    calibration = read_calibration(calibration_path)
    for key, found in (("height", calibration.rect_height), ("width", calibration.rect_width)):
        if found != cfg[key]:
            expected = f"the rectified {key} of dataset.{key} = {cfg[key]}"
            raise input_error(
                str(calibration_path), f"intrinsics.{RECTIFIED_CAMERA}.resolution", expected, found
            )
    rectify_path = folder / RECTIFY_MAP_FILE
    raw_to_rect = read_rectify_map(rectify_path, calibration.raw_height, calibration.raw_width)
    camera = camera_from_calibration(calibration, raw_to_rect, str(calibration_path))
    events_path = folder / EVENTS_FILE
    info = read_event_file_info(events_path)
    frames = disparity_frames(folder)
    chunk_events = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return iter_events(events_path, chunk_events, calibration.raw_height, calibration.raw_width)

    def depth() -> Iterator[DepthFrame]:
        for t_us, png in frames:
            disparity = read_disparity(png, calibration.rect_height, calibration.rect_width)
            yield DepthFrame(
                t=t_us / MICROSECONDS_PER_SECOND,
                depth=depth_from_disparity(disparity, calibration.focal_baseline),
            )

    return Recording(
        name=folder.name,
        camera=camera,
        t_start=info.t_first_us / MICROSECONDS_PER_SECOND,
        # One µs past the last event, so that the half-open span holds every event.
        t_end=(info.t_last_us + 1) / MICROSECONDS_PER_SECOND,
        events=events,
        depth=depth if frames else None,
        focal_baseline=calibration.focal_baseline,
        events_source=str(events_path),
        input_files=tuple(
            str(p)
            for p in (events_path, rectify_path, calibration_path, folder / DISPARITY_TIMESTAMPS_FILE)
            if p.is_file()
        ),
        provenance={
            "source": "dsec",
            "sequence": folder.name,
            "events": str(events_path),
            "rectify_map": str(rectify_path),
            "calibration": str(calibration_path),
            "camera": f"{RAW_CAMERA} rectified to {RECTIFIED_CAMERA}",
            "n_events": info.n_events,
            "t_offset_us": info.t_offset_us,
            "disparity_frames": len(frames),
            "focal_baseline": calibration.focal_baseline,
        },
    )


def _sequence_folder(cfg: dict, split: str, name: str) -> Path:
    return Path(cfg["root"]) / cfg["split_folders"][split] / name


def validate(cfg: dict) -> None:
    """Check a ``dataset=dsec`` config before any file is read: ``root`` an existing folder, every listed
    sequence folder present, ``split_folders`` naming a folder per split, ``chunk_events`` >= 1,
    ``height``/``width`` >= 1."""
    dataset_root(cfg, "the DSEC split folders")
    check_int("dataset.chunk_events", "chunk_events", cfg.get("chunk_events"), low=1)
    for key in ("height", "width"):
        check_int(f"dataset.{key}", key, cfg.get(key), low=1)
    folders = cfg.get("split_folders")
    for split, names in sequence_lists(cfg).items():
        if names and (not isinstance(folders, dict) or not isinstance(folders.get(split), str)):
            raise input_error(
                "dataset.split_folders", split, "the folder (under root) of this split", repr(folders)
            )
        for name in names:
            check_folder(_sequence_folder(cfg, split, name), split, name)


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """(split, :class:`Recording`) of every sequence listed in ``dataset.sequences`` (train, val, test)."""
    validate(cfg)
    return [
        (split, sequence_recording(_sequence_folder(cfg, split, name), cfg))
        for split, names in sequence_lists(cfg).items()
        for name in names
    ]
