"""Geometric consistency between consecutive depth maps (Bian et al., NeurIPS 2019; docs/design.md §5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from evdepth.errors import input_error
from evdepth.geometry.flow import rigid_warp
from evdepth.geometry.rotation import axis_angle_to_matrix

# A sampled depth counts as valid only if the bilinear weights of its valid corners sum to at least
# this (i.e. all corners with non-zero weight hold valid depth, up to rounding).
_FULL_SUPPORT = 1 - 1e-4
# Projections up to this far [px] outside the border still count as inside (the sampler clamps them
# to the border): absorbs the float32 rounding of the K^-1 / K round trip at zero motion.
BORDER_TOLERANCE = 1e-3


@dataclass
class GeometricConsistency:
    """Result of the geometric consistency loss.

    Attributes:
        loss: scalar, the mean of ``difference`` over the valid pixels (0 if there are none).
        difference: (..., 1, H, W) ``|D_warp − D_sampled| / (D_warp + D_sampled)`` in [0, 1), 0 where invalid.
        valid: (..., 1, H, W) bool, the pixel set V.
    """

    loss: Tensor
    difference: Tensor
    valid: Tensor


def sample_bilinear(image: Tensor, pixels: Tensor) -> Tensor:
    """Bilinearly sample ``image`` at pixel coordinates (integer pixel centres, border clamping).

    Args:
        image: (..., C, H, W).
        pixels: (..., 2, H', W') (x = column, y = row) positions in ``image``; a NaN position samples as
            one far outside (the border value, no gradient to it).

    Returns:
        (..., C, H', W').
    """
    lead, (channels, height, width) = image.shape[:-3], image.shape[-3:]
    out_hw = pixels.shape[-2:]
    # Pixel centres at integer coordinates <=> align_corners=True. Positions far outside are clamped
    # (they are invalid anyway) to keep the sampler's arithmetic in range. clamp keeps NaN, and a NaN
    # grid makes grid_sample index memory out of bounds (its backward crashes the process), so NaN —
    # e.g. projections of absurd poses — is moved far outside first; nan_to_num passes no gradient to it.
    scale = pixels.new_tensor([2 / max(width - 1, 1), 2 / max(height - 1, 1)])[:, None, None]
    normalised = torch.nan_to_num(pixels * scale - 1, nan=2.0)
    grid = normalised.clamp(-2, 2).reshape(-1, 2, *out_hw).permute(0, 2, 3, 1)
    sampled = F.grid_sample(
        image.reshape(-1, channels, height, width),
        grid,
        mode="bilinear",
        padding_mode="border",
        align_corners=True,
    )
    return sampled.reshape(*lead, channels, *out_hw)


def geometric_consistency(
    depth_later: Tensor,
    depth_earlier: Tensor,
    pose: Tensor,
    K: Tensor | np.ndarray,
    *,
    min_depth: float = 1e-3,
) -> GeometricConsistency:
    """Geometric consistency of the depth maps at edges j + 1 and j with the pose of bin j.

    Every pixel x of the later view is back-projected with ``depth_later`` (edge j + 1), mapped by
    ``pose`` into the camera frame at edge j and projected to x' (exactly as for the flow, so
    ``x' = x − flow_from_depth_pose(depth_later, pose, K)``). Then

    - ``D_warp(x)`` = the z of the transformed point (the later depth predicted in the earlier view),
    - ``D_sampled(x)`` = ``depth_earlier`` sampled bilinearly at x',
    - ``difference(x) = |D_warp − D_sampled| / (D_warp + D_sampled)``,

    and the loss is the mean of ``difference`` over V = pixels with x' inside the image
    (0 <= x' <= W − 1, 0 <= y' <= H − 1, up to ``BORDER_TOLERANCE`` px), ``D_warp > min_depth``,
    ``depth_later > 0`` and all bilinear corners of ``depth_earlier`` around x' > 0 (0 marks invalid
    ground truth).

    Args:
        depth_later: (..., 1, H, W) depth at edge j + 1 (scene units).
        depth_earlier: (..., 1, H, W) depth at edge j.
        pose: (..., 6) (ω [rad], t) mapping camera frame j + 1 -> camera frame j.
        K: (3, 3), (B, 3, 3) or (..., 3, 3) intrinsics (pixels).
        min_depth: smallest transformed depth counted as valid (points behind the camera are invalid).

    Returns:
        :class:`GeometricConsistency` (loss, difference, valid); gradients reach both depths and the pose.
    """
    if depth_earlier.shape != depth_later.shape:
        raise input_error(
            "geometric_consistency",
            "depth_earlier",
            f"shape {tuple(depth_later.shape)}",
            tuple(depth_earlier.shape),
        )
    height, width = depth_later.shape[-2:]
    pixels, z = rigid_warp(depth_later, pose, K, min_depth=min_depth)
    sampled = sample_bilinear(depth_earlier, pixels)
    positive = depth_earlier > 0
    # Where every corner holds valid depth (always so for a network's depth), the sampled support is 1 up to
    # rounding everywhere, so the second sampling is skipped; the valid set is the same. Only on the CPU:
    # on an accelerator the test would cost a host synchronisation per call, more than the sampling.
    if positive.device.type == "cpu" and bool(positive.all()):
        supported = torch.ones((), dtype=torch.bool, device=pixels.device)
    else:
        supported = sample_bilinear(positive.to(depth_earlier.dtype), pixels) >= _FULL_SUPPORT
    x, y = pixels[..., 0:1, :, :], pixels[..., 1:2, :, :]
    valid = (
        (x >= -BORDER_TOLERANCE)
        & (x <= width - 1 + BORDER_TOLERANCE)
        & (y >= -BORDER_TOLERANCE)
        & (y <= height - 1 + BORDER_TOLERANCE)
        & (z > min_depth)
        & (depth_later > 0)
        & supported
    )
    # Invalid pixels divide by 1 instead of a possibly zero sum, so no NaN reaches the gradient.
    denominator = torch.where(valid, z + sampled, torch.ones_like(z))
    difference = torch.where(valid, (z - sampled).abs() / denominator, torch.zeros_like(z))
    loss = difference.sum() / valid.sum().clamp(min=1)
    return GeometricConsistency(loss=loss, difference=difference, valid=valid)


#: Which depth map of a consecutive pair is projected into the other's view (``loss.geo_direction``):
#: ``earlier_to_later``, the paper's D_{0→1} (the earlier map projected into the later view, with the
#: inverse of the bin's pose) compared with the later map interpolated there; ``later_to_earlier``, the
#: later map projected into the earlier view with the bin's own pose (this project's first choice).
GEO_DIRECTIONS = ("earlier_to_later", "later_to_earlier")


def inverse_pose(pose: Tensor) -> Tensor:
    """The inverse (..., 6) of poses (ω, t) (..., 6): ``X' = R X + t`` undone is ``(−ω, −R(ω)ᵀ t)``."""
    rotation_t = axis_angle_to_matrix(-pose[..., :3])
    return torch.cat([-pose[..., :3], -(rotation_t @ pose[..., 3:, None])[..., 0]], dim=-1)


