"""Rectification maps of distorted cameras (OpenCV), for real event cameras (docs/design.md §9.4).

A :class:`DistortedCamera` is the raw sensor's model (pinhole intrinsics + distortion). Rectification by a
rotation ``R`` (3, 3) (the stereo rectification rotation, identity for a monocular camera) and a new
projection ``P`` (3, 3) or (3, 4) (``P[:, :3]`` = the rectified K) gives two maps
(:func:`rectification_maps`):

- ``raw_to_rect`` (raw_height, raw_width, 2) float32: the rectified (x, y) of each raw pixel centre, NaN
  where the model cannot undistort it (to rectify events);
- ``rect_to_raw`` (height, width, 2) float32: the raw (x, y) that each rectified pixel sees (to remap images
  counted on raw pixels with ``cv2.remap``).

Models (``DISTORTION_MODELS``), Kalibr's names: ``equidistant`` (the fisheye model of Kannala-Brandt with
coefficients k1..k4, ``cv2.fisheye``) and ``radtan`` (radial-tangential k1, k2, p1, p2[, k3], ``cv2``).
Pixel centres are at integer coordinates, as in OpenCV. This module imports OpenCV, so it is not
re-exported by :mod:`evdepth.geometry` (whose import must stay light).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evdepth.errors import input_error

DISTORTION_MODELS = ("equidistant", "radtan")
_COEFF_COUNTS = {"equidistant": (4,), "radtan": (4, 5)}
#: A calibration whose rectified image has fewer than this share of its pixels seeing the raw sensor is
#: refused as degenerate (real calibrations are well above 0.8; a distortion k1 = 1e6 squeezed the sensor into
#: 27 columns).
MIN_RECTIFIED_SHARE = 0.5
# Tolerance of the rectification rotation's orthonormality (R R^T = I).
_ROTATION_TOLERANCE = 1e-3
# cv2.undistortPoints stopping rule (radtan inversion): iterations, residual [normalised units].
_RADTAN_ITERATIONS = 100
_RADTAN_EPSILON = 1e-10


@dataclass(frozen=True)
class DistortedCamera:
    """A raw camera: pinhole intrinsics [px], distortion model and coefficients, sensor size [px].

    Attributes:
        fx, fy, cx, cy: raw intrinsics (Kalibr ``intrinsics: [fu, fv, pu, pv]``).
        model: one of :data:`DISTORTION_MODELS`.
        coeffs: distortion coefficients (equidistant: k1..k4; radtan: k1, k2, p1, p2[, k3]).
        width, height: sensor size (Kalibr ``resolution: [width, height]``).
        source: the file (and field) the model came from, named in errors.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    model: str
    coeffs: tuple[float, ...]
    width: int
    height: int
    source: str = "camera"

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_MODELS:
            raise input_error(
                self.source, "distortion_model", f"one of {list(DISTORTION_MODELS)}", repr(self.model)
            )
        if len(self.coeffs) not in _COEFF_COUNTS[self.model]:
            counts = " or ".join(str(c) for c in _COEFF_COUNTS[self.model])
            raise input_error(
                self.source,
                "distortion_coeffs",
                f"{counts} coefficients for model '{self.model}'",
                f"{len(self.coeffs)} coefficients",
            )
        values = (self.fx, self.fy, self.cx, self.cy, *self.coeffs)
        if not all(np.isfinite(values)) or self.fx <= 0 or self.fy <= 0:
            raise input_error(self.source, "intrinsics", "finite intrinsics with fx, fy > 0", values)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 raw pinhole matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """Distortion coefficients in OpenCV's layout: (4, 1) for fisheye, (n,) for radtan."""
        d = np.asarray(self.coeffs, dtype=np.float64)
        return d.reshape(4, 1) if self.model == "equidistant" else d


