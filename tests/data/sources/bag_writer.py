"""A writer of ROS 1 bag files and ROS 2 bag folders with ``rosbags``' own writers and the reader's typestore
(:func:`evdepth.data.sources.rosbag.typestore`): dvs_msgs/EventArray, CameraInfo, PoseStamped and 32FC1
depth images, as the rpg DVS driver, MVSEC and UZH-FPV publish them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evdepth.data.sources import rosbag

WIDTH, HEIGHT = 346, 260  # a DAVIS 346, as in MVSEC and UZH-FPV
T0_NS = 1_500_000_000 * 10**9  # a ROS time [ns]


class BagWriter:
    """A ROS 1 bag file or ROS 2 folder written with ``rosbags``' writer and the reader's typestore."""

    def __init__(self, path: Path, ros1: bool = True, width: int = WIDTH, height: int = HEIGHT):
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import Writer as Writer2

        self.ros1, self.store = ros1, rosbag.typestore(ros1)
        self.writer = Writer1(path) if ros1 else Writer2(path, version=9)
        self.connections: dict[str, object] = {}
        self.width, self.height = width, height

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def type(self, name: str):
        return self.store.types[name]

    def time(self, ns: int):
        return self.type("builtin_interfaces/msg/Time")(sec=ns // 10**9, nanosec=ns % 10**9)

    def header(self, ns: int):
        fields = {"stamp": self.time(ns), "frame_id": "cam"}
        return self.type("std_msgs/msg/Header")(**({"seq": 0, **fields} if self.ros1 else fields))

    def write(self, topic: str, msgtype: str, ns: int, msg) -> None:
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        serialize = self.store.serialize_ros1 if self.ros1 else self.store.serialize_cdr
        self.writer.write(self.connections[topic], ns, serialize(msg, msgtype))

    def event_array(self, topic: str, t_ns, x, y, p) -> None:
        Event = self.type("dvs_msgs/msg/Event")
        events = [
            Event(x=int(a), y=int(b), ts=self.time(int(t)), polarity=bool(c))
            for t, a, b, c in zip(t_ns, x, y, p, strict=True)
        ]
        msg = self.type(rosbag.EVENT_ARRAY)(
            header=self.header(int(t_ns[-1])), height=self.height, width=self.width, events=events
        )
        self.write(topic, rosbag.EVENT_ARRAY, int(t_ns[-1]), msg)

    def camera_info(self, topic: str, ns: int, K: list[float], P: np.ndarray | None = None) -> None:
        info = self.type(rosbag.CAMERA_INFO)
        roi = self.type("sensor_msgs/msg/RegionOfInterest")(
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        matrices = {
            "D": np.zeros(5),
            "K": np.array(K),
            "R": np.eye(3).ravel(),
            "P": np.zeros(12) if P is None else P.ravel(),
        }
        if not self.ros1:
            matrices = {k.lower(): v for k, v in matrices.items()}
        msg = info(
            header=self.header(ns),
            height=self.height,
            width=self.width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **matrices,
        )
        self.write(topic, rosbag.CAMERA_INFO, ns, msg)

    def pose(self, topic: str, ns: int, position, quaternion) -> None:
        Point, Quat = self.type("geometry_msgs/msg/Point"), self.type("geometry_msgs/msg/Quaternion")
        pose = self.type("geometry_msgs/msg/Pose")(position=Point(*position), orientation=Quat(*quaternion))
        self.write(
            topic, rosbag.POSE_STAMPED, ns, self.type(rosbag.POSE_STAMPED)(header=self.header(ns), pose=pose)
        )

    def depth(self, topic: str, ns: int, depth: np.ndarray) -> None:
        data = depth.astype("<f4").tobytes()
        msg = self.type(rosbag.IMAGE)(
            header=self.header(ns),
            height=self.height,
            width=self.width,
            encoding="32FC1",
            is_bigendian=0,
            step=4 * self.width,
            data=np.frombuffer(data, dtype=np.uint8),
        )
        self.write(topic, rosbag.IMAGE, ns, msg)
