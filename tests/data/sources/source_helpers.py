"""Helpers of the source tests (a uniquely named module, unlike ``conftest``): files in the published layouts
of MVSEC, DSEC and UZH-FPV at any sensor size (the reader tests use tiny sensors, the end-to-end tests the
real ones), a moving textured scene to fill them with, and tiny cameras/recordings for the converter tests.

MVSEC layout (keys and dtypes as in the released files): ``<seq>_data.hdf5`` with ``davis/left/events``
(N, 4) float64 columns x, y, t, p; ``<seq>_gt.hdf5`` with ``davis/left/depth_image_rect`` (M, H, W)
float32 (NaN = invalid), ``davis/left/depth_image_rect_ts`` (M,) float64, ``davis/left/pose`` (P, 4, 4)
float64, ``davis/left/pose_ts`` (P,) float64; ``<scene>_calib/`` with the Kalibr camchain and the
``_left_{x,y}_map.txt`` files (H rows of W values).

DSEC layout of one sequence folder: ``events/left/events.h5`` (``events/{t,x,y,p}`` uint32 µs / uint16 /
uint16 / uint8, ``ms_to_idx`` uint64, ``t_offset`` int64 µs; Blosc-compressed), ``events/left/rectify_map.h5``
(``rectify_map`` float32 (H, W, 2)), ``calibration/cam_to_cam.yaml``, and for training sequences
``disparity/event/<index:06d>.png`` (uint16 disparity x 256) with ``disparity/timestamps.txt`` (µs).

UZH-FPV layout: ``<seq>/events.txt`` (``t x y p`` lines, t [s], p 0/1, a ``#`` header),
``<seq>/groundtruth.txt`` (``# id timestamp tx ty tz qx qy qz qw``) and a Kalibr camchain with ``T_cam_imu``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import hdf5plugin
import numpy as np
import pytest
import yaml

from evdepth.data.sources.recording import DepthFrame, EventChunk, Recording, RectifiedCamera

# The tiny sensor of the MVSEC tests (the real one is 260 x 346) and its calibration: equidistant with zero
# coefficients, identity rectification, the rectified K below.
RAW_H, RAW_W = 10, 12
FX, FY, CX, CY = 10.0, 10.0, 5.5, 4.5
# The dataset's rectification maps: rectified x = raw x + 0.25, rectified y = raw y - 0.5.
MAP_DX, MAP_DY = 0.25, -0.5
P_RECT = [[12.0, 0.0, 6.0, 0.0], [0.0, 12.0, 5.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
# Crop [top, left, bottom, right] of the tests: 8 x 10 output pixels.
CROP = [0, 1, 8, 11]


def write_camchain(path: Path, resolution: tuple[int, int] = (RAW_W, RAW_H), **overrides: object) -> Path:
    """A Kalibr camchain YAML with one camera ``cam0`` (fields overridable; None removes a field)."""
    cam = {
        "camera_model": "pinhole",
        "distortion_model": "equidistant",
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
        "intrinsics": [FX, FY, CX, CY],
        "resolution": list(resolution),
        "rostopic": "/davis/left/image_raw",
        "rectification_matrix": np.eye(3).tolist(),
        "projection_matrix": P_RECT,
    }
    for key, value in overrides.items():
        if value is None:
            cam.pop(key)
        else:
            cam[key] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({"cam0": cam}))
    return path


def write_maps(folder: Path, scene: str, height: int = RAW_H, width: int = RAW_W) -> None:
    """``<scene>_left_x_map.txt`` / ``_y_map.txt``: rectified x = x + MAP_DX, y = y + MAP_DY per raw pixel."""
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    np.savetxt(folder / f"{scene}_left_x_map.txt", xs + MAP_DX, fmt="%.6f")
    np.savetxt(folder / f"{scene}_left_y_map.txt", ys + MAP_DY, fmt="%.6f")


def write_mvsec(
    root: Path,
    sequence: str,
    events: np.ndarray,
    depth: np.ndarray | None = None,
    depth_ts: np.ndarray | None = None,
    poses: np.ndarray | None = None,
    pose_ts: np.ndarray | None = None,
    *,
    camchain_fields: dict | None = None,
    maps: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Path]:
    """One MVSEC sequence under ``root/<scene>/`` (events (N, 4) x, y, t, p); returns the paths written.

    The calibration is the tiny one (:func:`write_camchain`, :func:`write_maps`) unless ``camchain_fields``
    (fields of ``cam0``, e.g. :func:`davis346_camchain_fields`) and ``maps`` (the rectified x and y of each
    raw pixel, (H, W) each) are given.
    """
    scene = sequence.rstrip("0123456789")
    folder = root / scene
    calib = folder / f"{scene}_calib"
    calib.mkdir(parents=True, exist_ok=True)
    camchain = write_camchain(calib / f"camchain-imucam-{scene}.yaml", **(camchain_fields or {}))
    if maps is None:
        write_maps(calib, scene)
    else:
        for axis, values in zip("xy", maps, strict=True):
            np.savetxt(calib / f"{scene}_left_{axis}_map.txt", values, fmt="%.4f")
    data = folder / f"{sequence}_data.hdf5"
    with h5py.File(data, "w") as f:
        f.create_dataset("davis/left/events", data=np.asarray(events, dtype=np.float64), chunks=True)
    paths = {"data": data, "camchain": camchain, "calib": calib}
    if depth is not None:
        gt = folder / f"{sequence}_gt.hdf5"
        with h5py.File(gt, "w") as f:
            f.create_dataset("davis/left/depth_image_rect", data=np.asarray(depth, dtype=np.float32))
            f.create_dataset("davis/left/depth_image_rect_ts", data=np.asarray(depth_ts, dtype=np.float64))
            f.create_dataset("davis/left/pose", data=np.asarray(poses, dtype=np.float64))
            f.create_dataset("davis/left/pose_ts", data=np.asarray(pose_ts, dtype=np.float64))
        paths["gt"] = gt
    return paths


def mvsec_config(root: Path, **overrides: object) -> dict:
    """A ``dataset=mvsec`` config for the tiny sensor (one test sequence ``outdoor_day1``)."""
    cfg = {
        "kind": "mvsec",
        "name": "mvsec_tiny",
        "root": str(root),
        "raw_height": RAW_H,
        "raw_width": RAW_W,
        "crop": CROP,
        "height": CROP[2] - CROP[0],
        "width": CROP[3] - CROP[1],
        "gt_rows": None,
        "bin_duration": 0.1,
        "bin_cap": None,
        "min_events_per_bin": 1,
        "chunk_events": 3,
        "pose_convention": "camera_to_world",
        "require_gt": True,
        "sequences": {"train": [], "val": [], "test": ["outdoor_day1"]},
        "spans": {},
    }
    cfg.update(overrides)
    return cfg


def identity_camera(height: int, width: int) -> RectifiedCamera:
    """A camera whose output image is the raw sensor (rectified = raw coordinates)."""
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    grid = np.stack([xs, ys], axis=-1)
    K = np.array([[10.0, 0.0, (width - 1) / 2], [0.0, 10.0, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return RectifiedCamera(K, height, width, height, width, grid, grid.copy())


def chunked_recording(
    camera: RectifiedCamera,
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    *,
    chunk: int = 4,
    t_start: float = 0.0,
    t_end: float = 1.0,
    depth: list[DepthFrame] | None = None,
    poses: tuple[np.ndarray, np.ndarray] | None = None,
) -> Recording:
    """A recording that yields the given events in chunks of ``chunk``."""

    def events():
        for a in range(0, len(t), chunk):
            yield EventChunk(
                np.asarray(t[a : a + chunk], dtype=np.float64),
                np.asarray(x[a : a + chunk]),
                np.asarray(y[a : a + chunk]),
                np.asarray(p[a : a + chunk], dtype=np.int8),
            )

    return Recording(
        name="tiny",
        camera=camera,
        t_start=t_start,
        t_end=t_end,
        events=events,
        depth=None if depth is None else (lambda: iter(depth)),
        poses=poses,
        events_source="tiny_events.bin",
    )


def shared_data_file(name: str) -> Path:
    """A real sample file of the shared data folder (``shared/data/README.md``): in ``$EVDEPTH_SHARED_DATA``,
    else in ``shared/data/`` next to or inside the project; skips the test, naming the file, if absent."""
    project = Path(__file__).resolve().parents[3]
    folders = [project.parent / "shared" / "data", project / "shared" / "data"]
    if os.environ.get("EVDEPTH_SHARED_DATA"):
        folders.insert(0, Path(os.environ["EVDEPTH_SHARED_DATA"]))
    for folder in folders:
        if (folder / name).is_file():
            return folder / name
    pytest.skip(f"the real sample file {name} is absent (looked in {', '.join(map(str, folders))})")


# --- The real sensors and a scene to record with them

#: The DAVIS346 of MVSEC and UZH-FPV: 260 x 346 px, with intrinsics like MVSEC's left camera [px].
DAVIS346_H, DAVIS346_W = 260, 346
DAVIS346_K = np.array([[226.4, 0.0, 173.6], [0.0, 226.2, 133.7], [0.0, 0.0, 1.0]])
#: DSEC's event cameras: 480 x 640 px, with intrinsics like camRect0 of the real cam_to_cam.yaml [px].
DSEC_H, DSEC_W = 480, 640
DSEC_K = np.array([[583.3, 0.0, 336.8], [0.0, 583.3, 220.9], [0.0, 0.0, 1.0]])
#: DSEC's event-camera stereo baseline [m] (the real calibration's 0.599 m, rounded).
DSEC_BASELINE = 0.6


def fisheye_maps(K: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The maps of an equidistant camera with zero coefficients rectified to its own K (R = I), by OpenCV:
    ``raw_to_rect`` (H, W, 2), the rectified (x, y) of each raw pixel (what MVSEC's map files hold), and
    ``rect_to_raw`` (H, W, 2), the raw (x, y) each rectified pixel sees."""
    D = np.zeros(4)
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    raw = np.stack([xs, ys], axis=-1).reshape(-1, 1, 2)
    rect = cv2.fisheye.undistortPoints(raw, K, D, R=np.eye(3), P=K).reshape(height, width, 2)
    map_x, map_y = cv2.fisheye.initUndistortRectifyMap(K, D, np.eye(3), K, (width, height), cv2.CV_32FC1)
    return rect, np.stack([map_x, map_y], axis=-1).astype(np.float64)


