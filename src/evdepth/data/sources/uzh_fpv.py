"""UZH-FPV drone racing reader (Delmerico et al., ICRA 2019): the DAVIS346 events with the Leica pose GT.

Layout (the ``*_davis_with_gt`` archives and the ``*_calib_davis`` calibration, as they unpack):

- ``<root>/<seq>/events.txt``: one event a line, ``t x y p`` (t [s], x column, y row, p 0/1), optional
  ``#`` header lines;
- ``<root>/<seq>/groundtruth.txt``: ``# id timestamp tx ty tz qx qy qz qw``, the body (IMU) pose in the
  world frame, T_world_imu (timestamp [s], position [m], unit quaternion, Hamilton, scalar last);
- ``<root>/<calibration>``: the Kalibr camchain YAML whose ``cam0`` is the DAVIS (pinhole, equidistant,
  ``intrinsics: [fu, fv, pu, pv]``, ``resolution: [346, 260]``, ``T_cam_imu`` 4 x 4); a folder holding
  exactly one ``camchain*.yaml`` also works.

Or the sequence's published ROS bag ``<root>/<seq>.bag`` (``dataset.format: bag``; null: the one of the
folder and the bag that is there), beside the same calibration: events on ``/dvs/events``
(``dvs_msgs/EventArray``), the Leica pose GT on ``/groundtruth/pose`` (``geometry_msgs/PoseStamped``, taken
as the same body pose as ``groundtruth.txt``), the topics of ``dataset.bag_topics``; times in ROS seconds
(:func:`~evdepth.data.sources.rosbag.ros_seconds`: for these 2018 times the correctly rounded value of the
exact decimal, i.e. what a nanosecond-exact ``events.txt`` parses to). The ``*_davis`` bags without GT are
the ``*_with_gt`` bags less every topic whose name holds ``groundtruth`` (uzh-rpg/uzh_fpv_open
scripts/batch_degroundtruth.py).

The paper's protocol (``conf/dataset/uzh_fpv.yaml``), ``dataset.preprocess``:

- ``raw_crop_subsample`` (the authors' ``get_uzh_fpv.py``): the raw events inside ``crop``
  ``[top, left, bottom, right] = [2, 13, 258, 333]`` on pixels whose offsets from its corner are even
  (``subsample`` = 2) become the events of a 128 × 160 raw grid (:class:`PixelSelection`; the others are
  left out and counted in the provenance, ``left_out_by_preprocess``: about 3/4 of the crop's events), with
  K shifted by the crop and halved; that grid is rectified (equidistant, R = I, to its own K);
- ``rectify_crop_pool`` (this project's earlier way): the full sensor rectified to the raw pinhole K, the
  same crop of the rectified image, 2 × 2 pooling (:func:`~evdepth.data.sources.recording.crop_and_subsample`;
  every event in the crop is kept).

Conversion starts ``start_offset`` (30 s) after the first event, or ``start_offsets[<sequence>]``
(20 s for ``indoor_forward_12_davis``). ``groundtruth.txt`` is optional (the ``*_davis`` archives have
none) except for the splits listed in ``require_gt``. Camera-to-world poses are
``T_world_imu · T_cam_imu⁻¹``.
``events.txt`` is read ``chunk_lines`` lines at a time, never whole.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from dataclasses import dataclass, replace
from itertools import islice
from pathlib import Path

import numpy as np

from evdepth.checks import check_choice, check_int, check_number
from evdepth.data.sources import rosbag
from evdepth.data.sources.kalibr import read_kalibr_camera
from evdepth.data.sources.poses import quaternion_matrix
from evdepth.data.sources.recording import CropBox, EventChunk, Recording, RectifiedCamera, crop_and_subsample
from evdepth.data.sources.sequence_lists import (
    SPLITS,
    dataset_root,
    missing_sequence_error,
    present_sequences,
    sequence_lists,
)
from evdepth.data.sources.text_files import finite_numbers, read_yaml
from evdepth.errors import input_error
from evdepth.geometry.distortion import DistortedCamera, rectification_maps

EVENTS_FILE = "events.txt"
GROUNDTRUTH_FILE = "groundtruth.txt"
#: ``dataset.format``: a sequence folder of text files, or the sequence's ROS bag ``<seq>.bag``.
FORMATS = ("text", "bag")
BAG_SUFFIX = ".bag"
#: The keys of ``dataset.bag_topics``.
BAG_TOPIC_KEYS = ("events", "pose")
CAMERA = "cam0"
#: Bytes read from the end of events.txt to find its last event.
_TAIL_BYTES = 4096
#: ``dataset.preprocess``: the authors' raw crop + every second pixel, or rectify, crop and pool.
RAW_CROP_SUBSAMPLE = "raw_crop_subsample"
RECTIFY_CROP_POOL = "rectify_crop_pool"
PREPROCESSES = (RAW_CROP_SUBSAMPLE, RECTIFY_CROP_POOL)


def _parse_event_lines(lines: list[str], path: Path, first_line: int) -> np.ndarray:
    """(N, 4) float64 of ``t x y p`` rows; ``#`` lines and blank lines are skipped."""
    rows = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        return np.zeros((0, 4))
    try:
        data = np.loadtxt(io.StringIO("".join(rows)), dtype=np.float64, ndmin=2)
    except ValueError as error:
        expected = "lines of four numbers 't x y p'"
        raise input_error(
            str(path), f"lines {first_line}-{first_line + len(lines) - 1}", expected, str(error)
        ) from None
    if data.shape[1] != 4:
        raise input_error(str(path), "columns", "four columns 't x y p'", data.shape[1])
    return data


