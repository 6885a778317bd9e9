"""Colour maps for event frames, depth and optical flow, as RGB uint8 images (H, W, 3).

Shared by the data preview (``evdepth-data``), logging (IWEs, depth maps) and evaluation. All
functions are pure numpy / OpenCV; images are RGB (convert to BGR only when writing with OpenCV,
which :func:`save_png` does).

- :func:`events_rgb`: a (2, H, W) count frame or IWE (negative, positive) on a white background,
  positive events red, negative blue, both dark; intensity = count / robust maximum.
- :func:`depth_rgb`: inverse depth through an OpenCV colour map (near = bright), invalid (0) black.
- :func:`flow_rgb`: the Middlebury colour wheel (Baker et al., IJCV 2011): hue = direction,
  saturation = magnitude / max; zero flow is white, +x red, +y (down) orange, -x cyan, -y violet.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from evdepth.atomic import atomic_path
from evdepth.errors import input_error

if TYPE_CHECKING:
    from matplotlib.figure import Figure

# Percentile of the non-zero values used as the full-scale value when none is given: robust to a
# few hot pixels or flow outliers.
ROBUST_PERCENTILE = 99.0


def _robust_max(values: np.ndarray) -> float:
    nz = values[np.isfinite(values) & (values > 0)]
    return float(np.percentile(nz, ROBUST_PERCENTILE)) if nz.size else 1.0


def _to_uint8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)


def events_rgb(frame: np.ndarray, max_count: float | None = None) -> np.ndarray:
    """Colour a count frame / IWE.

    Args:
        frame: (2, H, W) non-negative counts, channel 0 negative, channel 1 positive events.
        max_count: count shown at full intensity (default: the 99th percentile of non-zero counts).

    Returns:
        (H, W, 3) uint8 RGB: white where there are no events, red for positive, blue for negative.
    """
    frame = np.asarray(frame, dtype=np.float64)
    if frame.ndim != 3 or frame.shape[0] != 2:
        raise input_error("events_rgb", "frame", "shape (2, H, W)", frame.shape)
    scale = _robust_max(frame) if max_count is None else float(max_count)
    if not scale > 0:
        raise input_error("events_rgb", "max_count", "a positive count", max_count)
    # In place, channel by channel (a frame per video frame in evdepth-infer): 1 - neg, 1 - min(1, neg + pos),
    # 1 - pos of the clipped levels.
    level = np.nan_to_num(frame)
    level /= scale
    np.clip(level, 0.0, 1.0, out=level)
    neg, pos = level
    rgb = np.empty((*neg.shape, 3))
    np.subtract(1.0, neg, out=rgb[..., 0])
    green = rgb[..., 1]
    np.add(neg, pos, out=green)
    np.minimum(1.0, green, out=green)
    np.subtract(1.0, green, out=green)
    np.subtract(1.0, pos, out=rgb[..., 2])
    return _to_uint8(rgb)


def depth_rgb(
    depth: np.ndarray, min_depth: float | None = None, colormap: int = cv2.COLORMAP_MAGMA
) -> np.ndarray:
    """Colour a depth map by inverse depth.

    Args:
        depth: (H, W) depth in metres; 0, negative or non-finite = invalid (drawn black).
        min_depth: depth shown at full brightness (default: the 1st percentile of valid depths);
            closer pixels saturate, inverse depth falls off linearly to 0 at infinity.
        colormap: an OpenCV colour map id.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise input_error("depth_rgb", "depth", "shape (H, W)", depth.shape)
    valid = np.isfinite(depth) & (depth > 0)
    inv = np.zeros_like(depth)
    inv[valid] = 1.0 / depth[valid]
    inv_max = _robust_max(inv) if min_depth is None else 1.0 / float(min_depth)
    level = _to_uint8(np.clip(inv / inv_max, 0.0, 1.0))
    rgb = cv2.applyColorMap(level, colormap)[..., ::-1].copy()
    rgb[~valid] = 0
    return rgb