def davis346_camchain_fields(K: np.ndarray = DAVIS346_K) -> dict:
    """``cam0`` fields of an MVSEC camchain for the DAVIS346: equidistant with zero coefficients, R = I,
    the projection matrix [K | 0] (for :func:`write_mvsec`'s ``camchain_fields``)."""
    return {
        "resolution": [DAVIS346_W, DAVIS346_H],
        "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
        "projection_matrix": np.hstack([K, np.zeros((3, 1))]).tolist(),
    }


@dataclass(frozen=True)
class StripeScene:
    """A camera sliding along its x axis at ``speed`` [m/s] past a plane textured with vertical stripes, whose
    z-depth grows linearly from ``near`` [m] at the top row to ``far`` at the bottom row (of the rectified
    image). At rectified row y the stripes move at u(y) = -fx · speed / Z(y) [px/s], and their edges fire
    the events (``rate`` per second, polarity +1 on rising, -1 on falling edges); a share ``noise`` of the
    events is at random pixels. Camera-to-world poses: identity rotation, translation (speed · t, 0, 0).
    """

    height: int
    width: int
    fx: float
    speed: float = 1.0
    near: float = 4.0
    far: float = 12.0
    period: float = 24.0
    rate: float = 2.0e5
    noise: float = 0.05

    def depth(self) -> np.ndarray:
        """The GT z-depth (H, W) float32 [m] on the rectified grid."""
        rows = self.near + (self.far - self.near) * np.arange(self.height) / (self.height - 1)
        return np.repeat(rows[:, None], self.width, axis=1).astype(np.float32)

    def events(self, t0: float, duration: float, seed: int) -> tuple[np.ndarray, ...]:
        """Events in [t0, t0 + duration): t (N,) sorted [s], x, y (N,) rectified pixel coordinates (float
        in [0, W) x [0, H)), p (N,) in {-1, +1}."""
        rng = np.random.default_rng(seed)
        n = int(self.rate * duration)
        t = np.sort(rng.uniform(t0, t0 + duration, n))
        y = rng.integers(0, self.height, n)
        edge = rng.integers(0, int(2 * self.width / self.period) + 1, n)
        u = -self.fx * self.speed / self.depth()[y, 0]
        x = np.mod(edge * self.period / 2 + u * (t - t0), self.width)
        p = np.where(edge % 2 == 0, 1, -1)
        noisy = rng.random(n) < self.noise
        x[noisy] = rng.uniform(0, self.width, int(noisy.sum()))
        p[noisy] = rng.choice([-1, 1], int(noisy.sum()))
        return t, x, y.astype(np.float64), p

    def camera_to_world(self, t: np.ndarray, t0: float) -> np.ndarray:
        """Poses (M, 4, 4) at times ``t`` [s], the camera at the origin at ``t0``."""
        poses = np.tile(np.eye(4), (len(t), 1, 1))
        poses[:, 0, 3] = self.speed * (np.asarray(t) - t0)
        return poses


