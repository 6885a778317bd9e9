"""MVSEC reader (Zhu et al., RA-L 2018): the left DAVIS346 events with rectified depth and pose GT.

Layout (as downloaded; each file is looked up in ``<root>`` and then in ``<root>/<scene>``, where the
scene is the sequence name without its trailing digits, e.g. ``outdoor_day`` for ``outdoor_day2``):

- ``<seq>_data.hdf5``: ``davis/left/events`` (N, 4) float64, columns x (column), y (row), t [s], p in
  {-1, +1}, time-sorted;
- ``<seq>_gt.hdf5``: ``davis/left/depth_image_rect`` (M, 260, 346) float32 z-depth [m] on the rectified
  grid (NaN = invalid) at ``davis/left/depth_image_rect_ts`` (M,) [s]; ``davis/left/pose`` (P, 4, 4) at
  ``davis/left/pose_ts`` (P,) [s];
- ``<scene>_calib/``: the Kalibr camchain ``camchain-imucam-<scene>.yaml`` (``cam0``: equidistant
  distortion, ``rectification_matrix``, ``projection_matrix``) and ``<scene>_left_x_map.txt``,
  ``<scene>_left_y_map.txt`` (260 rows x 346 values: the rectified x, resp. y, of each raw pixel).

The same sequences as published in ROS bags (``dataset.format: bag``; null: the format whose data file the
folder holds), beside the same ``<scene>_calib/`` folder:

- ``<seq>_data.bag``: ``/davis/left/events`` (``dvs_msgs/EventArray`` of the 346 x 260 sensor);
- ``<seq>_gt.bag``: ``/davis/left/depth_image_rect`` (``sensor_msgs/Image`` 32FC1 [m], 260 x 346) and
  ``/davis/left/pose`` (``geometry_msgs/PoseStamped``), the topics of ``dataset.bag_topics``.

The HDF5 files were written from these bags by the authors' tool (daniilidis-group/mvsec
tools/mvsec_simple_reader/mvsec_h5py.py with mvsec_reader.py): event t = ``ts.to_sec()``,
p = 2 · polarity − 1, pose times the header stamps, camera-to-world ``T_w_c`` from the position and
quaternion. The bag path reads them the same way (:func:`~evdepth.data.sources.rosbag.ros_seconds`), so
both formats give the same events and poses. Depth frames are stamped with the depth image's header stamp;
the HDF5's ``depth_image_rect_ts`` are the bag record times of the gt bag's ``/davis/left/camera_info``
messages (``ImageReader`` in mvsec_reader.py), equal where the gt bag was written at the header stamps (not
checked against a published bag: none is available offline).

Rectification: events through the dataset's own maps (the ``_x_map`` / ``_y_map`` files); count frames
remapped through the inverse map of the camchain's model (``cv2.fisheye.initUndistortRectifyMap`` with
R = ``rectification_matrix``, P = ``projection_matrix``); ``K_rect = projection_matrix[:, :3]``. The
rectified 260 x 346 image is cropped to ``dataset.crop`` ([top, left, bottom, right]); GT depth is cropped
the same way, NaN becomes 0 and the rows at and below ``dataset.gt_rows`` (output rows; null = none) are
zeroed; without a ``<seq>_gt.hdf5`` a sequence has no GT if ``dataset.require_gt`` is false (else an
error). GT poses are the left camera's, camera-to-world (``dataset.pose_convention``), turned into the
rectified camera's frame (``T_world_rect = T_world_cam · R_rectᵀ``). ``dataset.spans`` gives a sequence's
span to convert in seconds after its first event (default: all of it); a span ending after the last event
ends there, with a warning (no empty bins past the recording). Events are read
``dataset.chunk_events`` rows at a time, never the whole file.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from evdepth.checks import check_choice, check_int, check_number
from evdepth.data.sources import rosbag
from evdepth.data.sources.kalibr import read_kalibr_camera
from evdepth.data.sources.recording import (
    CropBox,
    DepthFrame,
    EventChunk,
    Recording,
    RectifiedCamera,
    crop_and_subsample,
)
from evdepth.data.sources.sequence_lists import (
    dataset_root,
    missing_sequence_error,
    present_sequences,
    sequence_lists,
)
from evdepth.errors import EvdepthInputError, input_error
from evdepth.geometry.distortion import rectification_maps

log = logging.getLogger(__name__)

EVENTS_KEY = "davis/left/events"
DEPTH_KEY = "davis/left/depth_image_rect"
DEPTH_TS_KEY = "davis/left/depth_image_rect_ts"
POSE_KEY = "davis/left/pose"
POSE_TS_KEY = "davis/left/pose_ts"
CAMERA = "cam0"
POSE_CONVENTIONS = ("camera_to_world", "world_to_camera")
_EVENT_COLUMNS = 4  # x, y, t, p
#: ``dataset.format`` -> the suffixes of a sequence's data and ground-truth files.
DATA_SUFFIXES = {"hdf5": "_data.hdf5", "bag": "_data.bag"}
GT_SUFFIXES = {"hdf5": "_gt.hdf5", "bag": "_gt.bag"}
FORMATS = tuple(DATA_SUFFIXES)
#: The keys of ``dataset.bag_topics``: the published bags' topics read by the bag path.
BAG_TOPIC_KEYS = ("events", "depth", "pose")


def scene_of(sequence: str) -> str:
    """The MVSEC scene of a sequence: its name without trailing digits (``outdoor_day2``: ``outdoor_day``)."""
    return re.sub(r"\d+$", "", sequence)


def _find(root: Path, sequence: str, name: str, what: str, folder: bool = False) -> Path:
    """``<root>/<name>`` or ``<root>/<scene>/<name>``; a clear error naming both places otherwise."""
    candidates = [root / name, root / scene_of(sequence) / name]
    for path in candidates:
        if path.is_dir() if folder else path.is_file():
            return path
    raise input_error(
        str(candidates[0]),
        name,
        f"an existing {what}",
        f"no such {'folder' if folder else 'file'} (also looked for {candidates[1]})",
    )


def _open_h5(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise input_error(str(path), "file", "a readable, complete HDF5 file", f"unreadable ({e})") from e


def _dataset(f: h5py.File, path: Path, key: str, ndim: int, tail: tuple[int, ...] = ()) -> h5py.Dataset:
    """Dataset ``key`` of the open file ``f`` with ``ndim`` dimensions ending in ``tail``."""
    ds = f.get(key)
    if not isinstance(ds, h5py.Dataset):
        raise input_error(str(path), key, "an HDF5 dataset", "missing")
    if ds.ndim != ndim or tuple(ds.shape[ndim - len(tail) :]) != tail:
        expected = f"a {ndim}-D array" + (f" of shape (..., {', '.join(map(str, tail))})" if tail else "")
        raise input_error(str(path), key, expected, f"shape {ds.shape}")
    if ds.dtype.kind not in "iuf":  # strings, compound records, ... would fail deep inside numpy
        raise input_error(str(path), key, "an array of numbers", f"dtype {ds.dtype}")
    return ds


def _read(ds: h5py.Dataset, path: Path, key: str, sel: slice | int) -> np.ndarray:
    """A slice of a dataset; a read failing inside HDF5 (truncated file) names the file and key."""
    try:
        return np.asarray(ds[sel])
    except OSError as e:
        raise input_error(str(path), key, "a readable dataset", f"read failed ({e})") from e


def _load_map(path: Path, raw_height: int, raw_width: int) -> np.ndarray:
    try:
        values = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as e:
        raise input_error(str(path), "map", "rows of numbers (one per raw pixel)", f"unreadable ({e})") from e
    if values.shape != (raw_height, raw_width):
        expected = f"{raw_height} rows x {raw_width} values (the raw sensor)"
        raise input_error(str(path), "map", expected, f"{values.shape[0]} x {values.shape[1]}")
    return values


def rectified_camera(root: Path, sequence: str, cfg: dict) -> tuple[RectifiedCamera, np.ndarray, dict]:
    """The cropped rectified camera of a sequence's scene, its rectification rotation R (3, 3) and the
    calibration files used (module docstring)."""
    scene = scene_of(sequence)
    calib = _find(root, sequence, f"{scene}_calib", "MVSEC calibration folder", folder=True)
    camchain = calib / f"camchain-imucam-{scene}.yaml"
    kalibr = read_kalibr_camera(camchain, CAMERA)
    raw = kalibr.camera
    raw_height, raw_width = cfg["raw_height"], cfg["raw_width"]
    if (raw.height, raw.width) != (raw_height, raw_width):
        expected = f"[{raw_width}, {raw_height}] (dataset.raw_width, dataset.raw_height)"
        raise input_error(str(camchain), f"{CAMERA}.resolution", expected, [raw.width, raw.height])
    for key, value in (
        ("rectification_matrix", kalibr.rectification),
        ("projection_matrix", kalibr.projection),
    ):
        if value is None:
            raise input_error(
                str(camchain), f"{CAMERA}.{key}", "the rectification of the left camera", "missing"
            )
    files = {"camchain": str(camchain)}
    maps = []
    for axis in ("x", "y"):
        path = calib / f"{scene}_left_{axis}_map.txt"
        if not path.is_file():
            raise input_error(
                str(path), f"{scene}_left_{axis}_map.txt", "an existing rectification map", "no such file"
            )
        maps.append(_load_map(path, raw_height, raw_width))
        files[f"{axis}_map"] = str(path)
    raw_to_rect = np.stack(maps, axis=-1).astype(np.float32)
    _, rect_to_raw = rectification_maps(raw, kalibr.rectification, kalibr.projection, raw_height, raw_width)
    full = RectifiedCamera(
        K=kalibr.projection[:, :3],
        height=raw_height,
        width=raw_width,
        raw_height=raw_height,
        raw_width=raw_width,
        raw_to_rect=raw_to_rect,
        rect_to_raw=rect_to_raw,
    )
    camera = crop_and_subsample(full, CropBox.from_config(cfg["crop"], raw_height, raw_width, "dataset.crop"))
    if (camera.height, camera.width) != (cfg["height"], cfg["width"]):
        expected = f"the output size dataset.height x dataset.width = {cfg['height']} x {cfg['width']}"
        raise input_error("dataset.crop", "crop", expected, f"{camera.height} x {camera.width}")
    return camera, kalibr.rectification, files


def _first_index_at(ds: h5py.Dataset, path: Path, t: float) -> int:
    """Index of the first event with time >= ``t`` (binary search on the time column, a few reads)."""
    lo, hi = 0, ds.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if float(_read(ds, path, EVENTS_KEY, mid)[2]) < t:
            lo = mid + 1
        else:
            hi = mid
    return lo


def iter_events(path: Path, start: int, stop: int, chunk: int) -> Iterator[EventChunk]:
    """Events ``start .. stop - 1`` of ``davis/left/events`` in chunks of ``chunk`` rows."""
    with _open_h5(path) as f:
        ds = _dataset(f, path, EVENTS_KEY, 2, (_EVENT_COLUMNS,))
        for a in range(start, stop, chunk):
            rows = _read(ds, path, EVENTS_KEY, slice(a, min(a + chunk, stop)))
            xy = rows[:, :2]
            if not np.all(np.isfinite(xy)) or np.any(xy != np.round(xy)):
                i = a + int(np.argmax(~np.isfinite(xy).all(axis=1) | np.any(xy != np.round(xy), axis=1)))
                raise input_error(
                    str(path), EVENTS_KEY, "integer pixel coordinates x, y", f"event {i}: {rows[i - a, :2]}"
                )
            p = rows[:, 3]
            bad = (p != 1) & (p != -1)
            if np.any(bad):
                i = a + int(np.argmax(bad))
                raise input_error(
                    str(path), EVENTS_KEY, "polarity -1 or +1 (column 3)", f"event {i}: p={p[i - a]!r}"
                )
            yield EventChunk(
                t=np.ascontiguousarray(rows[:, 2]),
                x=xy[:, 0].astype(np.int64),
                y=xy[:, 1].astype(np.int64),
                p=p.astype(np.int8),
            )


def iter_depth(path: Path, crop: CropBox, gt_rows: int | None) -> Iterator[DepthFrame]:
    """The GT depth frames of ``<seq>_gt.hdf5``, cropped, NaN -> 0, rows from ``gt_rows`` on zeroed."""
    with _open_h5(path) as f:
        depth = _dataset(f, path, DEPTH_KEY, 3)
        ts = _read(_dataset(f, path, DEPTH_TS_KEY, 1), path, DEPTH_TS_KEY, slice(None)).astype(np.float64)
        if ts.shape[0] != depth.shape[0]:
            raise input_error(
                str(path), DEPTH_TS_KEY, f"{depth.shape[0]} timestamps like {DEPTH_KEY}", ts.shape[0]
            )
        for k in range(depth.shape[0]):
            yield gt_depth_frame(float(ts[k]), _read(depth, path, DEPTH_KEY, k), crop, gt_rows)


def gt_depth_frame(t: float, image: np.ndarray, crop: CropBox, gt_rows: int | None) -> DepthFrame:
    """The :class:`DepthFrame` at ``t`` [s] of a rectified 260 x 346 depth image [m]: cropped, NaN and
    <= 0 -> 0, the output rows from ``gt_rows`` on zeroed."""
    frame = image[crop.top : crop.bottom, crop.left : crop.right]
    frame = np.where(np.isfinite(frame) & (frame > 0), frame, 0).astype(np.float32)
    if gt_rows is not None:
        frame[gt_rows:] = 0
    return DepthFrame(t=t, depth=frame)


def iter_bag_depth(path: Path, cfg: dict, crop: CropBox) -> Iterator[DepthFrame]:
    """The GT depth frames of ``<seq>_gt.bag`` (``dataset.bag_topics.depth``), as :func:`iter_depth`."""
    topic = cfg["bag_topics"]["depth"]
    for stamp, image in rosbag.depth_images(
        path, topic, cfg["raw_height"], cfg["raw_width"], "dataset.bag_topics.depth"
    ):
        yield gt_depth_frame(float(rosbag.ros_seconds(stamp)), image, crop, cfg.get("gt_rows"))


def _poses(path: Path, convention: str, R_rect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times (P,), camera-to-world (P, 4, 4)) of the rectified left camera."""
    with _open_h5(path) as f:
        poses = _read(_dataset(f, path, POSE_KEY, 3, (4, 4)), path, POSE_KEY, slice(None)).astype(np.float64)
        ts = _read(_dataset(f, path, POSE_TS_KEY, 1), path, POSE_TS_KEY, slice(None)).astype(np.float64)
    if ts.shape[0] != poses.shape[0]:
        raise input_error(str(path), POSE_TS_KEY, f"{poses.shape[0]} timestamps like {POSE_KEY}", ts.shape[0])
    return rectified_poses(ts, poses, convention, R_rect)