def _colour_wheel() -> np.ndarray:
    """(55, 3) RGB in [0, 1]: the Middlebury wheel, red-yellow-green-cyan-blue-magenta-red."""
    segments = [
        (15, (1, 0, 0), (0, 1, 0)),
        (6, (1, 1, 0), (-1, 0, 0)),
        (4, (0, 1, 0), (0, 0, 1)),
        (11, (0, 1, 1), (0, -1, 0)),
        (13, (0, 0, 1), (1, 0, 0)),
        (6, (1, 0, 1), (0, 0, -1)),
    ]
    rows = []
    for n, start, step in segments:
        k = np.arange(n)[:, None] / n
        rows.append(np.asarray(start, dtype=np.float64) + k * np.asarray(step, dtype=np.float64))
    return np.concatenate(rows)


_WHEEL = _colour_wheel()


def flow_rgb(flow: np.ndarray, max_flow: float | None = None) -> np.ndarray:
    """Colour an optical-flow field with the Middlebury wheel.

    Args:
        flow: (2, H, W) flow (u = x/column, v = y/row), any unit (pixels per bin in evdepth);
            non-finite vectors are drawn black.
        max_flow: magnitude shown fully saturated (default: the 99th percentile of non-zero magnitudes).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    flow = np.asarray(flow, dtype=np.float64)
    if flow.ndim != 3 or flow.shape[0] != 2:
        raise input_error("flow_rgb", "flow", "shape (2, H, W)", flow.shape)
    bad = ~np.all(np.isfinite(flow), axis=0)
    u, v = np.where(bad, 0.0, flow)
    mag = np.hypot(u, v)
    scale = _robust_max(mag) if max_flow is None else float(max_flow)
    if not scale > 0:
        raise input_error("flow_rgb", "max_flow", "a positive magnitude", max_flow)
    ncols = _WHEEL.shape[0]
    angle = np.arctan2(-v, -u) / np.pi  # in [-1, 1]; +x maps to the wheel's end (red)
    fk = (angle + 1.0) / 2.0 * (ncols - 1)
    k0 = np.floor(fk).astype(np.int64)
    k1 = (k0 + 1) % ncols
    f = (fk - k0)[..., None]
    colour = (1.0 - f) * _WHEEL[k0] + f * _WHEEL[k1]
    sat = np.clip(mag / scale, 0.0, 1.0)[..., None]
    rgb = 1.0 - sat * (1.0 - colour)
    # Beyond full scale: darken, as in the reference implementation.
    over = (mag / scale > 1.0)[..., None]
    rgb = np.where(over, colour * 0.75, rgb)
    rgb[bad] = 0.0
    return _to_uint8(rgb)


def grid(rows: list[list[np.ndarray]], pad: int = 2, background: int = 255) -> np.ndarray:
    """Tile RGB images of equal size into one (rows x columns) image with ``pad`` pixels between."""
    if not rows or not rows[0]:
        raise input_error("grid", "rows", "at least one image", "none")
    h, w = rows[0][0].shape[:2]
    n_cols = max(len(r) for r in rows)
    out = np.full((len(rows) * (h + pad) - pad, n_cols * (w + pad) - pad, 3), background, dtype=np.uint8)
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            if img.shape != (h, w, 3):
                raise input_error("grid", f"rows[{i}][{j}]", f"shape {(h, w, 3)}", img.shape)
            out[i * (h + pad) : i * (h + pad) + h, j * (w + pad) : j * (w + pad) + w] = img
    return out


def save_png(path: str | os.PathLike, rgb: np.ndarray, scale: int = 1) -> Path:
    """Write an RGB uint8 image as PNG, atomically, optionally enlarged ``scale`` x (nearest pixel)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise input_error(str(path), "image", "an (H, W, 3) uint8 RGB array", f"{rgb.shape} {rgb.dtype}")
    if scale != 1:
        rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise input_error(str(path), "image", "an image OpenCV can encode as PNG", rgb.shape)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_bytes(encoded.tobytes())
    return path


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Render a Matplotlib figure with the Agg canvas and write it atomically (format from the suffix, PNG
    by default), creating the parent folder; the one way evdepth saves plots."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path
