"""Rectification maps of the equidistant and radtan models against hand-computed projections."""

from __future__ import annotations

import numpy as np
import pytest

from evdepth.data.sources.recording import CropBox, RectifiedCamera, crop_and_subsample
from evdepth.errors import EvdepthInputError
from evdepth.geometry.distortion import DistortedCamera, rectification_maps, undistort_points

FX, FY, CX, CY = 100.0, 110.0, 15.5, 11.5
P = np.array([[90.0, 0.0, 16.0, 0.0], [0.0, 90.0, 12.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
H, W = 24, 32


def _equidistant_project(a: float, b: float, k: tuple[float, ...]) -> tuple[float, float]:
    """Kannala-Brandt: θ = atan(r), θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸), x_d = θd / r (a, b)."""
    r = np.hypot(a, b)
    theta = np.arctan(r)
    theta_d = theta * (1 + k[0] * theta**2 + k[1] * theta**4 + k[2] * theta**6 + k[3] * theta**8)
    s = 1.0 if r == 0 else theta_d / r  # θd / r -> 1 at the optical axis
    return FX * s * a + CX, FY * s * b + CY


def _radtan_project(a: float, b: float, k1: float, k2: float, p1: float, p2: float) -> tuple[float, float]:
    r2 = a * a + b * b
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a)
    yd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b
    return FX * xd + CX, FY * yd + CY


def _ray(u: float, v: float, R: np.ndarray) -> tuple[float, float]:
    """The raw-camera normalised point seen by rectified pixel (u, v): R^T K_rect^-1 (u, v, 1)."""
    ray = R.T @ np.array([(u - P[0, 2]) / P[0, 0], (v - P[1, 2]) / P[1, 1], 1.0])
    return ray[0] / ray[2], ray[1] / ray[2]


@pytest.mark.parametrize("R_angle", [0.0, 0.05])
def test_equidistant_maps_match_the_hand_computed_projection(R_angle: float) -> None:
    k = (-0.05, 0.01, -0.002, 0.0005)
    R = np.array([[1, 0, 0], [0, np.cos(R_angle), -np.sin(R_angle)], [0, np.sin(R_angle), np.cos(R_angle)]])
    cam = DistortedCamera(FX, FY, CX, CY, "equidistant", k, W, H)
    raw_to_rect, rect_to_raw = rectification_maps(cam, R, P, H, W)
    assert raw_to_rect.shape == (H, W, 2) and rect_to_raw.shape == (H, W, 2)
    for u, v in ((3, 4), (16, 12), (30, 20)):
        np.testing.assert_allclose(rect_to_raw[v, u], _equidistant_project(*_ray(u, v, R), k), atol=2e-3)
    # raw_to_rect inverts it: the rectified position of the raw point a rectified pixel sees is that pixel.
    for u, v in ((5, 6), (20, 10)):
        back = undistort_points(cam, rect_to_raw[v, u][None], R, P)[0]
        np.testing.assert_allclose(back, [u, v], atol=1e-3)
    # ... and at raw pixel centres, projecting the rectified position again gives the raw pixel.
    x, y = 7, 9
    u, v = raw_to_rect[y, x]
    np.testing.assert_allclose(_equidistant_project(*_ray(u, v, R), k), [x, y], atol=2e-3)


def test_radtan_maps_match_the_hand_computed_projection() -> None:
    coeffs = (-0.1, 0.02, 0.001, -0.0005)
    cam = DistortedCamera(FX, FY, CX, CY, "radtan", coeffs, W, H)
    raw_to_rect, rect_to_raw = rectification_maps(cam, np.eye(3), P[:, :3], H, W)
    for u, v in ((2, 2), (16, 12), (31, 23)):
        np.testing.assert_allclose(
            rect_to_raw[v, u], _radtan_project(*_ray(u, v, np.eye(3)), *coeffs), atol=2e-3
        )
    x, y = 25, 4
    u, v = raw_to_rect[y, x]
    np.testing.assert_allclose(_radtan_project(*_ray(u, v, np.eye(3)), *coeffs), [x, y], atol=1e-3)


def test_unknown_model_and_bad_coefficients_name_the_field() -> None:
    with pytest.raises(EvdepthInputError, match=r"calib\.yaml: field 'distortion_model'.*'fov'"):
        DistortedCamera(FX, FY, CX, CY, "fov", (0.1,), W, H, source="calib.yaml")
    with pytest.raises(EvdepthInputError, match=r"field 'distortion_coeffs'.*4 coefficients"):
        DistortedCamera(FX, FY, CX, CY, "equidistant", (0.1, 0.2), W, H)
    cam = DistortedCamera(FX, FY, CX, CY, "radtan", (0, 0, 0, 0), W, H)
    with pytest.raises(EvdepthInputError, match=r"field 'projection_matrix'"):
        rectification_maps(cam, np.eye(3), np.eye(2), H, W)


def test_crop_and_subsample_keep_k_and_maps_consistent() -> None:
    # Undistorted identity camera: rectified = raw. Crop rows 2..10, columns 4..16, subsample 2 -> 4 x 6.
    xs, ys = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    grid = np.stack([xs, ys], axis=-1)
    K = np.array([[50.0, 0, 15.5], [0, 50.0, 11.5], [0, 0, 1]])
    cam = crop_and_subsample(RectifiedCamera(K, H, W, H, W, grid, grid), CropBox(2, 4, 10, 16), 2)
    assert (cam.height, cam.width, cam.subsample) == (4, 6, 2)
    # Pixel-area subsampling: x_out = (x - 4 + 0.5) / 2 - 0.5, so K: f / 2, c = (c - 4 + 0.5) / 2 - 0.5.
    np.testing.assert_allclose(cam.K, [[25.0, 0, 5.5], [0, 25.0, 4.5], [0, 0, 1]])
    np.testing.assert_allclose(cam.raw_to_rect[6, 9], [(9 - 4 + 0.5) / 2 - 0.5, (6 - 2 + 0.5) / 2 - 0.5])
    # Output pixel (u, v) covers crop pixels 2u, 2u + 1: it samples raw (4 + 2u + 0.5, 2 + 2v + 0.5).
    np.testing.assert_allclose(cam.rect_to_raw[1, 2], [4 + 4.5, 2 + 2.5])
    with pytest.raises(EvdepthInputError, match=r"divisible by subsample=2"):
        crop_and_subsample(RectifiedCamera(K, H, W, H, W, grid, grid), CropBox(0, 0, 9, 16), 2)


def _camera(fx: float = FX, k1: float = 0.0) -> DistortedCamera:
    return DistortedCamera(fx, fx, CX, CY, "radtan", (k1, 0.0, 0.0, 0.0), W, H, source="camchain.yaml")


# Degenerate calibrations (issue 30), one row each: the camera, R, P, and the words of the one-line error
# naming the calibration file. Each converted with rc 0 and no warning before.
DEGENERATE = {
    "zero rectification matrix": (_camera(), np.zeros((3, 3)), P, r"rectification_matrix.*a rotation"),
    "reflection as rectification": (_camera(), np.diag([1.0, 1.0, -1.0]), P, r"rectification_matrix"),
    "all-zero projection": (_camera(), np.eye(3), np.zeros((3, 4)), r"projection_matrix.*fx, fy > 0"),
    "negative projection": (_camera(), np.eye(3), -P, r"projection_matrix.*fx, fy > 0"),
    "projection with fx = 0": (_camera(), np.eye(3), np.diag([0.0, FY, 1.0]), r"projection_matrix"),
    "distortion k1 = 1e6": (_camera(k1=1e6), np.eye(3), P, r"calibration.*rectified pixels see the raw"),
    "fx = 1e300": (_camera(fx=1e300), np.eye(3), P, r"calibration.*rectified pixels see the raw"),
}


@pytest.mark.parametrize("case", DEGENERATE, ids=list(DEGENERATE))
def test_degenerate_calibrations_are_refused_naming_the_file(case: str) -> None:
    camera, R, projection, words = DEGENERATE[case]
    with pytest.raises(EvdepthInputError, match=rf"camchain\.yaml.*{words}"):
        rectification_maps(camera, R, projection, H, W)


def test_fx_zero_in_the_raw_intrinsics_is_refused() -> None:
    with pytest.raises(EvdepthInputError, match=r"camchain\.yaml.*intrinsics.*fx, fy > 0"):
        _camera(fx=0.0)