def _first_and_last_time(path: Path) -> tuple[float, float]:
    """The timestamps [s] of the first and last events of ``events.txt`` (reads its head and tail only)."""
    with path.open("rb") as f:
        first = None
        for line in f:
            text = line.decode().strip()
            if text and not text.startswith("#"):
                first = text
                break
        if first is None:
            raise input_error(str(path), "events", "at least one event line 't x y p'", "none")
        f.seek(0, io.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - _TAIL_BYTES))
        tail = [t for t in f.read().decode(errors="replace").splitlines() if t.strip()]
    last = tail[-1]
    try:
        return float(first.split()[0]), float(last.split()[0])
    except (ValueError, IndexError):
        raise input_error(str(path), "t", "a timestamp [s] first on each event line", repr(last)) from None


def iter_events(path: Path, chunk_lines: int, raw_height: int, raw_width: int) -> Iterator[EventChunk]:
    """Stream ``events.txt`` in chunks of at most ``chunk_lines`` lines as :class:`EventChunk` values
    (p 0/1 → −1/+1). Raises :class:`~evdepth.errors.EvdepthInputError` naming the file, the field and
    the line number when a timestamp goes backwards, a coordinate is outside the raw sensor or not an
    integer, or a polarity is not 0/1."""
    path = Path(path)
    previous, n_read = -np.inf, 0
    with path.open() as f:
        line_number = 1
        while True:
            lines = list(islice(f, chunk_lines))
            if not lines:
                return
            data = _parse_event_lines(lines, path, line_number)
            line_number += len(lines)
            if not len(data):
                continue
            t, x, y, p = data.T
            _check_events(path, n_read, t, x, y, p, previous, raw_height, raw_width)
            previous, n_read = float(t[-1]), n_read + len(t)
            yield EventChunk(
                t=t, x=x.astype(np.int64), y=y.astype(np.int64), p=np.where(p > 0, 1, -1).astype(np.int8)
            )


