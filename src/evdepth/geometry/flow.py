"""Optical flow induced by depth and ego-motion (docs/design.md §5)."""

from __future__ import annotations

import numpy as np
from torch import Tensor

from evdepth.errors import input_error
from evdepth.geometry.projection import backproject, pixel_grid, project, transform_points
from evdepth.geometry.rotation import axis_angle_to_matrix


def rigid_warp(
    depth: Tensor, pose: Tensor, K: Tensor | np.ndarray, *, min_depth: float = 1e-3
) -> tuple[Tensor, Tensor]:
    """Where every pixel of the later view lands in the earlier view.

    Back-projects every pixel x of the view at edge j + 1 with its depth D(x), maps the point with the
    pose into the camera frame at edge j and projects it with K.

    Args:
        depth: (..., 1, H, W) z-depth at edge j + 1 (scene units).
        pose: (..., 6) (ω [rad], t [scene units]) mapping camera frame j + 1 -> camera frame j.
        K: (3, 3), (B, 3, 3) or (..., 3, 3) intrinsics (pixels), numpy or torch.
        min_depth: clamp for the projected depth, see :func:`~evdepth.geometry.projection.project`.

    Returns:
        pixels: (..., 2, H, W) (x', y') in the view at edge j.
        z: (..., 1, H, W) depth of the transformed point in the camera frame at edge j.
    """
    if depth.ndim < 3 or depth.shape[-3] != 1:
        raise input_error("evdepth.geometry", "depth", "shape (..., 1, H, W)", tuple(depth.shape))
    if tuple(pose.shape) != (*depth.shape[:-3], 6):
        raise input_error("evdepth.geometry", "pose", f"shape {(*depth.shape[:-3], 6)}", tuple(pose.shape))
    points = transform_points(backproject(depth, K), axis_angle_to_matrix(pose[..., :3]), pose[..., 3:])
    return project(points, K, min_depth=min_depth)


def flow_from_depth_pose(
    depth: Tensor, pose: Tensor, K: Tensor | np.ndarray, *, min_depth: float = 1e-3
) -> Tensor:
    """Optical flow of a bin from the depth at its end and its relative pose.

    ``u(x) = x − x'`` with x' the projection into the view at edge j of the point seen at pixel x at
    edge j + 1 (see :func:`rigid_warp`): the negated backward flow on the grid at edge j + 1, which is
    the forward flow (edge j -> j + 1) to first order in the motion.

    Args:
        depth: (..., 1, H, W) z-depth at edge j + 1, > 0 (scene units).
        pose: (..., 6) (ω [rad], t [scene units]) mapping camera frame j + 1 -> camera frame j.
        K: (3, 3), (B, 3, 3) or (..., 3, 3) intrinsics (pixels), numpy or torch.
        min_depth: clamp for the projected depth; keeps flow and gradients finite for degenerate inputs.

    Returns:
        (..., 2, H, W) flow (u = x/column, v = y/row) in pixels per bin.
    """
    pixels, _ = rigid_warp(depth, pose, K, min_depth=min_depth)
    grid = pixel_grid(depth.shape[-2], depth.shape[-1], dtype=depth.dtype, device=depth.device)
    return grid - pixels