def raw_pixels(
    rect_to_raw: np.ndarray, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The raw pixel (x, y) (int64) each rectified position sees (the nearest rectified pixel's map entry,
    rounded) and the mask of those on the sensor."""
    height, width = rect_to_raw.shape[:2]
    rows = np.clip(np.round(y).astype(np.int64), 0, height - 1)
    cols = np.clip(np.round(x).astype(np.int64), 0, width - 1)
    raw = np.round(rect_to_raw[rows, cols])
    inside = (raw[:, 0] >= 0) & (raw[:, 0] < width) & (raw[:, 1] >= 0) & (raw[:, 1] < height)
    return raw[:, 0].astype(np.int64), raw[:, 1].astype(np.int64), inside


# --- DSEC


def dsec_ms_to_idx(t_us: np.ndarray) -> np.ndarray:
    """DSEC's definition: the index of the first event with t >= ms * 1000, for ms = 0 .. last."""
    return np.searchsorted(t_us, np.arange(int(t_us[-1]) // 1000 + 1) * 1000, side="left").astype(np.uint64)


def write_dsec_events_h5(path: Path, events: np.ndarray, t_offset: int, drop: str | None = None) -> None:
    """``events/left/events.h5`` of (N, 4) int64 rows (t µs after ``t_offset``, x, y, p 0/1); ``drop`` leaves
    out one dataset (``events/<name>`` or ``ms_to_idx``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    blosc = hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
    with h5py.File(path, "w") as f:
        columns = {"t": np.uint32, "x": np.uint16, "y": np.uint16, "p": np.uint8}
        for i, (name, dtype) in enumerate(columns.items()):
            if drop != f"events/{name}":
                f.create_dataset(f"events/{name}", data=events[:, i].astype(dtype), chunks=True, **blosc)
        if drop != "ms_to_idx":
            f.create_dataset("ms_to_idx", data=dsec_ms_to_idx(events[:, 0]), chunks=True, **blosc)
        f.create_dataset("t_offset", data=np.int64(t_offset))


def dsec_calibration_doc(
    K_raw: Sequence[float],
    K_rect: Sequence[float],
    baseline_inverse: float,
    raw: tuple[int, int],
    rect: tuple[int, int],
    model: str = "radtan",
) -> dict:
    """A ``cam_to_cam.yaml`` document: ``K_*`` as (fx, fy, cx, cy), resolutions (width, height), zero
    distortion, R_rect0 = I, and Q ``cams_03`` with Q[3, 2] = 1 / baseline [1/m]."""
    camera = {"camera_type": "event", "camera_location": "left", "is_rectified": False}
    return {
        "intrinsics": {
            "cam0": {
                **camera,
                "camera_model": "pinhole",
                "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
                "distortion_model": model,
                "resolution": list(raw),
                "camera_matrix": [float(v) for v in K_raw],
            },
            "camRect0": {
                **camera,
                "is_rectified": True,
                "camera_model": "pinhole",
                "camera_matrix": [float(v) for v in K_rect],
                "resolution": list(rect),
            },
        },
        "extrinsics": {"R_rect0": np.eye(3).tolist()},
        "disparity_to_depth": {
            "cams_03": [
                [1.0, 0.0, 0.0, -float(K_rect[2])],
                [0.0, 1.0, 0.0, -float(K_rect[3])],
                [0.0, 0.0, 0.0, float(K_rect[0])],
                [0.0, 0.0, float(baseline_inverse), -0.0],
            ]
        },
    }


def write_dsec_sequence(
    folder: Path,
    events: np.ndarray,
    t_offset: int,
    rectify_map: np.ndarray,
    calibration: dict,
    disparity: Sequence[tuple[int, np.ndarray]] | None = None,
) -> Path:
    """One DSEC sequence folder: events (N, 4) as in :func:`write_dsec_events_h5`, the rectify map
    (H, W, 2) float32, the calibration document, and for a training sequence its disparity maps as
    (timestamp µs on the ``t + t_offset`` clock, uint16 image of disparity x 256), named ``<2 i:06d>.png``
    as DSEC names them (its disparity runs at half the image rate)."""
    write_dsec_events_h5(folder / "events" / "left" / "events.h5", events, t_offset)
    with h5py.File(folder / "events" / "left" / "rectify_map.h5", "w") as f:
        f.create_dataset("rectify_map", data=np.asarray(rectify_map, dtype=np.float32))
    (folder / "calibration").mkdir(parents=True)
    (folder / "calibration" / "cam_to_cam.yaml").write_text(yaml.safe_dump(calibration))
    if disparity is not None:
        (folder / "disparity" / "event").mkdir(parents=True)
        for i, (_, image) in enumerate(disparity):
            cv2.imwrite(str(folder / "disparity" / "event" / f"{2 * i:06d}.png"), image.astype(np.uint16))
        stamps = "".join(f"{t}\n" for t, _ in disparity)
        (folder / "disparity" / "timestamps.txt").write_text(stamps)
    return folder


# --- UZH-FPV


def write_uzh_camchain(
    path: Path,
    intrinsics: Sequence[float],
    resolution: tuple[int, int],
    T_cam_imu: Sequence[Sequence[float]],
    model: str = "pinhole",
    distortion: str = "equidistant",
) -> Path:
    """The Kalibr camchain of ``indoor_forward_calib_davis``: ``cam0`` with ``T_cam_imu`` and a timeshift."""
    cam0 = {
        "T_cam_imu": [list(map(float, row)) for row in T_cam_imu],
        "cam_overlaps": [],
        "camera_model": model,
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
        "distortion_model": distortion,
        "intrinsics": [float(v) for v in intrinsics],
        "resolution": list(resolution),
        "rostopic": "/dvs/image_raw",
        "timeshift_cam_imu": 0.002,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({"cam0": cam0}))
    return path


def write_uzh_sequence(folder: Path, events: np.ndarray, groundtruth: np.ndarray) -> Path:
    """``events.txt`` of (N, 4) rows (t [s], x, y, p 0/1) and ``groundtruth.txt`` of (M, 9) rows
    (id, timestamp, tx, ty, tz, qx, qy, qz, qw), each with its header line."""
    folder.mkdir(parents=True)
    with (folder / "events.txt").open("w") as f:
        f.write("# timestamp x y polarity\n")
        np.savetxt(f, np.asarray(events), fmt=["%.6f", "%d", "%d", "%d"])
    with (folder / "groundtruth.txt").open("w") as f:
        f.write("# id timestamp tx ty tz qx qy qz qw\n")
        for row in np.asarray(groundtruth):
            f.write(" ".join(f"{v}" for v in [int(row[0]), *row[1:]]) + "\n")
    return folder


def convert_with_evdepth_data(tmp_path: Path, *dataset: str) -> tuple[object, list[Path]]:
    """``evdepth-data <dataset overrides>`` (its ``run``) into ``tmp_path/cache``, previewing 2 bins of one
    sequence into ``tmp_path/run``; returns the cached dataset and the preview PNGs."""
    from hydra import compose, initialize_config_module

    from evdepth.apps.data import run

    overrides = [
        *dataset,
        f"cache_root={tmp_path / 'cache'}",
        "num_workers=0",
        "progress=false",
        "preview.bins=2",
        "preview.sequences=1",
    ]
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=overrides)
    return run(cfg, tmp_path / "run")