def _check_events(
    path: Path,
    first_event: int,
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    previous: float,
    raw_height: int,
    raw_width: int,
) -> None:
    """Raise for the first bad event of a chunk; ``first_event`` is the chunk's index in the file."""
    steps = np.diff(t, prepend=previous)
    if not np.all(np.isfinite(t)) or np.any(steps < 0):
        i = int(np.argmax(~np.isfinite(t) | (steps < 0)))
        before = float(t[i - 1]) if i > 0 else previous
        found = f"{float(t[i])} after {before} at event {first_event + i}"
        raise input_error(str(path), "t", "finite, non-decreasing timestamps [s]", found)
    for name, values, size in (("x", x, raw_width), ("y", y, raw_height)):
        bad = (values < 0) | (values >= size) | (values != np.round(values))
        if np.any(bad):
            i = int(np.argmax(bad))
            expected = f"integer raw pixel coordinates in [0, {size})"
            raise input_error(str(path), name, expected, f"{float(values[i])} at event {first_event + i}")
    bad = (p != 0) & (p != 1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise input_error(str(path), "p", "polarity 0 or 1", f"{float(p[i])} at event {first_event + i}")


def read_groundtruth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (M,) [s] and body-to-world poses T_world_imu (M, 4, 4) float64 of a ``groundtruth.txt``."""
    path = Path(path)
    if not path.is_file():
        raise input_error(
            str(path), GROUNDTRUTH_FILE, "an existing UZH-FPV ground-truth file", "no such file"
        )
    try:
        data = np.loadtxt(path, dtype=np.float64, comments="#", ndmin=2)
    except ValueError as error:
        expected = "lines 'id timestamp tx ty tz qx qy qz qw'"
        raise input_error(str(path), "groundtruth", expected, str(error)) from None
    if data.shape[0] == 0 or data.shape[1] != 9:
        raise input_error(str(path), "columns", "9 columns 'id timestamp tx ty tz qx qy qz qw'", data.shape)
    times, position, quaternion = data[:, 1], data[:, 2:5], data[:, 5:9]
    norms = np.linalg.norm(quaternion, axis=1)
    if not np.all(np.isfinite(data)) or np.any(np.abs(norms - 1) > 1e-3):
        raise input_error(
            str(path), "qx qy qz qw", "finite values and unit quaternions", f"norms {norms.min()}"
        )
    if np.any(np.diff(times) <= 0):
        i = int(np.argmax(np.diff(times) <= 0)) + 1
        raise input_error(
            str(path), "timestamp", "increasing timestamps [s]", f"{times[i]} after {times[i - 1]}"
        )
    poses = np.tile(np.eye(4), (len(times), 1, 1))
    poses[:, :3, :3] = quaternion_matrix(quaternion)
    poses[:, :3, 3] = position
    return times, poses


def calibration_file(root: Path, calibration: str) -> Path:
    """The camchain YAML named by ``dataset.calibration``: a file, or a folder with one ``camchain*.yaml``."""
    path = Path(root) / calibration
    if path.is_dir():
        found = sorted(path.glob("camchain*.yaml"))
        if len(found) != 1:
            expected = "a folder with exactly one Kalibr camchain*.yaml"
            raise input_error(str(path), "calibration", expected, [f.name for f in found])
        return found[0]
    if not path.is_file():
        raise input_error("dataset.calibration", "calibration", "an existing Kalibr camchain YAML", str(path))
    return path


def read_cam_imu(path: Path) -> tuple[np.ndarray, float]:
    """``cam0.T_cam_imu`` (4, 4) float64 and ``cam0.timeshift_cam_imu`` [s] (0 if absent) of a camchain
    YAML; also checks ``cam0.camera_model`` is ``pinhole``."""
    doc = read_yaml(path, "Kalibr camchain YAML")
    entry = doc.get(CAMERA) if isinstance(doc, dict) else None
    if not isinstance(entry, dict) or "T_cam_imu" not in entry:
        raise input_error(
            str(path), f"{CAMERA}.T_cam_imu", "the camera-from-IMU transform (4 x 4)", "missing"
        )
    model = entry.get("camera_model")
    if model != "pinhole":
        raise input_error(str(path), f"{CAMERA}.camera_model", "'pinhole'", repr(model))
    T = finite_numbers(str(path), f"{CAMERA}.T_cam_imu", entry["T_cam_imu"], (4, 4))
    if (
        T.shape != (4, 4)
        or not np.allclose(T[3], [0, 0, 0, 1])
        or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
    ):
        raise input_error(str(path), f"{CAMERA}.T_cam_imu", "a rigid 4 x 4 transform", f"shape {T.shape}")
    timeshift = finite_numbers(
        str(path), f"{CAMERA}.timeshift_cam_imu", entry.get("timeshift_cam_imu", 0.0), ()
    )
    return T, float(timeshift)


@dataclass(frozen=True)
class PixelSelection:
    """The authors' raw preprocessing (``preprocess: raw_crop_subsample``): the raw pixels of ``crop`` whose
    offsets from its top-left corner are multiples of ``step`` become the pixels of a smaller raw grid
    (``(x - left) / step``, ``(y - top) / step``); events on other pixels are left out (and counted)."""

    crop: CropBox
    step: int

    @property
    def height(self) -> int:
        return -(-self.crop.height // self.step)

    @property
    def width(self) -> int:
        return -(-self.crop.width // self.step)

    def camera(self, raw: DistortedCamera) -> DistortedCamera:
        """``raw`` seen through the selection: principal point shifted by the crop, intrinsics / ``step``."""
        s = self.step
        return replace(
            raw,
            fx=raw.fx / s,
            fy=raw.fy / s,
            cx=(raw.cx - self.crop.left) / s,
            cy=(raw.cy - self.crop.top) / s,
            width=self.width,
            height=self.height,
        )

    def keep(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(events inside the crop, events kept) as bool masks over raw pixels ``x``, ``y`` (N,)."""
        c = self.crop
        inside = (x >= c.left) & (x < c.right) & (y >= c.top) & (y < c.bottom)
        return inside, inside & ((x - c.left) % self.step == 0) & ((y - c.top) % self.step == 0)


def undistorted(camera: DistortedCamera) -> RectifiedCamera:
    """``camera`` undistorted to its own K (equidistant, R = I), on its own grid."""
    raw_to_rect, rect_to_raw = rectification_maps(camera, np.eye(3), camera.K, camera.height, camera.width)
    return RectifiedCamera(
        K=camera.K,
        height=camera.height,
        width=camera.width,
        raw_height=camera.height,
        raw_width=camera.width,
        raw_to_rect=raw_to_rect,
        rect_to_raw=rect_to_raw,
    )


def rectified_camera(calibration: Path, cfg: dict) -> tuple[RectifiedCamera, PixelSelection | None]:
    """The output camera of the camchain's ``cam0`` under ``dataset.preprocess`` (module docstring), with
    the raw pixel selection of ``raw_crop_subsample`` (None for ``rectify_crop_pool``).

    The raw resolution must be ``dataset.raw_height`` × ``dataset.raw_width``, and the output size
    ``dataset.height`` × ``dataset.width``.
    """
    kalibr = read_kalibr_camera(calibration, CAMERA)
    raw = kalibr.camera
    if (raw.height, raw.width) != (cfg["raw_height"], cfg["raw_width"]):
        expected = f"[{cfg['raw_width']}, {cfg['raw_height']}] (dataset.raw_width, dataset.raw_height)"
        raise input_error(str(calibration), f"{CAMERA}.resolution", expected, [raw.width, raw.height])
    crop = CropBox.from_config(cfg["crop"], raw.height, raw.width, "dataset.crop")
    preprocess = cfg.get("preprocess", RECTIFY_CROP_POOL)
    selection = None
    if preprocess == RAW_CROP_SUBSAMPLE:
        selection = PixelSelection(crop, cfg["subsample"])
        camera = undistorted(selection.camera(raw))
    else:
        camera = crop_and_subsample(undistorted(raw), crop, cfg["subsample"])
    if (camera.height, camera.width) != (cfg["height"], cfg["width"]):
        expected = f"the output size dataset.height x dataset.width = {cfg['height']} x {cfg['width']}"
        raise input_error("dataset.crop/subsample", "crop", expected, f"{camera.height} x {camera.width}")
    return camera, selection


def select_events(
    chunks: Iterator[EventChunk], selection: PixelSelection | None, counts: dict
) -> Iterator[EventChunk]:
    """``chunks`` on the selected raw grid (unchanged without a selection); adds to ``counts``
    (``events_outside_crop``, ``events_on_skipped_pixels``) the events left out."""
    for chunk in chunks:
        if selection is None:
            yield chunk
            continue
        inside, kept = selection.keep(chunk.x, chunk.y)
        counts["events_outside_crop"] += int(chunk.t.shape[0] - np.count_nonzero(inside))
        counts["events_on_skipped_pixels"] += int(np.count_nonzero(inside) - np.count_nonzero(kept))
        c, s = selection.crop, selection.step
        yield EventChunk(
            t=chunk.t[kept], x=(chunk.x[kept] - c.left) // s, y=(chunk.y[kept] - c.top) // s, p=chunk.p[kept]
        )


def start_offset(cfg: dict, name: str) -> float:
    """The start offset [s] of sequence ``name``: ``dataset.start_offsets[name]``, else ``start_offset``."""
    return float((cfg.get("start_offsets") or {}).get(name, cfg["start_offset"]))


def sequence_format(root: Path, name: str, cfg: dict) -> str:
    """``dataset.format``, or for null the one of the folder ``<root>/<name>`` (text) and the file
    ``<root>/<name>.bag`` (bag) that is there (an error naming both where both are)."""
    if cfg.get("format") is not None:
        return cfg["format"]
    found = [
        f
        for f, there in zip(FORMATS, ((root / name).is_dir(), _bag_path(root, name).is_file()), strict=True)
        if there
    ]
    if len(found) == 1:
        return found[0]
    expected = f"one of the folder {root / name} and the bag {_bag_path(root, name)}"
    if not found:
        raise input_error(str(root), name, expected, "none")
    raise input_error(
        str(root), "dataset.format", f"{expected}, or dataset.format={'|'.join(FORMATS)}", "both"
    )


def _bag_path(root: Path, name: str) -> Path:
    return root / f"{name}{BAG_SUFFIX}"


def _present_sequences(root: Path, formats: tuple[str, ...]) -> list[str]:
    found = present_sequences(root) if "text" in formats else []
    if "bag" in formats:
        found += present_sequences(root, f"*{BAG_SUFFIX}", BAG_SUFFIX)
    return sorted(set(found))


@dataclass(frozen=True)
class _Camera:
    """A sequence's output camera, raw pixel selection and ``cam0`` extrinsics (read from the camchain)."""

    camera: RectifiedCamera
    selection: PixelSelection | None
    T_cam_imu: np.ndarray
    timeshift: float


@dataclass(frozen=True)
class _Sources:
    """Where a sequence's data come from: ``format`` (text or bag), ``events`` (the file, or bag and topic,
    named in errors and the provenance), ``groundtruth`` (likewise, where the sequence has GT) and the
    ``input_files`` of the cache key (empty: the files the provenance names)."""

    format: str
    events: str
    groundtruth: str
    input_files: tuple[str, ...] = ()


def _read_camera(calibration: Path, cfg: dict) -> _Camera:
    camera, selection = rectified_camera(calibration, cfg)
    return _Camera(camera, selection, *read_cam_imu(calibration))


def _recording(
    name: str,
    calibration: Path,
    cfg: dict,
    cam: _Camera,
    times: tuple[float, float],
    raw_events,
    gt: tuple[np.ndarray, np.ndarray] | None,
    sources: _Sources,
) -> Recording:
    """The :class:`Recording` of a sequence whose raw events run from ``times[0]`` to ``times[1]`` [s]
    (``raw_events()`` streams them), with T_world_imu GT ``gt`` (times, (M, 4, 4)) or None."""
    t_first, t_last = times
    offset = start_offset(cfg, name)
    t_start = t_first + offset
    if t_start >= t_last:
        expected = f"events beyond the start offset {offset} s after the first event ({t_first} s)"
        raise input_error(sources.events, "t", expected, f"the last event at {t_last} s")
    # Filled while the converter reads the events, before it writes the provenance.
    left_out = {"events_outside_crop": 0, "events_on_skipped_pixels": 0}

    def events() -> Iterator[EventChunk]:
        return select_events(raw_events(), cam.selection, left_out)

    return Recording(
        name=name,
        camera=cam.camera,
        t_start=t_start,
        # Just past the last event, so that the half-open span holds it.
        t_end=float(np.nextafter(t_last, np.inf)),
        events=events,
        poses=None if gt is None else (gt[0], gt[1] @ np.linalg.inv(cam.T_cam_imu)),
        events_source=sources.events,
        input_files=sources.input_files,
        provenance={
            "source": "uzh_fpv",
            "format": sources.format,
            "sequence": name,
            "events": sources.events,
            "groundtruth": sources.groundtruth if gt is not None else None,
            "calibration": str(calibration),
            "preprocess": cfg.get("preprocess", RECTIFY_CROP_POOL),
            "crop": list(cfg["crop"]),
            "subsample": cfg["subsample"],
            "start_offset": offset,
            "t_first_event": t_first,
            "timeshift_cam_imu": cam.timeshift,
            "left_out_by_preprocess": left_out,
            "poses": "T_world_imu @ inv(T_cam_imu), ground-truth timestamps as stored",
        },
    )


def sequence_recording(folder: Path, calibration: Path, cfg: dict, split: str = "train") -> Recording:
    """The :class:`Recording` of one UZH-FPV sequence folder, from its start offset (:func:`start_offset`)
    after its first event to its last event, with camera-to-world GT poses where ``groundtruth.txt`` is
    there (it must be for the splits of ``dataset.require_gt``; no depth GT)."""
    folder = Path(folder)
    events_path = folder / EVENTS_FILE
    if not events_path.is_file():
        raise input_error(str(events_path), EVENTS_FILE, "an existing UZH-FPV event file", "no such file")
    cam = _read_camera(calibration, cfg)
    gt_path = folder / GROUNDTRUTH_FILE
    gt = None
    if gt_path.is_file() or split in (cfg.get("require_gt") or []):
        gt = read_groundtruth(gt_path)
    chunk_lines = cfg["chunk_lines"]

    def raw_events() -> Iterator[EventChunk]:
        return iter_events(events_path, chunk_lines, cfg["raw_height"], cfg["raw_width"])

    times = _first_and_last_time(events_path)
    sources = _Sources("text", str(events_path), str(gt_path))
    return _recording(folder.name, calibration, cfg, cam, times, raw_events, gt, sources)


def bag_sequence_recording(bag: Path, calibration: Path, cfg: dict, split: str = "train") -> Recording:
    """The :class:`Recording` of one UZH-FPV sequence's ROS bag, as :func:`sequence_recording` (GT poses
    from ``dataset.bag_topics.pose`` where the bag has that topic; it must for ``dataset.require_gt``)."""
    bag = Path(bag)
    topics = rosbag.check_topic_names(cfg, "bag_topics", BAG_TOPIC_KEYS)
    cam = _read_camera(calibration, cfg)
    topic = rosbag.event_topic(bag, topics["events"], "dataset.bag_topics.events")
    if (topic.height, topic.width) != (cfg["raw_height"], cfg["raw_width"]):
        expected = (
            f"the {cfg['raw_width']} x {cfg['raw_height']} sensor (dataset.raw_width, dataset.raw_height)"
        )
        raise input_error(str(bag), topic.topic, expected, f"{topic.width} x {topic.height}")
    gt = None
    if rosbag.has_topic(bag, topics["pose"]) or split in (cfg.get("require_gt") or []):
        stamps, T_world_imu = rosbag.pose_stamped(bag, topics["pose"], "dataset.bag_topics.pose")
        gt = (rosbag.ros_seconds(stamps), T_world_imu)
    scan = rosbag.scan_events(bag, topic, None)
    chunk_events = cfg["chunk_lines"]

    def raw_events() -> Iterator[EventChunk]:
        return rosbag.iter_ros_time_events(bag, topic, chunk_events)

    name = bag.name[: -len(BAG_SUFFIX)] if bag.name.endswith(BAG_SUFFIX) else bag.name
    sources = _Sources(
        "bag", f"{bag}: {topic.topic}", f"{bag}: {topics['pose']}", (str(bag), str(calibration))
    )
    times = (float(rosbag.ros_seconds(scan.t_first_ns)), float(rosbag.ros_seconds(scan.t_last_ns)))
    return _recording(name, calibration, cfg, cam, times, raw_events, gt, sources)


def validate(cfg: dict) -> None:
    """Check a ``dataset=uzh_fpv`` config: ``root`` an existing folder, every listed sequence folder present,
    sizes, ``subsample`` and ``chunk_lines`` >= 1, ``start_offset`` (and ``start_offsets``) >= 0 s,
    ``preprocess`` and ``require_gt``."""
    root = dataset_root(cfg, "the UZH-FPV sequences")
    for key in ("height", "width", "raw_height", "raw_width", "subsample", "chunk_lines"):
        check_int(f"dataset.{key}", key, cfg.get(key), low=1)
    check_number("dataset.start_offset", "start_offset", cfg.get("start_offset"), low=0)
    offsets = cfg.get("start_offsets") or {}
    if not isinstance(offsets, dict):
        raise input_error(
            "dataset.start_offsets", "start_offsets", "a mapping sequence -> seconds", repr(offsets)
        )
    for name, value in offsets.items():
        check_number(f"dataset.start_offsets.{name}", name, value, low=0)
    check_choice("dataset.preprocess", "preprocess", cfg.get("preprocess", RECTIFY_CROP_POOL), PREPROCESSES)
    check_choice("dataset.format", "format", cfg.get("format"), (None, *FORMATS))
    require_gt = cfg.get("require_gt") or []
    if not isinstance(require_gt, list) or not set(require_gt) <= set(SPLITS):
        expected = f"a list of splits among {list(SPLITS)}"
        raise input_error("dataset.require_gt", "require_gt", expected, repr(require_gt))
    if not isinstance(cfg.get("calibration"), str):
        raise input_error(
            "dataset.calibration", "calibration", "a path under root", repr(cfg.get("calibration"))
        )
    formats = FORMATS if cfg.get("format") is None else (cfg["format"],)
    for split, names in sequence_lists(cfg).items():
        for name in names:
            there = ("text" in formats and (root / name).is_dir()) or (
                "bag" in formats and _bag_path(root, name).is_file()
            )
            if not there:
                raise missing_sequence_error(split, name, root, _present_sequences(root, formats))
            if sequence_format(root, name, cfg) == "bag":
                rosbag.check_topic_names(cfg, "bag_topics", BAG_TOPIC_KEYS)


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """(split, :class:`Recording`) of every sequence listed in ``dataset.sequences``."""
    validate(cfg)
    root = Path(cfg["root"])
    calibration = calibration_file(root, cfg["calibration"])
    return [
        (
            split,
            bag_sequence_recording(_bag_path(root, name), calibration, cfg, split)
            if sequence_format(root, name, cfg) == "bag"
            else sequence_recording(root / name, calibration, cfg, split),
        )
        for split, names in sequence_lists(cfg).items()
        for name in names
    ]
