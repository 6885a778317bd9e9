"""The ROS bag reader on bags written with ``rosbags``' own writers (ROS 1 ``.bag`` and ROS 2 sqlite3
folders): dvs_msgs/EventArray and event_camera_msgs/EventPacket (EVT 3.0 payloads checked against the
independent word decode of tests/data/sources/evt_words.py), CameraInfo calibration, PoseStamped poses,
32FC1 depth; bad input; ``evdepth-data dataset=rosbag_mvsec`` end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bag_writer import HEIGHT, T0_NS, WIDTH, BagWriter
from evt_words import decode_evt3, encode_evt3, random_events
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from source_helpers import convert_with_evdepth_data

from evdepth.data.sources import rosbag
from evdepth.errors import EvdepthInputError

K = [200.0, 0.0, 172.5, 0.0, 201.0, 129.5, 0.0, 0.0, 1.0]


def compose_dataset(preset: str, *overrides: str) -> dict:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="data", overrides=[f"dataset={preset}", *overrides])
    return OmegaConf.to_container(cfg.dataset, resolve=True)


def mvsec_like_bag(path: Path, events, ros1: bool = True, gt_path: Path | None = None) -> np.ndarray:
    """A bag in MVSEC's topic layout: 4 EventArray messages, CameraInfo, and 3 poses and 2 depth images in
    the same bag or, as MVSEC publishes them, in a second one (``gt_path``)."""
    t_us, x, y, p = events
    t_ns = T0_NS + t_us * 1000
    depth = np.full((HEIGHT, WIDTH), 5.0, np.float32)
    depth[:, :100] = np.nan

    def write_gt(bag: BagWriter) -> None:
        for k in range(3):  # translation along x, then a 90 deg turn about z
            quaternion = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)) if k == 2 else (0.0, 0.0, 0.0, 1.0)
            bag.pose("/davis/left/pose", T0_NS + k * 20_000_000, (float(k), 0.0, 0.0), quaternion)
        for k in (1, 3):
            bag.depth("/davis/left/depth_image_rect", T0_NS + k * 10_000_000, depth)

    with BagWriter(path, ros1) as bag:
        bag.camera_info("/davis/left/camera_info", T0_NS, K)
        for part in np.array_split(np.arange(len(t_us)), 4):
            bag.event_array("/davis/left/events", t_ns[part], x[part], y[part], p[part])
        if gt_path is None:
            write_gt(bag)
    if gt_path is not None:
        with BagWriter(gt_path, ros1) as bag:
            write_gt(bag)
    return depth


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_an_event_array_bag_reads_events_calibration_poses_and_depth(ros1, tmp_path):
    events = random_events(np.random.default_rng(5), 2000, WIDTH, HEIGHT, span=40_000)
    path = tmp_path / ("outdoor.bag" if ros1 else "outdoor")
    mvsec_like_bag(path, events, ros1)
    [(_, rec)] = rosbag.recordings(
        compose_dataset("rosbag_mvsec", f"dataset.path={path}", "dataset.chunk_events=600")
    )
    chunks = list(rec.events())
    assert [len(c) for c in chunks] == [1000, 1000]  # whole messages of 500 events, >= 600 a chunk
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_array_equal(np.round(t * 1e6).astype(np.int64), events[0] - events[0][0])
    np.testing.assert_array_equal(np.concatenate([c.x for c in chunks]), events[1])
    np.testing.assert_array_equal(np.concatenate([c.y for c in chunks]), events[2])
    np.testing.assert_array_equal(np.concatenate([c.p for c in chunks]), np.where(events[3] == 1, 1, -1))
    assert rec.provenance["t0_us"] == T0_NS // 1000 + events[0][0] and rec.provenance["event_messages"] == 4
    assert set(rec.input_files) == (
        {str(path)} if ros1 else {str(f) for f in path.iterdir()}
    )  # the cache key
    # The calibration is the CameraInfo's K; 346 x 260 is cropped to 344 x 256 (a multiple of 8), centred.
    assert rec.provenance["camera"].startswith("CameraInfo /davis/left/camera_info")
    assert rec.provenance["crop"] == [2, 1, 258, 345] and (rec.camera.height, rec.camera.width) == (256, 344)
    np.testing.assert_allclose(rec.camera.K, [[200.0, 0, 171.5], [0, 201.0, 127.5], [0, 0, 1]])
    times, matrices = rec.poses
    t0 = events[0][0] / 1e6
    np.testing.assert_allclose(times, np.array([0.0, 0.02, 0.04]) - t0)
    np.testing.assert_allclose(matrices[1][:3, 3], [1.0, 0, 0])
    np.testing.assert_allclose(matrices[2][:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    frames = list(rec.depth())
    assert [round(f.t + t0, 6) for f in frames] == [0.01, 0.03]
    assert frames[0].depth.shape == (256, 344)
    # Output column u samples raw column 1 + u: NaN (invalid, 0) left of raw column 100.
    np.testing.assert_array_equal(frames[0].depth[0, :99], 0.0)
    np.testing.assert_array_equal(frames[0].depth[:, 99:], 5.0)


def test_an_event_packet_bag_decodes_evt3_payloads_like_the_reference(tmp_path):
    events = random_events(np.random.default_rng(6), 3000, 1280, 720, t0=10_000, span=60_000)
    time_base_ns = T0_NS
    path = tmp_path / "prophesee_ros2"
    payloads = []
    with BagWriter(path, ros1=False) as bag:
        Packet = bag.type(rosbag.EVENT_PACKET)
        for k, part in enumerate(np.array_split(np.arange(3000), 5)):
            payload = encode_evt3(*(column[part] for column in events))
            payloads.append(payload)
            msg = Packet(
                header=bag.header(T0_NS + k),
                height=720,
                width=1280,
                seq=k,
                time_base=time_base_ns,
                encoding="evt3",
                is_bigendian=False,
                events=np.frombuffer(payload, dtype=np.uint8),
            )
            bag.write("/event_camera/events", rosbag.EVENT_PACKET, T0_NS + k, msg)
    cfg = compose_dataset("rosbag", f"dataset.path={path}", "dataset.subsample=4")
    [(_, rec)] = rosbag.recordings(cfg)  # the bag's only event topic
    t_ref, x_ref, y_ref, p_ref = decode_evt3(b"".join(payloads))
    chunks = list(rec.events())
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_array_equal(
        np.round(t * 1e6).astype(np.int64) + rec.provenance["t0_us"], time_base_ns // 1000 + t_ref
    )
    np.testing.assert_array_equal(np.concatenate([c.x for c in chunks]), x_ref)
    np.testing.assert_array_equal(np.concatenate([c.y for c in chunks]), y_ref)
    np.testing.assert_array_equal(np.concatenate([c.p for c in chunks]), np.where(p_ref == 1, 1, -1))
    assert rec.provenance["events_type"] == rosbag.EVENT_PACKET and (rec.camera.height, rec.camera.width) == (
        176,
        320,
    )


def test_bad_bags_are_named_with_the_topic_or_message(tmp_path):
    events = random_events(np.random.default_rng(8), 400, WIDTH, HEIGHT)
    good = tmp_path / "good.bag"
    mvsec_like_bag(good, events)

    def read(path: Path, *overrides: str):
        return rosbag.recordings(compose_dataset("rosbag", f"dataset.path={path}", *overrides))

    with pytest.raises(
        EvdepthInputError,
        match=r"good\.bag: field 'dataset\.events_topic'.*topics of type dvs_msgs/msg/EventArray or "
        r"event_camera_msgs/msg/EventPacket: \['/davis/left/events'\], "
        r"found '/dvs/events'",
    ):
        read(good, "dataset.events_topic=/dvs/events")
    other = tmp_path / "camera.bag"  # a RAW file under a .bag name
    other.write_bytes(b"% evt 3.0\n% end\n" + bytes(64))
    with pytest.raises(
        EvdepthInputError, match=r"camera\.bag: field 'file': expected a readable ROS 1 or ROS 2 bag"
    ):
        read(other)
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(EvdepthInputError, match=r"truncated\.bag: field '(file|topic /davis/left/events)'"):
        read(truncated)
    backwards = tmp_path / "backwards.bag"
    t, x, y, p = events
    with BagWriter(backwards, ros1=True) as bag:
        bag.event_array("/dvs/events", T0_NS + t[:200] * 1000, x[:200], y[:200], p[:200])
        bag.event_array("/dvs/events", T0_NS + (t[200:] - 10_000) * 1000, x[200:], y[200:], p[200:])
    with pytest.raises(
        EvdepthInputError, match=r"backwards\.bag: /dvs/events message 1: field 'events\.t'.*at event 200"
    ):
        read(backwards)
    mono = tmp_path / "mono"
    with BagWriter(mono, ros1=False) as bag:
        msg = bag.type(rosbag.EVENT_PACKET)(
            header=bag.header(T0_NS),
            height=720,
            width=1280,
            seq=0,
            time_base=0,
            encoding="mono",
            is_bigendian=False,
            events=np.zeros(8, np.uint8),
        )
        bag.write("/events", rosbag.EVENT_PACKET, T0_NS, msg)
    with pytest.raises(EvdepthInputError, match=r"mono: field 'message 0: encoding'.*\['evt3'\].*'mono'"):
        read(mono)
    with pytest.raises(EvdepthInputError, match=r"nowhere\.bag: field 'dataset\.path'"):
        read(tmp_path / "nowhere.bag")


def test_a_camera_info_with_a_projection_rectifies_onto_it(tmp_path):
    """A rectified camera's CameraInfo (R, P set, as MVSEC's): events go through R onto P[:, :3], the frame of
    its rectified depth; checked on one raw pixel against the pinhole algebra."""
    P = np.array([[150.0, 0.0, 170.0, 0.0], [0.0, 150.0, 130.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    path = tmp_path / "rectified.bag"
    t, x, y, p = random_events(np.random.default_rng(11), 100, WIDTH, HEIGHT)
    with BagWriter(path, ros1=True) as bag:
        bag.camera_info("/davis/left/camera_info", T0_NS, K, P=P)
        bag.event_array("/davis/left/events", T0_NS + t * 1000, x, y, p)
    cfg = compose_dataset(
        "rosbag_mvsec", f"dataset.path={path}", "dataset.pose_topic=null", "dataset.depth_topic=null"
    )
    [(_, rec)] = rosbag.recordings(cfg)
    top, left = rec.provenance["crop"][:2]
    np.testing.assert_allclose(rec.camera.K, [[150.0, 0, 170.0 - left], [0, 150.0, 130.0 - top], [0, 0, 1]])
    assert (
        rec.provenance["K_rect"] == P[:, :3].tolist()
        and "rectified by its R and P" in rec.provenance["camera"]
    )
    fx, fy, cx, cy = K[0], K[4], K[2], K[5]
    expected = [150.0 * (200 - cx) / fx + 170.0 - left, 150.0 * (100 - cy) / fy + 130.0 - top]
    np.testing.assert_allclose(rec.camera.raw_to_rect[100, 200], expected, atol=1e-3)


def test_ros_seconds_are_the_correctly_rounded_decimal_from_2_to_the_29_seconds_on():
    """``ros_seconds`` is rospy's ``to_sec()``; from 2^29 s on it equals the exact decimal ``secs.nsecs``
    correctly rounded (Python's int division and float parsing both round correctly)."""
    rng = np.random.default_rng(3)
    ns = rng.integers(2**29 * 10**9, 2**32 * 10**9, 20_000, dtype=np.int64)
    ns[:4] = [2**29 * 10**9, 1_540_000_000_123_456_789, 1_504_645_177_400_000_000, 2**32 * 10**9 - 1]
    seconds = rosbag.ros_seconds(ns)
    assert seconds.tolist() == [int(n) / 10**9 for n in ns]
    assert seconds.tolist() == [float(f"{n // 10**9}.{n % 10**9:09d}") for n in ns]
    assert seconds.tolist() == [float(n // 10**9) + float(n % 10**9) / 1e9 for n in ns]  # genpy to_sec


def test_the_ros1_fast_path_declines_bytes_of_another_layout():
    assert rosbag.ros1_event_array(b"short") is None
    header = (0).to_bytes(4, "little") * 3 + (2).to_bytes(4, "little") + b"id" + bytes(8)
    one_event = header + (1).to_bytes(4, "little") + bytes(13)
    t, x, y, on = rosbag.ros1_event_array(one_event)
    assert (t.tolist(), x.tolist(), on.tolist()) == ([0], [0], [False])
    assert rosbag.ros1_event_array(one_event + b"x") is None  # a count that does not fit the bytes


def test_the_presets_name_the_published_topics():
    mvsec = compose_dataset("rosbag_mvsec", "dataset.path=x.bag")
    assert mvsec["kind"] == "rosbag" and mvsec["events_topic"] == "/davis/left/events"
    assert (
        mvsec["depth_topic"] == "/davis/left/depth_image_rect" and mvsec["pose_topic"] == "/davis/left/pose"
    )
    uzh = compose_dataset("rosbag_uzh_fpv", "dataset.path=x.bag")
    assert uzh["events_topic"] == "/dvs/events" and uzh["pose_topic"] == "/groundtruth/pose"
    rosbag.validate(mvsec)
    rosbag.validate(uzh)


def test_evdepth_data_converts_an_mvsec_layout_bag_end_to_end(tmp_path):
    from evdepth.data.format import SequenceFile

    events = random_events(np.random.default_rng(9), 3000, WIDTH, HEIGHT, span=40_000)
    path, gt_path = tmp_path / "outdoor_day2_data.bag", tmp_path / "outdoor_day2_gt.bag"
    mvsec_like_bag(path, events, gt_path=gt_path)
    cached, written = convert_with_evdepth_data(
        tmp_path, "dataset=rosbag_mvsec", f"dataset.path={path}", f"dataset.gt_path={gt_path}"
    )
    [seq] = cached.files["train"]
    with SequenceFile(seq, check="index") as sf:
        assert (sf.height, sf.width) == (256, 344) and sf.n_bins == 4
        assert sf.depth_edges is not None and len(sf.depth_edges) == 2
        assert "cam_pose" in sf.gt_fields
    assert any(p.name.endswith("_depth.png") for p in written)


def test_an_error_late_in_a_conversion_leaves_nothing_in_the_cache(tmp_path):
    """The depth topic is read after the events are written: its error must not leave a partial file."""
    from evdepth.apps.data import run

    path = tmp_path / "outdoor.bag"
    mvsec_like_bag(path, random_events(np.random.default_rng(10), 500, WIDTH, HEIGHT))
    overrides = [
        "dataset=rosbag_mvsec",
        f"dataset.path={path}",
        "dataset.depth_topic=/davis/left/events",
        f"cache_root={tmp_path / 'cache'}",
        "num_workers=0",
        "progress=false",
    ]
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=overrides)
    with pytest.raises(
        EvdepthInputError, match=r"outdoor\.bag: field 'dataset\.depth_topic'.*sensor_msgs/msg/Image"
    ):
        run(cfg, tmp_path / "run")
    assert (tmp_path / "cache").is_dir() and not [p for p in (tmp_path / "cache").rglob("*") if p.is_file()]
