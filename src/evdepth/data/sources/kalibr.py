"""Read one camera of a Kalibr camchain YAML (``camchain-*.yaml``: MVSEC, UZH-FPV) into a camera model.

Kalibr's layout per camera (``cam0``, ``cam1``, ...): ``camera_model: pinhole``,
``intrinsics: [fu, fv, pu, pv]`` [px], ``distortion_model`` (``equidistant`` or ``radtan``),
``distortion_coeffs``, ``resolution: [width, height]`` and, where the dataset ships a rectification,
``rectification_matrix`` (3 x 3) and ``projection_matrix`` (3 x 4).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evdepth.data.sources.text_files import finite_numbers, read_yaml
from evdepth.errors import input_error
from evdepth.geometry.distortion import DistortedCamera


@dataclass(frozen=True)
class KalibrCamera:
    """One camera of a camchain: the raw model and the optional rectification (None where absent).

    ``rectification`` (3, 3) float64 and ``projection`` (3, 4) float64, as stored.
    """

    camera: DistortedCamera
    rectification: np.ndarray | None
    projection: np.ndarray | None


def _matrix(source: str, entry: dict, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    if key not in entry:
        return None
    try:
        value = np.asarray(entry[key], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise input_error(
            source, key, f"a {shape[0]} x {shape[1]} matrix of numbers", repr(entry[key])
        ) from e
    if value.shape != shape or not np.all(np.isfinite(value)):
        raise input_error(source, key, f"a finite {shape[0]} x {shape[1]} matrix", f"shape {value.shape}")
    return value


def read_kalibr_camera(path: str | Path, camera: str = "cam0") -> KalibrCamera:
    """The ``camera`` entry of the Kalibr camchain YAML ``path`` (errors name the file and field)."""
    path = Path(path)
    source = str(path)
    doc = read_yaml(path, "Kalibr camchain YAML")
    if not isinstance(doc, dict) or not isinstance(doc.get(camera), dict):
        raise input_error(source, camera, f"a camera entry '{camera}'", "missing")
    entry = doc[camera]
    for key in ("intrinsics", "distortion_model", "distortion_coeffs", "resolution"):
        if key not in entry:
            raise input_error(source, f"{camera}.{key}", "a camera field", "missing")
    intr, res, coeffs = entry["intrinsics"], entry["resolution"], entry["distortion_coeffs"]
    intr = finite_numbers(source, f"{camera}.intrinsics", intr, (4,))  # [fu, fv, pu, pv] in pixels
    if not isinstance(res, list) or len(res) != 2 or not all(isinstance(v, int) and v > 0 for v in res):
        raise input_error(source, f"{camera}.resolution", "[width, height] in pixels", repr(res))
    if not isinstance(coeffs, list):
        raise input_error(source, f"{camera}.distortion_coeffs", "a list of numbers", repr(coeffs))
    coeffs = finite_numbers(source, f"{camera}.distortion_coeffs", coeffs)
    model = DistortedCamera(
        fx=float(intr[0]),
        fy=float(intr[1]),
        cx=float(intr[2]),
        cy=float(intr[3]),
        model=entry["distortion_model"],
        coeffs=tuple(float(v) for v in coeffs),
        width=res[0],
        height=res[1],
        source=f"{source}: {camera}",
    )
    return KalibrCamera(
        camera=model,
        rectification=_matrix(source, entry, "rectification_matrix", (3, 3)),
        projection=_matrix(source, entry, "projection_matrix", (3, 4)),
    )