def window_geometric_consistency(
    depths: Tensor,
    poses: Tensor,
    K: Tensor | np.ndarray,
    *,
    min_depth: float = 1e-3,
    direction: str = "later_to_earlier",
) -> GeometricConsistency:
    """Geometric consistency over the consecutive depth maps of a loss window.

    ``depths[:, k]`` is the network's depth for bin k (at edge k + 1) and ``poses[:, k]`` the pose of
    bin k (edge k + 1 -> edge k). The T − 1 pairs k = 1 … T − 1 compare ``depths[:, k]`` (later) with
    ``depths[:, k − 1]`` (earlier, edge k) through ``poses[:, k]``; see :func:`geometric_consistency`.
    ``direction`` (:data:`GEO_DIRECTIONS`) says which of the two is projected into the other's view
    (``earlier_to_later``: the earlier, with :func:`inverse_pose`, the paper's equation). The loss is the
    mean over the valid pixels of all pairs and windows.

    Args:
        depths: (B, T, 1, H, W), T >= 2.
        poses: (B, T, 6).
        K: (3, 3) or (B, 3, 3) intrinsics (pixels).
        min_depth: see :func:`geometric_consistency`.
        direction: one of :data:`GEO_DIRECTIONS`.

    Returns:
        :class:`GeometricConsistency` with difference and valid of shape (B, T − 1, 1, H, W).
    """
    if depths.ndim != 5 or depths.shape[2] != 1 or depths.shape[1] < 2:
        raise input_error(
            "window_geometric_consistency", "depths", "shape (B, T >= 2, 1, H, W)", tuple(depths.shape)
        )
    if tuple(poses.shape) != (*depths.shape[:2], 6):
        raise input_error(
            "window_geometric_consistency", "poses", f"shape {(*depths.shape[:2], 6)}", tuple(poses.shape)
        )
    if direction not in GEO_DIRECTIONS:
        raise input_error("loss.geo_direction", "geo_direction", f"one of {list(GEO_DIRECTIONS)}", direction)
    if direction == "earlier_to_later":
        backward = inverse_pose(poses[:, 1:])
        return geometric_consistency(depths[:, :-1], depths[:, 1:], backward, K, min_depth=min_depth)
    return geometric_consistency(depths[:, 1:], depths[:, :-1], poses[:, 1:], K, min_depth=min_depth)
