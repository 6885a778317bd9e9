"""DSEC calibration (:mod:`evdepth.data.sources.dsec`): the left event camera of ``cam_to_cam.yaml``, its
rectify map, and the rectified camera built from them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evdepth.data.sources.dsec_disparity import DISPARITY_SCALE
from evdepth.data.sources.dsec_events import open_h5
from evdepth.data.sources.recording import RectifiedCamera
from evdepth.data.sources.text_files import read_yaml
from evdepth.errors import input_error
from evdepth.geometry.distortion import DistortedCamera, rectification_maps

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
    with open_h5(path) as f:
        if "rectify_map" not in f:
            raise input_error(str(path), "rectify_map", "a dataset of the DSEC rectify-map layout", "missing")
        dataset = f["rectify_map"]
        if dataset.shape != (raw_height, raw_width, 2):
            expected = f"shape ({raw_height}, {raw_width}, 2) (the resolution of {RAW_CAMERA})"
            raise input_error(str(path), "rectify_map", expected, dataset.shape)
        return np.asarray(dataset[...], dtype=np.float32)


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
