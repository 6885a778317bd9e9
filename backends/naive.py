"""The naive CM backend: a Python loop over events and warp steps, plain PyTorch autograd.

It mirrors docs/design.md §3 line by line and is the readable oracle the other backends are tested against.
Every arithmetic operation is a 0-d tensor operation, so it is only usable on tiny inputs (tests, and the
slow end of the speed study).

Motion models:
- ``"iterative"`` (docs/design.md §3): the event is warped step by step through the flow maps, the flow being
  sampled at the event's current position in map j for the step from edge j to edge j + 1 (or back).
- ``"linear"``: the cheaper variant the paper mentions. The flow is sampled once, at the event's original
  position in its own bin's map i, and the event moves on a straight line, ``x_r = x + (r - z)·u_i``, to
  every reference r = 0 … T. Masking (outside at any r masks all r), contribution window and splat are the
  same as for the iterative model.
"""

from __future__ import annotations

import torch

from evdepth.backends.base import CMBackend
from evdepth.backends.bilinear import CORNER_OFFSETS, corner_weights, floor_corner, inside
from evdepth.backends.inputs import CMShape


def _sample(flow: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinearly sample one flow map ``flow`` (2, H, W) at an inside position; returns (u, v)."""
    x0, y0, fx, fy = floor_corner(x, y)
    x0, y0 = int(x0), int(y0)
    weights = corner_weights(fx, fy)
    u = v = None
    for w, (dx, dy) in zip(weights, CORNER_OFFSETS, strict=True):
        cu = w * flow[0, y0 + dy, x0 + dx]
        cv = w * flow[1, y0 + dy, x0 + dx]
        u = cu if u is None else u + cu
        v = cv if v is None else v + cv
    return u, v


class NaiveBackend(CMBackend):
    """Per-event loop implementation of ``warp_splat`` (docs/design.md §3)."""

    name = "naive"

    def _positions_iterative(self, flows_b: torch.Tensor, x, y, z, i: int, height: int, width: int):
        """Positions at every reference r = 0 … T, or None if the event leaves the image at some step.

        Warping stops at the first step that leaves the image: the event is then masked at all references
        whatever the remaining steps do: the same outcome as warping it all the way (docs/design.md §3.4).
        """
        num_bins = flows_b.shape[0]
        positions = {}
        # Forward chain, j = i … T-1: the position after step j is the position at reference j + 1.
        x_cur, y_cur, z_cur = x, y, z
        for j in range(i, num_bins):
            dz = (j + 1) - z_cur
            u, v = _sample(flows_b[j], x_cur, y_cur)
            x_cur, y_cur, z_cur = x_cur + dz * u, y_cur + dz * v, j + 1
            if not inside(x_cur, y_cur, height, width):
                return None
            positions[j + 1] = (x_cur, y_cur)
        # Backward chain, restarting from the original event, j = i … 0: after step j it is at r = j.
        x_cur, y_cur, z_cur = x, y, z
        for j in range(i, -1, -1):
            dz = z_cur - j
            u, v = _sample(flows_b[j], x_cur, y_cur)
            x_cur, y_cur, z_cur = x_cur - dz * u, y_cur - dz * v, j
            if not inside(x_cur, y_cur, height, width):
                return None
            positions[j] = (x_cur, y_cur)
        return positions

    def _positions_linear(self, flows_b: torch.Tensor, x, y, z, i: int, height: int, width: int):
        """Positions x + (r - z)·u_i at every reference r = 0 … T, or None if any is outside."""
        num_bins = flows_b.shape[0]
        u, v = _sample(flows_b[i], x, y)
        positions = {}
        for r in range(num_bins + 1):
            x_r, y_r = x + (r - z) * u, y + (r - z) * v
            if not inside(x_r, y_r, height, width):
                return None
            positions[r] = (x_r, y_r)
        return positions

    def _warp_splat(self, xy, z, bin, p, batch, flows, base: int, shape: CMShape):
        """Event by event, chain by chain: the readable transcription of docs/design.md §3."""
        num_windows, num_bins, height, width = shape.batch_size, shape.num_bins, shape.height, shape.width
        warp = self._positions_iterative if self.motion == "iterative" else self._positions_linear

        flat_index: list[int] = []
        splat_weight: list[torch.Tensor] = []
        time_weight: list[torch.Tensor] = []
        for e in range(shape.num_events):
            b, i = int(batch[e]), int(bin[e])
            x, y, z_e = xy[e, 0], xy[e, 1], z[e]
            if not inside(x, y, height, width):
                continue  # not inside at the start: contributes nothing
            positions = warp(flows[b], x, y, z_e, i, height, width)
            if positions is None:
                continue  # left the image at some step: masked at all references
            c = 0 if p[e] < 0 else 1
            for r in range(max(0, i - base + 1), min(num_bins, i + base) + 1):
                x_r, y_r = positions[r]
                x0, y0, fx, fy = floor_corner(x_r, y_r)
                x0, y0 = int(x0), int(y0)
                tw = 1 - (r - z_e).abs() / base
                for w, (dx, dy) in zip(corner_weights(fx, fy), CORNER_OFFSETS, strict=True):
                    flat_index.append(
                        (((b * 2 + c) * (num_bins + 1) + r) * height + y0 + dy) * width + x0 + dx
                    )
                    splat_weight.append(w)
                    time_weight.append(w * tw)

        out_shape = (num_windows, 2, num_bins + 1, height, width)
        index = torch.tensor(flat_index, dtype=torch.int64, device=flows.device)
        # With no contribution, an empty slice of flows keeps the outputs in the autograd graph.
        empty = flows.reshape(-1)[:0]
        iwe_values = torch.stack(splat_weight) if splat_weight else empty
        iwt_values = torch.stack(time_weight) if time_weight else empty
        iwe = flows.new_zeros(out_shape).reshape(-1).index_add(0, index, iwe_values)
        iwt = flows.new_zeros(out_shape).reshape(-1).index_add(0, index, iwt_values)
        return iwe.reshape(out_shape), iwt.reshape(out_shape)