def _check_rectification(
    camera: DistortedCamera, R: np.ndarray, P: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise input_error(camera.source, "rectification_matrix", "a finite 3 x 3 matrix", f"shape {R.shape}")
    if P.shape not in ((3, 3), (3, 4)) or not np.all(np.isfinite(P)):
        raise input_error(
            camera.source, "projection_matrix", "a finite 3 x 3 or 3 x 4 matrix", f"shape {P.shape}"
        )
    if not np.allclose(R @ R.T, np.eye(3), atol=_ROTATION_TOLERANCE) or np.linalg.det(R) <= 0:
        raise input_error(
            camera.source, "rectification_matrix", "a rotation (R R^T = I, det R = 1)", R.tolist()
        )
    K_rect = P[:, :3]
    pinhole = K_rect[0, 0] > 0 and K_rect[1, 1] > 0 and np.allclose(K_rect[2], [0, 0, 1])
    if not pinhole or K_rect[1, 0] != 0 or K_rect[2, 0] != 0:
        raise input_error(
            camera.source,
            "projection_matrix",
            "a pinhole [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0",
            P.tolist(),
        )
    return R, K_rect


def undistort_points(camera: DistortedCamera, points: np.ndarray, R: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Rectified pixel coordinates of raw pixel coordinates ``points`` (N, 2) (x, y) -> (N, 2) float64.

    Non-finite results (points the model cannot invert) are NaN.
    """
    R, K_rect = _check_rectification(camera, R, P)
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 1, 2))
    if camera.model == "equidistant":
        out = cv2.fisheye.undistortPoints(pts, camera.K, camera.D, R=R, P=K_rect)
    else:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, _RADTAN_ITERATIONS, _RADTAN_EPSILON)
        out = cv2.undistortPoints(pts, camera.K, camera.D, R=R, P=K_rect, criteria=criteria)
    out = out.reshape(-1, 2)
    out[~np.all(np.isfinite(out), axis=1)] = np.nan
    return out


def rectification_maps(
    camera: DistortedCamera, R: np.ndarray, P: np.ndarray, height: int, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """The maps between the raw sensor and the rectified ``height`` x ``width`` image (module docstring).

    Args:
        camera: the raw camera model.
        R: (3, 3) rectification rotation (raw camera frame to rectified frame).
        P: (3, 3) or (3, 4) rectified projection; ``P[:, :3]`` is the rectified K.
        height, width: rectified image size [px].

    Returns:
        ``raw_to_rect`` (camera.height, camera.width, 2) and ``rect_to_raw`` (height, width, 2), float32
        (x, y) each.
    """
    R, K_rect = _check_rectification(camera, R, P)
    size = (int(width), int(height))
    if camera.model == "equidistant":
        map_x, map_y = cv2.fisheye.initUndistortRectifyMap(camera.K, camera.D, R, K_rect, size, cv2.CV_32FC1)
    else:
        map_x, map_y = cv2.initUndistortRectifyMap(camera.K, camera.D, R, K_rect, size, cv2.CV_32FC1)
    rect_to_raw = np.stack([map_x, map_y], axis=-1).astype(np.float32)
    xs, ys = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    raw = np.stack([xs.ravel(), ys.ravel()], axis=1)
    raw_to_rect = undistort_points(camera, raw, R, K_rect).reshape(camera.height, camera.width, 2)
    _check_coverage(camera, rect_to_raw)
    return raw_to_rect.astype(np.float32), rect_to_raw


def _inside(xy: np.ndarray, height: int, width: int) -> np.ndarray:
    """Which (x, y) of ``xy`` (..., 2) lie in the ``height`` x ``width`` image (NaN does not)."""
    x, y = xy[..., 0], xy[..., 1]
    return (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)


def _check_coverage(camera: DistortedCamera, rect_to_raw: np.ndarray) -> None:
    """Refuse a degenerate calibration: most rectified pixels see no raw pixel (:data:`MIN_RECTIFIED_SHARE`),
    as when a huge focal length or distortion squeezes the sensor into a few columns."""
    height, width = rect_to_raw.shape[:2]
    seen = float(np.mean(_inside(rect_to_raw, camera.height, camera.width)))
    if seen < MIN_RECTIFIED_SHARE:
        raise input_error(
            camera.source,
            "calibration",
            f"a rectification in which at least {MIN_RECTIFIED_SHARE:.0%} of the {width} x {height} "
            "rectified pixels see the raw sensor",
            f"{seen:.1%} of them (a degenerate intrinsics, distortion or projection?)",
        )
