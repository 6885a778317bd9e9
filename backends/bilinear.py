"""Bilinear sampling and splatting pieces shared by the PyTorch backends (docs/design.md §3).

Conventions: x is the column, y the row, in pixels; a position (x, y) is *inside* the image iff
0 <= x < W - 1 and 0 <= y < H - 1 (strict), so that all four corners around its floor corner exist.
The four corners are always enumerated in the order of :data:`CORNER_OFFSETS`, and sums over them are
formed left to right in that order, so that every backend rounds identically.
"""

from __future__ import annotations

import torch

#: (dx, dy) of the four bilinear corners relative to the floor corner (floor(x), floor(y)).
CORNER_OFFSETS: tuple[tuple[int, int], ...] = ((0, 0), (1, 0), (0, 1), (1, 1))


def inside(x: torch.Tensor, y: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Boolean tensor: 0 <= x < width - 1 and 0 <= y < height - 1 (NaN is outside)."""
    return (x >= 0) & (x < width - 1) & (y >= 0) & (y < height - 1)


def floor_corner(
    x: torch.Tensor, y: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Return ``(x0, y0, fx, fy)``: the floor corner as int64 and the fractional offsets.

    ``fx = x - floor(x)`` and ``fy = y - floor(y)`` keep the autograd graph of ``x`` and ``y`` (the floor is a
    constant), which is how gradients reach warped positions through bilinear weights.
    """
    x0 = torch.floor(x.detach())
    y0 = torch.floor(y.detach())
    return x0.long(), y0.long(), x - x0, y - y0


def corner_weights(
    fx: torch.Tensor, fy: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Bilinear weights of the four corners, in the order of :data:`CORNER_OFFSETS`."""
    gx = 1 - fx
    gy = 1 - fy
    return gx * gy, fx * gy, gx * fy, fx * fy
