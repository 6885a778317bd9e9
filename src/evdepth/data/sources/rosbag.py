"""ROS bag reader (ROS 1 ``.bag``, ROS 2 folders of ``.db3`` / ``.mcap``), through the pure-Python
``rosbags`` package (no ROS install).

One bag (``dataset.path``) is one recording. Topics:

- ``dataset.events_topic`` (null: the bag's only event topic) of type ``dvs_msgs/msg/EventArray`` (MVSEC,
  UZH-FPV, the rpg DVS driver: events ``x``, ``y``, ``ts``, ``polarity``, the sensor ``width`` × ``height``)
  or ``event_camera_msgs/msg/EventPacket`` (the current ROS driver: ``encoding`` ``evt3``, whose payload is
  decoded by ``evt3``, one decoder state over the packets; event ROS time = ``time_base`` + the decoded time,
  the message's definition);
- ``dataset.camera_info_topic`` (optional) ``sensor_msgs/msg/CameraInfo``: the first message is the
  calibration (``K``, ``D``, ``plumb_bob`` = radtan or ``equidistant``; where ``P`` is set, events are
  rectified by ``R`` onto ``P[:, :3]``, the frame of a rectified depth topic such as MVSEC's
  ``depth_image_rect``) where ``dataset.calibration`` is null;
- in the bag, or in ``dataset.gt_path`` where set (MVSEC ships ground truth in a second bag,
  ``<sequence>_gt.bag``):
- ``dataset.pose_topic`` (optional) ``geometry_msgs/msg/PoseStamped``: GT camera-to-world poses at the
  header stamps (position [m], quaternion x, y, z, w);
- ``dataset.depth_topic`` (optional) ``sensor_msgs/msg/Image`` ``32FC1`` [m] on the rectified sensor grid
  (NaN and <= 0 = invalid): each output pixel takes the depth at the centre of its crop block.

The custom message types are registered with the typestore from their ``.msg`` definitions below (a ROS 1
bag carries its own definitions, a ROS 2 ``.db3`` bag does not); ROS 1 EventArray messages are read with
numpy from their serialized bytes (:func:`ros1_event_array`). Event times are read as integer ROS ns;
this reader's recordings count integer µs (ROS ns floored) since the first event; a first pass counts the
events and checks them (times never going backwards nor jumping by more than ``dataset.max_time_gap_s``,
pixels on the sensor; errors name the bag and the message's index on its topic), the second streams
:class:`EventChunk` values of about ``dataset.chunk_events`` events. The camera, crop, subsample and output
size follow :mod:`evdepth.data.sources.sensor`.

The MVSEC and UZH-FPV readers take their published bags through the lower-level functions here
(:func:`scan_events`, :func:`iter_ros_time_events`, :func:`pose_stamped`, :func:`depth_images`), in absolute
ROS seconds (:func:`ros_seconds`) as their HDF5 and text files hold them.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import evt3
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Bag1Error
from rosbags.rosbag2 import ReaderError as Bag2Error
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from evdepth.checks import check_int, check_positive
from evdepth.data.sources.poses import quaternion_matrix
from evdepth.data.sources.recording import (
    MICROSECONDS_PER_SECOND,
    DepthFrame,
    EventChunk,
    Recording,
    check_event_times,
    chunk_from_batches,
)
from evdepth.data.sources.sensor import (
    CameraModel,
    SensorCamera,
    camera_model,
    sensor_camera,
    validate_sensor_config,
)
from evdepth.errors import input_error

NANOSECONDS_PER_MICROSECOND = 1000
NANOSECONDS_PER_SECOND = 1_000_000_000
EVENT_ARRAY = "dvs_msgs/msg/EventArray"
EVENT_PACKET = "event_camera_msgs/msg/EventPacket"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
IMAGE = "sensor_msgs/msg/Image"
#: The custom message definitions (ROS .msg syntax), registered with the typestore.
MESSAGE_DEFINITIONS = {
    "dvs_msgs/msg/Event": "uint16 x\nuint16 y\ntime ts\nbool polarity\n",
    EVENT_ARRAY: "std_msgs/Header header\nuint32 height\nuint32 width\ndvs_msgs/Event[] events\n",
    EVENT_PACKET: (
        "std_msgs/Header header\nuint32 height\nuint32 width\nuint64 seq\nuint64 time_base\nstring encoding\n"
        "bool is_bigendian\nuint8[] events\n"
    ),
}
EVENT_TYPES = (EVENT_ARRAY, EVENT_PACKET)
PACKET_ENCODINGS = ("evt3",)
ROS1_MAGIC = b"#ROSBAG"
#: A ROS 1 std_msgs/Header up to its frame_id's length: seq, stamp sec, stamp nsec, the length [bytes].
ROS1_HEADER_BYTES = 16
#: One ROS 1 serialized dvs_msgs/Event: packed, 13 bytes.
ROS1_EVENT = np.dtype([("x", "<u2"), ("y", "<u2"), ("sec", "<u4"), ("nsec", "<u4"), ("polarity", "u1")])
DISTORTION_MODELS = {"plumb_bob": "radtan", "radtan": "radtan", "equidistant": "equidistant", "": "none"}


def is_ros1_bag(path: Path) -> bool:
    """Whether ``path`` is a ROS 1 bag file (its ``#ROSBAG`` magic); else it is read as a ROS 2 bag."""
    if not path.is_file():
        return False
    with open(path, "rb") as f:
        return f.read(len(ROS1_MAGIC)) == ROS1_MAGIC


def typestore(ros1: bool):
    """The ROS 1 Noetic or ROS 2 Humble typestore (their ``std_msgs/Header`` differ) with the event messages
    registered."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = {}
    for name, text in MESSAGE_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


@contextmanager
def open_bag(path: Path):
    """An open ``rosbags`` AnyReader of the bag ``path`` (an error naming the file where it is no bag)."""
    if not path.exists():
        raise input_error(
            str(path), "dataset.path", "an existing ROS bag (.bag file or ROS 2 folder)", "none"
        )
    try:
        reader = AnyReader([path], default_typestore=typestore(is_ros1_bag(path)))
        reader.open()
    except (AnyReaderError, Bag1Error, Bag2Error, OSError, ValueError, KeyError) as error:
        found = str(error) or type(error).__name__
        raise input_error(str(path), "file", "a readable ROS 1 or ROS 2 bag", found) from None
    try:
        yield reader
    finally:
        reader.close()


def _connections(reader, path: Path, topic: str | None, types: tuple[str, ...], key: str, required: bool):
    """The connections of ``topic`` (or, for null, of the bag's only topic of ``types``); ``key`` is the
    config key naming the topic (e.g. ``dataset.events_topic``) in errors."""
    typed = sorted({c.topic for c in reader.connections if c.msgtype in types})
    if topic is None:
        if not required:
            return []
        if len(typed) == 1:
            topic = typed[0]
        else:
            expected = f"{key} naming one of the bag's topics of type {' or '.join(types)}: {typed}"
            raise input_error(str(path), key, expected, "null")
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        expected = f"one of the bag's topics of type {' or '.join(types)}: {typed}"
        raise input_error(str(path), key, expected, repr(topic))
    if any(c.msgtype not in types for c in found):
        raise input_error(str(path), key, f"a topic of type {' or '.join(types)}", found[0].msgtype)
    return found


def _messages(reader, path: Path, connections, what: str, deserialize: bool = True):
    """(index on the topic, connection, message) of ``connections`` in bag order, the message deserialized
    (or its raw bytes); a message that cannot be read is an error naming the bag, the topic and the index."""
    index = -1
    try:
        for index, (connection, _, raw) in enumerate(reader.messages(connections=connections)):
            yield index, connection, reader.deserialize(raw, connection.msgtype) if deserialize else raw
    except (SerdeError, Bag1Error, Bag2Error, OSError, ValueError, KeyError, IndexError) as error:
        found = f"message {index + 1} unreadable ({type(error).__name__}: {error})"
        raise input_error(str(path), what, "complete messages (a truncated bag?)", found) from None


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * NANOSECONDS_PER_SECOND + int(stamp.nanosec)


def ros_seconds(ns: np.ndarray) -> np.ndarray:
    """Float64 seconds of integer ROS times ``ns`` (any shape) as ROS 1 Python gives them: ``float(secs) +
    float(nsecs) / 1e9`` (genpy ``TVal.to_sec``, ros/genpy src/genpy/rostime.py), which MVSEC's bag-to-HDF5
    tool used for its event and pose times (daniilidis-group/mvsec tools/mvsec_simple_reader/mvsec_reader.py).
    For times from 2^29 s on (any ROS wall-clock time after 1987) it is the correctly rounded value of the
    exact decimal ``secs.nsecs``: the one rounding error of ``nsecs / 1e9`` (<= 2^-54 s) is below the
    distance from any such decimal to a rounding midpoint of the seconds' grid (>= 2^-23 / 1e9 s)."""
    ns = np.asarray(ns, dtype=np.int64)
    secs = ns // NANOSECONDS_PER_SECOND
    return secs.astype(np.float64) + (ns - secs * NANOSECONDS_PER_SECOND).astype(np.float64) / 1e9


@dataclass(frozen=True)
class EventTopic:
    """The event topic of a bag: ``topic``, ``msgtype``, sensor ``width`` × ``height`` [px]."""

    topic: str
    msgtype: str
    width: int
    height: int


def _decode(msg, msgtype: str, decoder, path: Path, index: int) -> tuple[np.ndarray, ...]:
    """(t [ROS ns] int64, x, y int64, on bool) of one event message."""
    if msgtype == EVENT_ARRAY:
        events = msg.events
        t = np.fromiter((_stamp_ns(e.ts) for e in events), dtype=np.int64, count=len(events))
        x = np.fromiter((e.x for e in events), dtype=np.int64, count=len(events))
        y = np.fromiter((e.y for e in events), dtype=np.int64, count=len(events))
        on = np.fromiter((e.polarity for e in events), dtype=bool, count=len(events))
        return t, x, y, on
    if msg.encoding not in PACKET_ENCODINGS:
        expected = f"EventPacket encodings this reader decodes {list(PACKET_ENCODINGS)}"
        raise input_error(str(path), f"message {index}: encoding", expected, repr(msg.encoding))
    try:
        batch = decoder.feed(bytes(msg.events))
    except (RuntimeError, ValueError) as error:
        raise input_error(
            str(path), f"message {index}: events", "complete EVT 3.0 words", str(error)
        ) from None
    t = msg.time_base + batch.t.astype(np.int64) * NANOSECONDS_PER_MICROSECOND
    return t, batch.x.astype(np.int64), batch.y.astype(np.int64), batch.p.astype(bool)


def ros1_event_array(raw: bytes) -> tuple[np.ndarray, ...] | None:
    """(t [ROS ns] int64, x, y int64, on bool) of a ROS 1 serialized ``dvs_msgs/EventArray`` read with numpy
    (the header's seq, stamp and frame_id, height, width, the event count, then packed 13-byte events), or
    None where the bytes do not have that layout (then the message is deserialized by ``rosbags``)."""
    if len(raw) < ROS1_HEADER_BYTES:
        return None
    (frame_id_bytes,) = struct.unpack_from("<I", raw, ROS1_HEADER_BYTES - 4)
    offset = ROS1_HEADER_BYTES + frame_id_bytes + 8  # height, width
    if len(raw) < offset + 4:
        return None
    (count,) = struct.unpack_from("<I", raw, offset)
    offset += 4
    if len(raw) != offset + count * ROS1_EVENT.itemsize:
        return None
    events = np.frombuffer(raw, dtype=ROS1_EVENT, count=count, offset=offset)
    t = events["sec"].astype(np.int64) * NANOSECONDS_PER_SECOND + events["nsec"].astype(np.int64)
    return t, events["x"].astype(np.int64), events["y"].astype(np.int64), events["polarity"] != 0


def _event_batches(path: Path, topic: str, msgtype: str, width: int, height: int):
    """(message index, (t [ROS ns], x, y, on)) of every message of the event topic, in bag order; ROS 1
    EventArray messages through :func:`ros1_event_array` (a fixed-layout read of the packed events, much
    faster than deserializing each event)."""
    decoder = evt3.Decoder(sensor_width=width, sensor_height=height)
    fast = msgtype == EVENT_ARRAY and is_ros1_bag(path)
    with open_bag(path) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for index, connection, raw in _messages(
            reader, path, connections, f"topic {topic}", deserialize=False
        ):
            batch = ros1_event_array(bytes(raw)) if fast else None
            if batch is None:
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                except (SerdeError, ValueError, KeyError, IndexError) as error:
                    found = f"message {index} unreadable ({type(error).__name__}: {error})"
                    raise input_error(str(path), f"topic {topic}", "complete messages", found) from None
                batch = _decode(msg, msgtype, decoder, path, index)
            yield index, batch


def event_topic(path: Path, topic: str | None, key: str = "dataset.events_topic") -> EventTopic:
    """The event topic (``key``: the config key naming it) and its sensor size from the first message."""
    with open_bag(path) as reader:
        [connection, *_] = _connections(reader, path, topic, EVENT_TYPES, key, True)
        for _, _, msg in _messages(reader, path, [connection], f"topic {connection.topic}"):
            return EventTopic(connection.topic, connection.msgtype, int(msg.width), int(msg.height))
    raise input_error(str(path), connection.topic, "at least one event message", "none")


@dataclass(frozen=True)
class BagScan:
    """One pass over the event topic: ``n_events``, first and last timestamps [ROS ns], ``messages``."""

    n_events: int
    t_first_ns: int
    t_last_ns: int
    messages: int

    @property
    def t_first_us(self) -> int:
        return self.t_first_ns // NANOSECONDS_PER_MICROSECOND

    @property
    def t_last_us(self) -> int:
        return self.t_last_ns // NANOSECONDS_PER_MICROSECOND


def scan_events(path: Path, topic: EventTopic, max_gap_us: int | None) -> BagScan:
    """Count the events and check times (no step above ``max_gap_us``; None: no limit) and pixels (errors
    name the bag, topic and message index)."""
    n, first, last, messages = 0, None, None, 0
    first_ns = last_ns = 0
    for index, (t_ns, x, y, _) in _event_batches(path, topic.topic, topic.msgtype, topic.width, topic.height):
        messages = index + 1
        if not len(t_ns):
            continue
        t = t_ns // NANOSECONDS_PER_MICROSECOND
        check_event_times(f"{path}: {topic.topic} message {index}", t, last, n, max_gap_us)
        for name, values, size in (("x", x, topic.width), ("y", y, topic.height)):
            bad = (values < 0) | (values >= size)
            if np.any(bad):
                i = int(np.argmax(bad))
                expected = f"pixels on the {topic.width} x {topic.height} sensor"
                found = f"{int(values[i])} at event {n + i} (message {index})"
                raise input_error(str(path), f"{topic.topic}: {name}", expected, found)
        if first is None:
            first, first_ns = int(t[0]), int(t_ns[0])
        last, last_ns, n = int(t[-1]), int(t_ns[-1]), n + len(t)
    if n == 0:
        raise input_error(str(path), topic.topic, "at least one event", "none")
    return BagScan(n, first_ns, last_ns, messages)


def _grouped_batches(
    path: Path, topic: EventTopic, chunk_events: int
) -> Iterator[list[tuple[np.ndarray, ...]]]:
    """The decoded event batches (t [ROS ns], x, y, on) in groups of at least ``chunk_events`` events
    (whole messages; the last group smaller)."""
    pending: list[tuple[np.ndarray, ...]] = []
    held = 0
    for _, batch in _event_batches(path, topic.topic, topic.msgtype, topic.width, topic.height):
        if len(batch[0]):
            pending.append(batch)
            held += len(batch[0])
        if held >= chunk_events:
            yield pending
            pending, held = [], 0
    if pending:
        yield pending


def iter_events(path: Path, topic: EventTopic, chunk_events: int, t0_us: int) -> Iterator[EventChunk]:
    """The events as :class:`EventChunk` values of at least ``chunk_events`` events (whole messages; the
    last one smaller), t = (t [µs, ROS ns floored] − ``t0_us``) · 1e-6 s, p = ±1."""
    for batches in _grouped_batches(path, topic, chunk_events):
        in_us = [(t // NANOSECONDS_PER_MICROSECOND, *rest) for t, *rest in batches]
        yield chunk_from_batches(in_us, t0_us)


def iter_ros_time_events(
    path: Path, topic: EventTopic, chunk_events: int, t_start: float = -np.inf, t_end: float = np.inf
) -> Iterator[EventChunk]:
    """The events with ``t_start <= t < t_end`` as :class:`EventChunk` values of absolute ROS seconds
    (:func:`ros_seconds`), p = ±1, in chunks of whole messages of at least ``chunk_events`` events before
    the span is applied; reading stops at the first event at or after ``t_end``."""
    for batches in _grouped_batches(path, topic, chunk_events):
        t_ns, x, y, on = (np.concatenate(column) for column in zip(*batches, strict=True))
        t = ros_seconds(t_ns)
        keep = (t >= t_start) & (t < t_end)
        if np.any(keep):
            p = np.where(on[keep], 1, -1).astype(np.int8)
            yield EventChunk(t=t[keep], x=x[keep].astype(np.int64), y=y[keep].astype(np.int64), p=p)
        if t[-1] >= t_end:
            return


def camera_info(path: Path, topic: str | None) -> CameraModel | None:
    """The calibration of the first ``sensor_msgs/CameraInfo`` message of ``topic`` (None without one)."""
    if topic is None:
        return None
    with open_bag(path) as reader:
        connections = _connections(reader, path, topic, (CAMERA_INFO,), "dataset.camera_info_topic", False)
        for index, _, msg in _messages(reader, path, connections, f"topic {topic}"):
            model = DISTORTION_MODELS.get(msg.distortion_model)
            if model is None:
                expected = f"a CameraInfo distortion model among {sorted(DISTORTION_MODELS)}"
                raise input_error(str(path), f"{topic} message {index}", expected, repr(msg.distortion_model))
            fields = {name: getattr(msg, name, None) for name in ("K", "D", "R", "P")}
            fields = {
                k: v if v is not None else getattr(msg, k.lower()) for k, v in fields.items()
            }  # ROS 2: k
            K = np.asarray(fields["K"], dtype=np.float64).reshape(3, 3)
            D = tuple(float(c) for c in fields["D"])
            if model == "none" or not any(D):
                model, D = "none", ()
            R = np.asarray(fields["R"], dtype=np.float64).reshape(3, 3)
            P = np.asarray(fields["P"], dtype=np.float64).reshape(3, 4)
            # A CameraInfo of a rectified (stereo) camera: R rotates into the rectified frame, P projects it.
            rectified = P[0, 0] > 0 and P[1, 1] > 0
            return CameraModel(
                K,
                model,
                D,
                int(msg.width),
                int(msg.height),
                f"CameraInfo {topic} of {path}" + (" (rectified by its R and P)" if rectified else ""),
                R=(R if np.any(R) else np.eye(3)) if rectified else None,
                K_rect=P[:, :3] if rectified else None,
            )
    raise input_error(
        str(path), f"dataset.camera_info_topic {topic}", "at least one CameraInfo message", "none"
    )


def has_topic(path: Path, topic: str) -> bool:
    """Whether the bag ``path`` has messages of ``topic``."""
    with open_bag(path) as reader:
        return any(c.topic == topic and c.msgcount for c in reader.connections)


def check_topic(path: Path, topic: str, msgtype: str, key: str) -> None:
    """An error naming the bag, ``key`` (the config key naming the topic) and the bag's topics of
    ``msgtype`` unless ``topic`` is one of them."""
    with open_bag(path) as reader:
        _connections(reader, path, topic, (msgtype,), key, False)


def pose_stamped(path: Path, topic: str, key: str = "dataset.pose_topic") -> tuple[np.ndarray, np.ndarray]:
    """The poses of a ``geometry_msgs/PoseStamped`` topic: header stamps (M,) [ROS ns] int64 and the
    transforms (M, 4, 4) float64 they hold (position [m], unit quaternion x, y, z, w; Hamilton)."""
    stamps, rows = [], []
    with open_bag(path) as reader:
        connections = _connections(reader, path, topic, (POSE_STAMPED,), key, False)
        for _, _, msg in _messages(reader, path, connections, f"topic {topic}"):
            q, p = msg.pose.orientation, msg.pose.position
            stamps.append(_stamp_ns(msg.header.stamp))
            rows.append([float(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)])
    if not stamps:
        raise input_error(str(path), f"{key} {topic}", "at least one PoseStamped message", "none")
    values = np.asarray(rows)
    matrices = np.tile(np.eye(4), (len(stamps), 1, 1))
    matrices[:, :3, :3] = quaternion_matrix(values[:, 3:])
    matrices[:, :3, 3] = values[:, :3]
    return np.asarray(stamps, dtype=np.int64), matrices


def poses(path: Path, topic: str, t0_us: int) -> tuple[np.ndarray, np.ndarray]:
    """GT camera-to-world poses of a ``geometry_msgs/PoseStamped`` topic: times (M,) [s since t0] and
    matrices (M, 4, 4)."""
    stamps, matrices = pose_stamped(path, topic)
    return (stamps // NANOSECONDS_PER_MICROSECOND - t0_us) / MICROSECONDS_PER_SECOND, matrices


def depth_images(
    path: Path, topic: str, raw_height: int, raw_width: int, key: str = "dataset.depth_topic"
) -> Iterator[tuple[int, np.ndarray]]:
    """(header stamp [ROS ns], depth (raw_height, raw_width) float32 [m] as stored) of every message of a
    ``sensor_msgs/Image`` ``32FC1`` topic; another encoding or size is an error naming the message."""
    with open_bag(path) as reader:
        connections = _connections(reader, path, topic, (IMAGE,), key, False)
        for index, _, msg in _messages(reader, path, connections, f"topic {topic}"):
            if msg.encoding != "32FC1" or (msg.height, msg.width) != (raw_height, raw_width):
                expected = f"32FC1 depth images of the {raw_width} x {raw_height} sensor"
                found = f"{msg.encoding} {msg.width} x {msg.height}"
                raise input_error(str(path), f"{topic} message {index}", expected, found)
            dtype = ">f4" if msg.is_bigendian else "<f4"
            image = np.frombuffer(bytes(msg.data), dtype=dtype).reshape(msg.height, msg.step // 4)
            yield _stamp_ns(msg.header.stamp), image[:, :raw_width].astype(np.float32)


def iter_depth(
    path: Path, topic: str, t0_us: int, sensor: SensorCamera, subsample: int
) -> Iterator[DepthFrame]:
    """GT depth frames of a ``32FC1`` ``sensor_msgs/Image`` topic on the output grid (module docstring)."""
    crop, cam = sensor.crop, sensor.camera
    rows = crop.top + subsample * np.arange(cam.height) + subsample // 2
    cols = crop.left + subsample * np.arange(cam.width) + subsample // 2
    for stamp, image in depth_images(path, topic, cam.raw_height, cam.raw_width):
        depth = image[np.ix_(rows, cols)]
        depth[~(depth > 0) | ~np.isfinite(depth)] = 0.0
        t = (stamp // NANOSECONDS_PER_MICROSECOND - t0_us) / MICROSECONDS_PER_SECOND
        yield DepthFrame(t=t, depth=depth)


def check_topic_names(cfg: dict, key: str, names: tuple[str, ...]) -> dict:
    """``dataset.<key>``, a mapping holding a topic name (a string) for each of ``names``."""
    topics = cfg.get(key)
    if not isinstance(topics, dict) or not all(isinstance(topics.get(n), str) for n in names):
        expected = f"a mapping of ROS topic names with keys {list(names)}"
        raise input_error(f"dataset.{key}", key, expected, repr(topics))
    return topics


def validate(cfg: dict) -> None:
    """Check a ``dataset=rosbag`` config before reading: the single-sensor keys
    (:func:`~evdepth.data.sources.sensor.validate_sensor_config`), ``chunk_events`` >= 1,
    ``max_time_gap_s`` > 0, the topics null or strings."""
    validate_sensor_config(cfg, "a ROS bag (.bag file or ROS 2 folder)")
    check_int("dataset.chunk_events", "chunk_events", cfg.get("chunk_events"), low=1)
    check_positive("dataset.max_time_gap_s", "max_time_gap_s", cfg.get("max_time_gap_s"))
    for key in ("events_topic", "camera_info_topic", "pose_topic", "depth_topic", "gt_path"):
        if cfg.get(key) is not None and not isinstance(cfg[key], str):
            raise input_error(f"dataset.{key}", key, "a topic name (gt_path: a bag) or null", repr(cfg[key]))


def recording(cfg: dict) -> Recording:
    """The :class:`Recording` of the bag ``dataset.path``, from its first to its last event."""
    validate(cfg)
    path = Path(cfg["path"])
    topic = event_topic(path, cfg.get("events_topic"))
    max_gap_us = round(cfg["max_time_gap_s"] * MICROSECONDS_PER_SECOND)
    scan = scan_events(path, topic, max_gap_us)
    carried = camera_info(path, cfg.get("camera_info_topic"))
    sensor = sensor_camera(cfg, camera_model(cfg, topic.width, topic.height, carried))
    chunk_events, t0 = cfg["chunk_events"], scan.t_first_us

    def events() -> Iterator[EventChunk]:
        return iter_events(path, topic, chunk_events, t0)

    gt_path = Path(cfg["gt_path"]) if cfg.get("gt_path") is not None else path
    depth = None
    if cfg.get("depth_topic") is not None:
        depth_topic, subsample = cfg["depth_topic"], cfg["subsample"]

        def depth() -> Iterator[DepthFrame]:
            return iter_depth(gt_path, depth_topic, t0, sensor, subsample)

    gt_poses = poses(gt_path, cfg["pose_topic"], t0) if cfg.get("pose_topic") is not None else None
    bags = [path] if gt_path == path else [path, gt_path]
    files = [f for bag in bags for f in ([bag] if bag.is_file() else sorted(bag.rglob("*")))]
    if cfg.get("calibration") is not None:
        files.append(Path(cfg["calibration"]))
    return Recording(
        name=path.stem,
        camera=sensor.camera,
        t_start=0.0,
        t_end=(scan.t_last_us - scan.t_first_us + 1) / MICROSECONDS_PER_SECOND,
        events=events,
        depth=depth,
        poses=gt_poses,
        events_source=f"{path}: {topic.topic}",
        input_files=tuple(str(f) for f in files if f.is_file()),
        provenance={
            "source": "rosbag",
            "file": str(path),
            "events_topic": topic.topic,
            "events_type": topic.msgtype,
            "event_messages": scan.messages,
            "gt_path": str(gt_path),
            "camera_info_topic": cfg.get("camera_info_topic"),
            "pose_topic": cfg.get("pose_topic"),
            "depth_topic": cfg.get("depth_topic"),
            "n_events": scan.n_events,
            "t0_us": t0,
            **sensor.provenance(cfg),
        },
    )


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """The one (``dataset.split``, :class:`Recording`) pair of the bag ``dataset.path``."""
    return [(cfg["split"], recording(cfg))]
