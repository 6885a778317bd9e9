"""Intrinsics bookkeeping for image crops, resampling and flips (docs/design.md §5).

All functions take K (3, 3) or (B, 3, 3) as a numpy array or a torch tensor and return a new matrix of
the same kind (integer input becomes floating point). Pixel centres lie at integer coordinates.
"""

from __future__ import annotations

import numpy as np
import torch

from evdepth.errors import input_error

Intrinsics = np.ndarray | torch.Tensor


def make_intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (float64, pixels)."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _float_copy(K: Intrinsics) -> Intrinsics:
    if K.shape[-2:] != (3, 3) or K.ndim not in (2, 3):
        raise input_error("evdepth.geometry.intrinsics", "K", "shape (3, 3) or (B, 3, 3)", tuple(K.shape))
    if isinstance(K, torch.Tensor):
        return K.clone() if K.is_floating_point() else K.to(torch.float64)
    K = np.asarray(K)
    return K.astype(np.float64) if not np.issubdtype(K.dtype, np.floating) else K.copy()


def crop_intrinsics(K: Intrinsics, left: float, top: float) -> Intrinsics:
    """Intrinsics of the crop whose top-left pixel is (x = left, y = top) of the original image.

    A pixel (x, y) of the original becomes (x − left, y − top): ``cx −= left``, ``cy −= top``.
    """
    K = _float_copy(K)
    K[..., 0, 2] -= left
    K[..., 1, 2] -= top
    return K


def resize_intrinsics(
    K: Intrinsics, scale_x: float, scale_y: float, *, pixel_area: bool = True
) -> Intrinsics:
    """Intrinsics after resampling the image by ``scale_x`` horizontally and ``scale_y`` vertically.

    Args:
        K: (3, 3) or (B, 3, 3).
        scale_x, scale_y: new size / old size (0.5 = half resolution).
        pixel_area: True for resampling that treats pixels as areas (binning / average pooling of
            1/scale-sized blocks, OpenCV resize, flooring scaled event coordinates):
            ``x_new = scale · (x + 0.5) − 0.5``. False for point subsampling (keeping every
            1/scale-th pixel from pixel 0, or scaling continuous event coordinates): ``x_new = scale · x``.

    Returns:
        K with fx, skew and cx scaled by scale_x (cx shifted for pixel_area), fy and cy by scale_y.
    """
    if scale_x <= 0 or scale_y <= 0:
        raise input_error("resize_intrinsics", "scale", "positive factors", (scale_x, scale_y))
    K = _float_copy(K)
    shift_x = 0.5 * scale_x - 0.5 if pixel_area else 0.0
    shift_y = 0.5 * scale_y - 0.5 if pixel_area else 0.0
    K[..., 0, :2] *= scale_x
    K[..., 0, 2] = K[..., 0, 2] * scale_x + shift_x
    K[..., 1, 1] *= scale_y
    K[..., 1, 2] = K[..., 1, 2] * scale_y + shift_y
    return K


def flip_intrinsics(K: Intrinsics, *, width: int | None = None, height: int | None = None) -> Intrinsics:
    """Intrinsics of the mirrored image: left-right if ``width`` is given (x -> W − 1 − x, so
    ``cx -> W − 1 − cx``), up-down if ``height`` is given (``cy -> H − 1 − cy``), or both.

    The mirrored image is the image of the mirrored scene (X -> −X for left-right), so a geometric
    quantity in camera coordinates flips with it (docs/design.md §2: x-translation and y/z-rotation negate).
    """
    if width is None and height is None:
        raise input_error("flip_intrinsics", "width/height", "at least one image size to flip along", None)
    K = _float_copy(K)
    if width is not None:
        K[..., 0, 2] = (width - 1) - K[..., 0, 2]
        K[..., 0, 1] = -K[..., 0, 1]
    if height is not None:
        K[..., 1, 2] = (height - 1) - K[..., 1, 2]
        K[..., 0, 1] = -K[..., 0, 1]
    return K
