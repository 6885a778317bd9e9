"""The camera of a single-sensor recording (AEDAT4, Prophesee RAW, ROS bags), from the sensor size the file
gives: calibration, then the crop and subsampling fitted to the network's grid (docs/design.md §9.5).

The raw camera, in order of precedence:

- ``dataset.calibration`` = a small YAML (``K`` 3 × 3 [px], ``distortion_model`` ``radtan`` /
  ``equidistant`` / ``none``, ``distortion_coeffs``, ``resolution: [width, height]``), or
- ``dataset.calibration`` = a DV calibration XML (OpenCV FileStorage, read with ``cv2.FileStorage``): a node
  per camera (``dataset.calibration_camera`` picks one where there are several) with ``camera_matrix``,
  ``distortion_coefficients``, ``image_width``, ``image_height``, ``use_fisheye_model`` (1: equidistant,
  else radtan);
- a calibration the recording itself carries (a ROS ``sensor_msgs/CameraInfo``), passed by the reader;
- no calibration: an **ideal pinhole** with the principal point at the sensor centre ((W − 1)/2, (H − 1)/2)
  and the focal length ``dataset.focal_length`` [px of the raw sensor], or, where that is null, the focal
  length that gives the sensor's width the horizontal field of view ``dataset.assumed_hfov_deg``:
  ``f = (W / 2) / tan(hfov / 2)`` (90°: f = W / 2, 320 px for a 640-wide DVXplorer, 173 px for a DAVIS346).
  This is logged as a warning and recorded in the provenance, because depth and pose scales then rest on
  that assumption.

A distorted camera is undistorted to its own K (R = I, :mod:`evdepth.geometry.distortion`). The output image
is the ``dataset.crop`` (null: the whole sensor) subsampled by ``dataset.subsample``; its size must be a
multiple of ``dataset.size_multiple`` (8: the depth network halves its input three times). Where the crop is
null and the sensor is not a multiple of ``subsample × size_multiple`` it is **centre-cropped** to the
largest multiple (said in the log and the provenance, ``fitted_crop``); an explicit crop that does not fit is
refused with the crop that would. ``dataset.height`` / ``dataset.width`` null take the size this gives; set,
they must equal it (the error names the override that works).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from evdepth.checks import check_choice, check_int, check_number, check_positive
from evdepth.data.sources.recording import CropBox, RectifiedCamera, crop_and_subsample
from evdepth.data.sources.text_files import read_text, read_yaml
from evdepth.errors import input_error
from evdepth.geometry.distortion import DistortedCamera, rectification_maps

log = logging.getLogger(__name__)

#: Distortion models of a calibration file; ``none`` is an ideal pinhole.
CALIBRATION_MODELS = ("none", "radtan", "equidistant")
XML_SUFFIXES = (".xml",)
SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class CameraModel:
    """A raw camera: ``K`` (3, 3) [px], ``model`` (one of :data:`CALIBRATION_MODELS`), ``coeffs``,
    sensor ``width`` × ``height`` [px]; ``description`` says where it came from (for the provenance).
    ``R`` (3, 3) and ``K_rect`` (3, 3) [px]: a rectification the calibration gives (a ROS CameraInfo's R and
    P), None: undistorted to its own K (R = I)."""

    K: np.ndarray
    model: str
    coeffs: tuple[float, ...]
    width: int
    height: int
    description: str
    R: np.ndarray | None = None
    K_rect: np.ndarray | None = None


def _check_K(K: np.ndarray, source: str, field: str) -> np.ndarray:
    ok = K.shape == (3, 3) and np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0
    if not ok or not np.allclose(K[2], [0, 0, 1]):
        raise input_error(source, field, "a finite 3 x 3 pinhole matrix with fx, fy > 0", K.tolist())
    return K


def read_yaml_calibration(path: Path) -> CameraModel:
    """The camera of a calibration YAML (module docstring; errors name the file and key)."""
    source = str(path)
    doc = read_yaml(path, "calibration YAML")
    for key in ("K", "distortion_model", "resolution"):
        if not isinstance(doc, dict) or key not in doc:
            raise input_error(
                source, key, "a key of the calibration YAML (K, distortion_model, resolution)", "missing"
            )
    try:
        K = np.asarray(doc["K"], dtype=np.float64)
        coeffs = tuple(float(c) for c in doc.get("distortion_coeffs") or [])
    except (TypeError, ValueError):
        raise input_error(source, "K/distortion_coeffs", "numbers", repr(doc["K"])) from None
    model = check_choice(source, "distortion_model", doc["distortion_model"], CALIBRATION_MODELS)
    resolution = doc["resolution"]
    if not isinstance(resolution, list) or len(resolution) != 2:
        raise input_error(source, "resolution", "[width, height] in pixels", repr(resolution))
    width, height = (check_int(source, "resolution", v, low=1) for v in resolution)
    return CameraModel(_check_K(K, source, "K"), model, coeffs, width, height, f"calibration YAML {source}")


def read_dv_calibration(path: Path, camera: str | None) -> CameraModel:
    """The camera of a DV calibration XML (OpenCV FileStorage; module docstring)."""
    source = str(path)
    read_text(path, "DV calibration XML")  # a regular UTF-8 text file (a FIFO would block OpenCV)
    try:
        storage = cv2.FileStorage(source, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:  # OpenCV raises SystemError for a truncated or malformed XML
        found = f"unparsable ({str(e.__cause__ or e).strip().splitlines()[0]})"
        raise input_error(
            source, "file", "a well-formed OpenCV FileStorage XML (DV calibration)", found
        ) from None
    if not storage.isOpened():
        raise input_error(source, "file", "a readable OpenCV FileStorage XML", "unreadable")
    try:
        return _dv_camera(storage, source, camera)
    except cv2.error as e:
        found = str(e).strip().splitlines()[-1]
        raise input_error(source, "file", "numbers in the DV calibration's matrices", found) from None
    finally:
        storage.release()


def _dv_camera(storage: cv2.FileStorage, source: str, camera: str | None) -> CameraModel:
    """The camera node of an open DV calibration (:func:`read_dv_calibration`)."""
    root = storage.root()
    cameras = [
        k
        for k in root.keys()
        if root.getNode(k).isMap() and not root.getNode(k).getNode("camera_matrix").empty()
    ]
    if not root.getNode("camera_matrix").empty():
        node, name = root, "(root)"
    elif camera is not None:
        if camera not in cameras:
            raise input_error(source, camera, f"one of the calibrated cameras {cameras}", "missing")
        node, name = root.getNode(camera), camera
    elif len(cameras) == 1:
        node, name = root.getNode(cameras[0]), cameras[0]
    else:
        expected = "one camera node with camera_matrix (or dataset.calibration_camera naming one)"
        raise input_error(source, "camera", expected, cameras)
    prefix = "" if node is root else f"{name}."
    for key in ("camera_matrix", "distortion_coefficients", "image_width", "image_height"):
        if node.getNode(key).empty():
            raise input_error(source, prefix + key, "a field of the DV calibration", "missing")
    K = np.asarray(node.getNode("camera_matrix").mat(), dtype=np.float64)
    coeffs = tuple(float(c) for c in np.asarray(node.getNode("distortion_coefficients").mat()).ravel())
    fisheye = (
        not node.getNode("use_fisheye_model").empty() and int(node.getNode("use_fisheye_model").real()) == 1
    )
    for key in ("image_width", "image_height"):
        if not node.getNode(key).isInt() or int(node.getNode(key).real()) < 1:
            raise input_error(source, prefix + key, "a whole number of pixels >= 1", "another value")
    width, height = int(node.getNode("image_width").real()), int(node.getNode("image_height").real())
    model = "equidistant" if fisheye else "radtan"
    return CameraModel(
        _check_K(K, source, prefix + "camera_matrix"),
        model,
        coeffs,
        width,
        height,
        f"DV calibration {source} ({name})",
    )


def assumed_pinhole(width: int, height: int, focal_length: float, origin: str) -> CameraModel:
    """The ideal pinhole used without a calibration: fx = fy = ``focal_length`` [px], centred; ``origin``
    says where the focal length came from (for the warning and the provenance)."""
    K = np.array(
        [[focal_length, 0.0, (width - 1) / 2], [0.0, focal_length, (height - 1) / 2], [0.0, 0.0, 1.0]]
    )
    description = (
        f"ideal pinhole (no calibration): assumed focal length {focal_length:.6g} px ({origin}), "
        "principal point at the sensor centre, no distortion"
    )
    return CameraModel(K, "none", (), width, height, description)


def raw_camera(model: CameraModel, source: str) -> RectifiedCamera:
    """The rectified camera of ``model`` before any crop: undistorted (and rotated by ``R``) to ``K_rect``,
    else to its own K (identity maps for an ideal pinhole without rectification)."""
    K_out = model.K if model.K_rect is None else model.K_rect
    if model.model == "none" and model.R is None and model.K_rect is None:
        ys, xs = np.mgrid[0 : model.height, 0 : model.width].astype(np.float32)
        grid = np.stack([xs, ys], axis=-1)
        raw_to_rect, rect_to_raw = grid, grid
    else:
        # An undistorted camera that is rectified all the same: radtan with zero coefficients.
        kind, coeffs = (model.model, model.coeffs) if model.model != "none" else ("radtan", (0.0,) * 4)
        fx, fy, cx, cy = model.K[0, 0], model.K[1, 1], model.K[0, 2], model.K[1, 2]
        distorted = DistortedCamera(fx, fy, cx, cy, kind, coeffs, model.width, model.height, source=source)
        R = np.eye(3) if model.R is None else model.R
        raw_to_rect, rect_to_raw = rectification_maps(distorted, R, K_out, model.height, model.width)
    return RectifiedCamera(
        K=K_out,
        height=model.height,
        width=model.width,
        raw_height=model.height,
        raw_width=model.width,
        raw_to_rect=raw_to_rect,
        rect_to_raw=rect_to_raw,
    )


def assumed_focal_length(cfg: dict, width: int) -> tuple[float, str]:
    """The assumed focal length [px] of an uncalibrated ``width``-pixel sensor and where it came from:
    ``dataset.focal_length`` where set, else ``(width / 2) / tan(assumed_hfov_deg / 2)``."""
    if cfg.get("focal_length") is not None:
        return check_positive(
            "dataset.focal_length", "focal_length", cfg["focal_length"]
        ), "dataset.focal_length"
    hfov = check_number(
        "dataset.assumed_hfov_deg",
        "assumed_hfov_deg",
        cfg.get("assumed_hfov_deg"),
        low=0,
        high=180,
        low_open=True,
    )
    if hfov >= 180:
        raise input_error(
            "dataset.assumed_hfov_deg", "assumed_hfov_deg", "an angle in (0, 180) degrees", hfov
        )
    focal = (width / 2) / math.tan(math.radians(hfov) / 2)
    return (
        focal,
        f"a {hfov:g} deg horizontal field of view over the {width} px sensor, dataset.assumed_hfov_deg",
    )


#: The horizontal fields of view [deg] a camera model may have: event cameras' lenses, from telephoto to
#: fisheye, lie well inside; outside, the focal length is a typo (``dataset.focal_length=1e300`` made every
#: flow of training vanish).
PLAUSIBLE_HFOV_DEG = (1.0, 179.0)


def check_field_of_view(model: CameraModel, source: str, field: str) -> None:
    """Refuse a camera whose fx gives a horizontal field of view outside :data:`PLAUSIBLE_HFOV_DEG`."""
    fx = float(model.K[0, 0])
    hfov = math.degrees(2 * math.atan(model.width / (2 * fx)))
    low, high = PLAUSIBLE_HFOV_DEG
    if not low <= hfov <= high:
        fx_range = [model.width / (2 * math.tan(math.radians(a) / 2)) for a in (high, low)]
        raise input_error(
            source,
            field,
            f"a focal length giving a {low:g}-{high:g} deg field of view over the {model.width} px sensor "
            f"({fx_range[0]:.3g} to {fx_range[1]:.3g} px)",
            f"{fx:.6g} px ({hfov:.3g} deg)",
        )


def camera_model(cfg: dict, width: int, height: int, carried: CameraModel | None = None) -> CameraModel:
    """The raw camera of a single-sensor config for a sensor of ``width`` × ``height`` (module docstring):
    ``dataset.calibration``, else the recording's own calibration ``carried``, else the assumed pinhole (a
    warning). A calibration for another resolution is an error naming the file."""
    calibration = cfg.get("calibration")
    if calibration is None:
        if carried is not None:
            model = carried
        else:
            focal, origin = assumed_focal_length(cfg, width)
            model = assumed_pinhole(width, height, focal, origin)
            check_field_of_view(model, "dataset.focal_length", "focal_length")
            log.warning("%s: %s", cfg["path"], model.description)
            return model
    else:
        path = Path(calibration)
        if not path.is_file():
            raise input_error(
                "dataset.calibration", "calibration", "an existing calibration YAML or DV XML", str(path)
            )
        if path.suffix.lower() in XML_SUFFIXES:
            model = read_dv_calibration(path, cfg.get("calibration_camera"))
        else:
            model = read_yaml_calibration(path)
    if (model.width, model.height) != (width, height):
        expected = f"the sensor size of {cfg['path']}: {width} x {height}"
        source = calibration if calibration is not None else model.description
        raise input_error(str(source), "resolution", expected, f"{model.width} x {model.height}")
    check_field_of_view(model, str(calibration if calibration is not None else model.description), "K")
    return model


def fitted_crop(crop: CropBox, unit: int) -> CropBox:
    """The largest crop centred in ``crop`` whose height and width are multiples of ``unit`` (the extra
    row or column of an odd margin goes to the bottom / right)."""
    height, width = crop.height // unit * unit, crop.width // unit * unit
    top, left = crop.top + (crop.height - height) // 2, crop.left + (crop.width - width) // 2
    return CropBox(top, left, top + height, left + width)


@dataclass(frozen=True)
class SensorCamera:
    """A single-sensor recording's cameras: ``model`` (raw, before rectification), ``camera`` (the output
    image after crop and subsample), the ``crop`` used [px of the rectified sensor] and whether it was
    ``fitted`` (centre-cropped because the sensor is not a multiple of subsample × size_multiple)."""

    model: CameraModel
    camera: RectifiedCamera
    crop: CropBox
    fitted: bool

    def provenance(self, cfg: dict) -> dict:
        """The camera's part of a recording's provenance (JSON-ready)."""
        return {
            "sensor": [self.model.width, self.model.height],
            "calibration": cfg.get("calibration"),
            "camera": self.model.description,
            "K_raw": self.model.K.tolist(),
            "R_rect": None if self.model.R is None else self.model.R.tolist(),
            "K_rect": None if self.model.K_rect is None else self.model.K_rect.tolist(),
            "distortion_model": self.model.model,
            "distortion_coeffs": list(self.model.coeffs),
            "crop": [self.crop.top, self.crop.left, self.crop.bottom, self.crop.right],
            "fitted_crop": self.fitted,
            "subsample": cfg["subsample"],
            "output_size": [self.camera.height, self.camera.width],
        }


def sensor_camera(cfg: dict, model: CameraModel) -> SensorCamera:
    """The output camera of the raw camera ``model`` under the config's crop, subsample, size_multiple and
    (optional) height / width (module docstring)."""
    full = raw_camera(model, model.description)
    subsample, multiple = cfg["subsample"], cfg["size_multiple"]
    unit = subsample * multiple
    crop = CropBox.from_config(cfg.get("crop"), full.height, full.width, "dataset.crop")
    fitted = False
    if crop.height % unit or crop.width % unit:
        fit = fitted_crop(crop, unit)
        if fit.height == 0 or fit.width == 0:
            expected = (
                f"a sensor or crop of at least {unit} x {unit} px (subsample {subsample} x size_multiple "
                f"{multiple}); lower dataset.subsample"
            )
            raise input_error(
                f"{cfg['path']}: dataset.crop/subsample", "crop", expected, f"{crop.height} x {crop.width}"
            )
        override = f"dataset.crop=[{fit.top},{fit.left},{fit.bottom},{fit.right}]"
        if cfg.get("crop") is not None:
            expected = (
                f"a crop whose height and width are multiples of subsample x size_multiple = {unit} "
                f"(e.g. {override})"
            )
            raise input_error(
                "dataset.crop", "crop", expected, f"{crop.height} x {crop.width}: {cfg['crop']}"
            )
        log.info(
            "%s: the %d x %d sensor is not a multiple of subsample x size_multiple = %d: centre-cropped to "
            "%s (%d x %d px, set dataset.crop to choose another)",
            cfg["path"],
            crop.width,
            crop.height,
            unit,
            override,
            fit.width,
            fit.height,
        )
        crop, fitted = fit, True
    camera = crop_and_subsample(full, crop, subsample)
    for key, found in (("height", camera.height), ("width", camera.width)):
        if cfg.get(key) is not None and cfg[key] != found:
            expected = (
                f"dataset.{key} = {cfg[key]} to be what the sensor, crop and subsample give "
                f"(set dataset.{key}={found}, or null to take it from the sensor)"
            )
            raise input_error(f"{cfg['path']}: dataset.crop/subsample", key, expected, found)
    return SensorCamera(model, camera, crop, fitted)


def validate_sensor_config(cfg: dict, what: str) -> None:
    """Check the keys every single-sensor config shares before any file is read: ``path`` (``what``: the kind
    of file), ``split``, ``subsample`` and ``size_multiple`` >= 1, ``height`` / ``width`` null or >= 1,
    ``focal_length`` null or > 0, ``assumed_hfov_deg`` in (0, 180) where neither is set."""
    if not isinstance(cfg.get("path"), str):
        raise input_error("dataset.path", "path", f"the path of {what}", repr(cfg.get("path")))
    check_choice("dataset.split", "split", cfg.get("split"), SPLITS)
    check_int("dataset.subsample", "subsample", cfg.get("subsample"), low=1)
    check_int("dataset.size_multiple", "size_multiple", cfg.get("size_multiple"), low=1)
    for key in ("height", "width"):
        check_int(f"dataset.{key}", key, cfg.get(key), low=1, allow_none=True)
    check_positive("dataset.focal_length", "focal_length", cfg.get("focal_length"), allow_none=True)
    if cfg.get("calibration") is None and cfg.get("focal_length") is None:
        assumed_focal_length(cfg, 1)