def rectified_poses(
    ts: np.ndarray, poses: np.ndarray, convention: str, R_rect: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(times (P,) [s], camera-to-world (P, 4, 4)) of the rectified left camera from the left camera's poses
    ``poses`` (P, 4, 4) stored under ``convention``."""
    if convention == "world_to_camera":
        poses = np.linalg.inv(poses)
    rect_from_cam = np.eye(4)
    rect_from_cam[:3, :3] = R_rect
    # X_world = T_world_cam X_cam and X_rect = R X_cam, so T_world_rect = T_world_cam R^T.
    return ts, poses @ rect_from_cam.T


def sequence_format(root: Path, sequence: str, cfg: dict) -> str:
    """``dataset.format``, or for null the one format (:data:`FORMATS`) whose data file the sequence has in
    ``root`` or its scene folder (an error naming both files where it has both, or neither)."""
    if cfg.get("format") is not None:
        return cfg["format"]
    folders = (root, root / scene_of(sequence))
    found = [f for f in FORMATS if any((d / f"{sequence}{DATA_SUFFIXES[f]}").is_file() for d in folders)]
    if len(found) == 1:
        return found[0]
    names = " or ".join(f"{sequence}{DATA_SUFFIXES[f]}" for f in FORMATS)
    if not found:
        raise input_error(str(root), sequence, f"a data file {names}", "none")
    raise input_error(
        str(root),
        "dataset.format",
        f"one of {names}, or dataset.format={'|'.join(FORMATS)} naming the one to read",
        "both files and dataset.format=null",
    )


def _span(sequence: str, cfg: dict, data_path: Path, t_first: float, t_last: float) -> tuple[float, float]:
    """[t_start, t_end) [s] of a sequence whose events run from ``t_first`` to ``t_last``: the span of
    ``dataset.spans`` after the first event (default: all of it), ending at the last event at the latest."""
    span = (cfg.get("spans") or {}).get(sequence)
    after_last = float(np.nextafter(t_last, np.inf))  # the half-open span then holds the last event
    if span is None:
        return t_first, after_last
    t_start, t_end = t_first + float(span[0]), t_first + float(span[1])
    if t_end > after_last:
        log.warning(
            "%s: dataset.spans.%s ends %.3f s after the first event, after the last event (%.3f s): "
            "the span ends at the last event",
            data_path,
            sequence,
            float(span[1]),
            t_last - t_first,
        )
        t_end = after_last
    if not t_start < t_end:
        raise _empty_span_error(sequence, t_first, t_last, span)
    return t_start, t_end


def _empty_span_error(sequence: str, t_first: float, t_last: float, span) -> Exception:
    return input_error(
        f"dataset.spans.{sequence}",
        sequence,
        f"a span holding events (the recording lasts {t_last - t_first:.3f} s)",
        repr(span),
    )


@dataclass(frozen=True)
class SpanEvents:
    """A sequence's events to convert: the first event's time ``t_first`` [s], the span [``t_start``,
    ``t_end``) [s] and ``events()``, a fresh iterator of its :class:`EventChunk` values."""

    t_first: float
    t_start: float
    t_end: float
    events: Callable[[], Iterator[EventChunk]]


def _hdf5_events(data_path: Path, sequence: str, cfg: dict) -> SpanEvents:
    """The span's events of a ``<seq>_data.hdf5``: its rows, the first found by binary search."""
    with _open_h5(data_path) as f:
        ds = _dataset(f, data_path, EVENTS_KEY, 2, (_EVENT_COLUMNS,))
        if ds.shape[0] == 0:
            raise input_error(str(data_path), EVENTS_KEY, "at least one event", "0 events")
        t_first = float(_read(ds, data_path, EVENTS_KEY, 0)[2])
        t_last = float(_read(ds, data_path, EVENTS_KEY, ds.shape[0] - 1)[2])
        if not t_last >= t_first:  # e.g. a dataset allocated larger than what was written (zero rows)
            raise input_error(
                str(data_path),
                EVENTS_KEY,
                f"time-sorted events over all {ds.shape[0]} rows",
                f"the last row's t = {t_last!r} s before the first's {t_first!r} s",
            )
        t_start, t_end = _span(sequence, cfg, data_path, t_first, t_last)
        start, stop = _first_index_at(ds, data_path, t_start), _first_index_at(ds, data_path, t_end)
    if stop <= start:
        raise _empty_span_error(sequence, t_first, t_last, (cfg.get("spans") or {}).get(sequence))
    chunk = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return iter_events(data_path, start, stop, chunk)

    return SpanEvents(t_first, t_start, t_end, events)


def _bag_events(data_path: Path, sequence: str, cfg: dict) -> SpanEvents:
    """The span's events of a ``<seq>_data.bag``: one pass counts and checks the events
    (:func:`~evdepth.data.sources.rosbag.scan_events`), the events stream the span's messages."""
    key = "dataset.bag_topics.events"
    topic = rosbag.event_topic(data_path, cfg["bag_topics"]["events"], key)
    if (topic.height, topic.width) != (cfg["raw_height"], cfg["raw_width"]):
        expected = (
            f"the {cfg['raw_width']} x {cfg['raw_height']} sensor (dataset.raw_width, dataset.raw_height)"
        )
        raise input_error(str(data_path), topic.topic, expected, f"{topic.width} x {topic.height}")
    scan = rosbag.scan_events(data_path, topic, None)
    t_first, t_last = (float(rosbag.ros_seconds(t)) for t in (scan.t_first_ns, scan.t_last_ns))
    t_start, t_end = _span(sequence, cfg, data_path, t_first, t_last)
    chunk = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return rosbag.iter_ros_time_events(data_path, topic, chunk, t_start, t_end)

    return SpanEvents(t_first, t_start, t_end, events)


def _bag_ground_truth(gt_path: Path, cfg: dict, crop: CropBox, R_rect: np.ndarray):
    """(depth, poses) of a ``<seq>_gt.bag`` (``dataset.bag_topics``; the topics checked up front)."""
    topics = cfg["bag_topics"]
    rosbag.check_topic(gt_path, topics["depth"], rosbag.IMAGE, "dataset.bag_topics.depth")
    stamps, matrices = rosbag.pose_stamped(gt_path, topics["pose"], "dataset.bag_topics.pose")
    poses = rectified_poses(rosbag.ros_seconds(stamps), matrices, cfg["pose_convention"], R_rect)

    def depth() -> Iterator[DepthFrame]:
        return iter_bag_depth(gt_path, cfg, crop)

    return depth, poses


def sequence_recording(root: Path, sequence: str, cfg: dict) -> Recording:
    """The :class:`Recording` of one MVSEC sequence, from its HDF5 files or its bags (module docstring)."""
    camera, R_rect, files = rectified_camera(root, sequence, cfg)
    fmt = sequence_format(root, sequence, cfg)
    data_path = _find(root, sequence, f"{sequence}{DATA_SUFFIXES[fmt]}", "MVSEC data file")
    read_events = _hdf5_events if fmt == "hdf5" else _bag_events
    span_events = read_events(data_path, sequence, cfg)
    span = (cfg.get("spans") or {}).get(sequence)
    gt_path = None
    try:
        gt_path = _find(root, sequence, f"{sequence}{GT_SUFFIXES[fmt]}", "MVSEC ground-truth file")
    except EvdepthInputError:
        if cfg["require_gt"]:
            raise
    crop = CropBox.from_config(cfg["crop"], cfg["raw_height"], cfg["raw_width"], "dataset.crop")
    depth = poses = None
    if gt_path is not None and fmt == "bag":
        depth, poses = _bag_ground_truth(gt_path, cfg, crop, R_rect)
    elif gt_path is not None:
        with _open_h5(gt_path) as f:
            _dataset(f, gt_path, DEPTH_KEY, 3, (cfg["raw_height"], cfg["raw_width"]))

        def depth() -> Iterator[DepthFrame]:
            return iter_depth(gt_path, crop, cfg.get("gt_rows"))

        poses = _poses(gt_path, cfg["pose_convention"], R_rect)
    return Recording(
        name=sequence,
        camera=camera,
        t_start=span_events.t_start,
        t_end=span_events.t_end,
        events=span_events.events,
        depth=depth,
        poses=poses,
        events_source=str(data_path),
        input_files=tuple(sorted({str(data_path), *files.values(), *([str(gt_path)] if gt_path else [])})),
        provenance={
            "source": "mvsec",
            "format": fmt,
            "sequence": sequence,
            "data": str(data_path),
            "gt": str(gt_path) if gt_path else None,
            **files,
            **({"bag_topics": dict(cfg["bag_topics"])} if fmt == "bag" else {}),
            "crop": list(cfg["crop"]),
            "gt_rows": cfg.get("gt_rows"),
            "span_after_first_event": None if span is None else [float(span[0]), float(span[1])],
            "t_first_event": span_events.t_first,
            "pose_convention": cfg["pose_convention"],
        },
    )


def _present_sequences(root: Path, formats: tuple[str, ...] = FORMATS) -> list[str]:
    """The MVSEC sequences with a data file of ``formats`` in ``root`` or one of its scene folders."""
    found = []
    for folder in [root, *sorted(p for p in root.iterdir() if p.is_dir())]:
        for fmt in formats:
            found += present_sequences(folder, f"*{DATA_SUFFIXES[fmt]}", DATA_SUFFIXES[fmt])
    return sorted(set(found))


def validate(cfg: dict) -> None:
    """Check a ``dataset=mvsec`` config (errors name the key): ``root`` an existing folder, sizes, ``crop``,
    ``gt_rows``, ``chunk_events`` >= 1, ``pose_convention``, ``require_gt``, ``format`` (null, hdf5 or bag),
    ``bag_topics``, ``sequences`` (each with its data file of ``format`` in ``root`` or its scene folder; for
    a null format exactly one of ``<seq>_data.hdf5`` and ``<seq>_data.bag``), ``spans``."""
    dataset_root(cfg, "the MVSEC sequences")
    for key in ("height", "width", "raw_height", "raw_width", "chunk_events"):
        check_int(f"dataset.{key}", key, cfg.get(key), low=1)
    CropBox.from_config(cfg.get("crop"), cfg["raw_height"], cfg["raw_width"], "dataset.crop")
    check_int("dataset.gt_rows", "gt_rows", cfg.get("gt_rows"), low=0, allow_none=True)
    check_choice("dataset.pose_convention", "pose_convention", cfg.get("pose_convention"), POSE_CONVENTIONS)
    check_choice("dataset.require_gt", "require_gt", cfg.get("require_gt"), (True, False))
    check_choice("dataset.format", "format", cfg.get("format"), (None, *FORMATS))
    root = Path(cfg["root"])
    formats = FORMATS if cfg.get("format") is None else (cfg["format"],)
    for split, names in sequence_lists(cfg).items():
        for name in names:
            if not any(
                (folder / f"{name}{DATA_SUFFIXES[f]}").is_file()
                for folder in (root, root / scene_of(name))
                for f in formats
            ):
                raise missing_sequence_error(split, name, root, _present_sequences(root, formats))
            if sequence_format(root, name, cfg) == "bag":
                rosbag.check_topic_names(cfg, "bag_topics", BAG_TOPIC_KEYS)
    spans = cfg.get("spans") or {}
    if not isinstance(spans, dict):
        raise input_error("dataset.spans", "spans", "a mapping sequence -> [start, end] seconds", repr(spans))
    for name, span in spans.items():  # spans of sequences not listed are unused (a config may list fewer)
        source = f"dataset.spans.{name}"
        if not isinstance(span, list | tuple) or len(span) != 2:
            raise input_error(source, name, "[start, end] in seconds after the first event", repr(span))
        a = check_number(source, name, span[0], low=0)
        check_number(source, name, span[1], low=a, low_open=True)


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """(split, :class:`Recording`) of every sequence listed in ``dataset.sequences``."""
    validate(cfg)
    root = Path(cfg["root"])
    return [
        (split, sequence_recording(root, name, cfg))
        for split, names in sequence_lists(cfg).items()
        for name in names
    ]
