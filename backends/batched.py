"""The batched CM backend: plain PyTorch autograd over padded tensors (the paper's "batched" baseline).

Layout: the events of every (window b, bin i) group are padded to the largest group's count M, giving
(B, T, M) tensors plus a validity mask. The forward chain then runs stage by stage, j = 0 … T-1: at stage j
the events of all bins i <= j take one step through flow map j together; the backward chain likewise runs
j = T-1 … 0 over the bins i >= j. Every stage works on the whole padded block, padding and already masked
events included: this wasted work, and the memory the autograd graph keeps per stage, are what the batched
baseline is compared on. The images are built by one ``index_add`` per output.

Events that leave the image keep being "warped" (docs/design.md §3.4) but their positions are parked at
(0, 0), a valid sampling position, so the masked lanes never index outside the flow maps or produce NaN; they
are masked at every reference and so contribute nothing, neither value nor gradient.

Motion models: ``"iterative"`` (docs/design.md §3) and ``"linear"`` (flow sampled once, at the original
position in its own bin's map i; ``x_r = x + (r - z)·u_i``; the cheaper variant the paper mentions; same
masking, window and splat). Gradients flow to ``flows`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from evdepth.backends.base import CMBackend
from evdepth.backends.bilinear import CORNER_OFFSETS, corner_weights, floor_corner, inside
from evdepth.backends.inputs import CMShape, validate_cm_inputs


@dataclass
class PaddedEvents:
    """Events grouped by (window b, bin i) and padded to M per group; all tensors (B, T, M).

    Padding lanes have ``valid`` False, position (0, 0) and bin time ``z = i``.
    """

    x: torch.Tensor
    y: torch.Tensor
    z: torch.Tensor
    channel: torch.Tensor  # int64, 0 for p < 0, 1 for p > 0
    valid: torch.Tensor  # bool


@dataclass
class WarpedEvents:
    """Positions of the padded events at every reference: ``x``, ``y`` (T+1, B, T, M).

    ``alive`` (B, T, M) is False for padding and for events masked at all references (outside at the start
    or after any warp step). Positions of lanes that are not alive are parked at 0.
    """

    x: torch.Tensor
    y: torch.Tensor
    alive: torch.Tensor


def pad_events(
    xy: torch.Tensor, z: torch.Tensor, bin: torch.Tensor, p: torch.Tensor, batch: torch.Tensor, shape: CMShape
) -> PaddedEvents:
    """Scatter the flat event list into the padded (B, T, M) layout (M = the largest group's count)."""
    num_windows, num_bins, n = shape.batch_size, shape.num_bins, shape.num_events
    device, dtype = xy.device, xy.dtype
    group = batch * num_bins + bin
    counts = torch.bincount(group, minlength=num_windows * num_bins)
    lanes = int(counts.max()) if n > 0 else 0
    order = torch.argsort(group, stable=True)
    group_sorted = group[order]
    group_start = torch.cumsum(counts, 0) - counts
    lane = torch.arange(n, device=device) - group_start[group_sorted]

    def scatter(values: torch.Tensor, fill: torch.Tensor | float | bool, dtype_: torch.dtype) -> torch.Tensor:
        out = torch.empty(num_windows * num_bins, lanes, dtype=dtype_, device=device)
        if isinstance(fill, torch.Tensor):
            out.copy_(fill)
        else:
            out.fill_(fill)
        out[group_sorted, lane] = values[order].to(dtype_)
        return out.reshape(num_windows, num_bins, lanes)

    bin_start = torch.arange(num_bins, dtype=dtype, device=device).repeat(num_windows).unsqueeze(1)
    return PaddedEvents(
        x=scatter(xy[:, 0], 0.0, dtype),
        y=scatter(xy[:, 1], 0.0, dtype),
        z=scatter(z, bin_start.expand(-1, lanes), dtype),
        channel=scatter((p > 0).long(), 0, torch.int64),
        valid=scatter(torch.ones(n, dtype=torch.bool, device=device), False, torch.bool),
    )


def sample_flow(flow: torch.Tensor, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinearly sample ``flow`` (B, 2, H, W) at inside positions ``x``, ``y`` (B, ...); returns (u, v)."""
    num_windows, _, height, width = flow.shape
    x0, y0, fx, fy = floor_corner(x, y)
    weights = corner_weights(fx.reshape(num_windows, 1, -1), fy.reshape(num_windows, 1, -1))
    flat = flow.reshape(num_windows, 2, height * width)
    index = (y0 * width + x0).reshape(num_windows, 1, -1).expand(-1, 2, -1)
    sampled = None
    for w, (dx, dy) in zip(weights, CORNER_OFFSETS, strict=True):
        term = w * flat.gather(2, index + (dy * width + dx))
        sampled = term if sampled is None else sampled + term
    return sampled[:, 0].reshape(x.shape), sampled[:, 1].reshape(x.shape)


def _park(alive: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
    """Keep ``value`` where the lane is alive, else 0 (a valid sampling position with no gradient path)."""
    return torch.where(alive, value, torch.zeros((), dtype=value.dtype, device=value.device))


def warp_iterative(events: PaddedEvents, flows: torch.Tensor) -> WarpedEvents:
    """Both warp chains of docs/design.md §3, stage by stage over the padded block."""
    num_bins, height, width = flows.shape[1], flows.shape[3], flows.shape[4]
    alive0 = events.valid & inside(events.x, events.y, height, width)
    x0, y0 = _park(alive0, events.x), _park(alive0, events.y)
    ref_x: list[list[torch.Tensor]] = [[] for _ in range(num_bins + 1)]  # per reference r: pieces over bins
    ref_y: list[list[torch.Tensor]] = [[] for _ in range(num_bins + 1)]

    # Forward chain: at stage j the bins 0 … j (bin j joining with its original events) step from edge j
    # to edge j + 1.
    x = y = alive = z_cur = None
    for j in range(num_bins):
        new = slice(j, j + 1)
        if x is None:
            x, y, alive, z_cur = x0[:, new], y0[:, new], alive0[:, new], events.z[:, new]
        else:
            x, y, alive = (
                torch.cat([x, x0[:, new]], 1),
                torch.cat([y, y0[:, new]], 1),
                torch.cat([alive, alive0[:, new]], 1),
            )
            z_cur = torch.cat([torch.full_like(x[:, :j], j), events.z[:, new]], 1)
        dz = (j + 1) - z_cur
        u, v = sample_flow(flows[:, j], x, y)
        x, y = x + dz * u, y + dz * v
        alive = alive & inside(x, y, height, width)
        x, y = _park(alive, x), _park(alive, y)
        ref_x[j + 1].append(x)
        ref_y[j + 1].append(y)
    alive_forward = alive

    # Backward chain: at stage j the bins j … T-1 (bin j joining) step back from edge j+1 (or z) to edge j.
    x = y = alive = z_cur = None
    for j in range(num_bins - 1, -1, -1):
        new = slice(j, j + 1)
        if x is None:
            x, y, alive, z_cur = x0[:, new], y0[:, new], alive0[:, new], events.z[:, new]
        else:
            x, y, alive = (
                torch.cat([x0[:, new], x], 1),
                torch.cat([y0[:, new], y], 1),
                torch.cat([alive0[:, new], alive], 1),
            )
            z_cur = torch.cat([events.z[:, new], torch.full_like(x[:, 1:], j + 1)], 1)
        dz = z_cur - j
        u, v = sample_flow(flows[:, j], x, y)
        x, y = x - dz * u, y - dz * v
        alive = alive & inside(x, y, height, width)
        x, y = _park(alive, x), _park(alive, y)
        ref_x[j].append(x)
        ref_y[j].append(y)
    alive = alive_forward & alive

    # Reference r: bins i < r come from the forward chain, bins i >= r from the backward chain.
    x_all = torch.stack([torch.cat(pieces, 1) for pieces in ref_x])
    y_all = torch.stack([torch.cat(pieces, 1) for pieces in ref_y])
    return WarpedEvents(x=x_all, y=y_all, alive=alive)


def warp_linear(events: PaddedEvents, flows: torch.Tensor) -> WarpedEvents:
    """Linear motion: ``x_r = x + (r - z)·u_i`` with u_i sampled at the original position in map i."""
    num_windows, num_bins, _, height, width = flows.shape
    alive = events.valid & inside(events.x, events.y, height, width)
    x0, y0 = _park(alive, events.x), _park(alive, events.y)
    lanes = x0.shape[2]
    # Every event samples its own bin's map: fold the bins into the batch dimension.
    u, v = sample_flow(
        flows.reshape(num_windows * num_bins, 2, height, width),
        x0.reshape(num_windows * num_bins, lanes),
        y0.reshape(num_windows * num_bins, lanes),
    )
    u, v = u.reshape(x0.shape), v.reshape(x0.shape)
    refs = torch.arange(num_bins + 1, dtype=x0.dtype, device=x0.device).reshape(-1, 1, 1, 1)
    dz = refs - events.z
    x, y = x0 + dz * u, y0 + dz * v
    alive = alive & inside(x, y, height, width).all(dim=0)
    return WarpedEvents(x=_park(alive, x), y=_park(alive, y), alive=alive)


def splat(
    warped: WarpedEvents, events: PaddedEvents, base: int, shape: CMShape
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear splat of every (reference r, bin i) pair in the contribution window into (iwe, iwt)."""
    num_windows, num_bins, height, width = shape.batch_size, shape.num_bins, shape.height, shape.width
    device, dtype = events.x.device, events.x.dtype
    refs = torch.arange(num_bins + 1, device=device).unsqueeze(1)
    bins = torch.arange(num_bins, device=device).unsqueeze(0)
    window = (bins - base + 1 <= refs) & (refs <= bins + base)  # (T+1, T)
    r_of_pair, i_of_pair = torch.nonzero(window, as_tuple=True)

    # Gather the pairs: (P, B, M) tensors, P the number of (r, i) pairs in the window.
    x = warped.x[r_of_pair, :, i_of_pair]
    y = warped.y[r_of_pair, :, i_of_pair]
    weight = warped.alive.transpose(0, 1)[i_of_pair].to(dtype)
    z = events.z.transpose(0, 1)[i_of_pair]
    channel = events.channel.transpose(0, 1)[i_of_pair]
    r = r_of_pair.reshape(-1, 1, 1)
    time_weight = 1 - (r.to(dtype) - z).abs() / base
    b = torch.arange(num_windows, device=device).reshape(1, -1, 1)

    x0, y0, fx, fy = floor_corner(x, y)
    # Flat index into (B, 2, T+1, H, W) of each floor corner, then of the four corners: (4, P, B, M).
    corner = (((b * 2 + channel) * (num_bins + 1) + r) * height + y0) * width + x0
    offsets = torch.tensor([dy * width + dx for dx, dy in CORNER_OFFSETS], device=device).reshape(-1, 1, 1, 1)
    index = (corner + offsets).reshape(-1)
    splat_weights = torch.stack(corner_weights(fx, fy)) * weight
    splat_values = splat_weights.reshape(-1)
    time_values = (splat_weights * time_weight).reshape(-1)

    out_shape = (num_windows, 2, num_bins + 1, height, width)
    iwe = torch.zeros(out_shape, dtype=dtype, device=device).reshape(-1).index_add(0, index, splat_values)
    iwt = torch.zeros(out_shape, dtype=dtype, device=device).reshape(-1).index_add(0, index, time_values)
    return iwe.reshape(out_shape), iwt.reshape(out_shape)


class BatchedBackend(CMBackend):
    """Padded, stage-by-stage PyTorch implementation of ``warp_splat`` (docs/design.md §3)."""

    name = "batched"

    def warp(
        self,
        xy: torch.Tensor,
        z: torch.Tensor,
        bin: torch.Tensor,
        p: torch.Tensor,
        batch: torch.Tensor,
        flows: torch.Tensor,
    ) -> tuple[PaddedEvents, WarpedEvents]:
        """Positions of every event at every reference, without the splat (for inspection and tests)."""
        shape = validate_cm_inputs(xy, z, bin, p, batch, flows, 1)
        return self._warp(xy, z, bin, p, batch, flows, shape)

    def _warp(self, xy, z, bin, p, batch, flows, shape: CMShape) -> tuple[PaddedEvents, WarpedEvents]:
        events = pad_events(xy.detach(), z.detach(), bin, p.detach(), batch, shape)
        warp = warp_iterative if self.motion == "iterative" else warp_linear
        return events, warp(events, flows)

    def _warp_splat(self, xy, z, bin, p, batch, flows, base: int, shape: CMShape):
        """Pad per bin, warp stage by stage, splat with ``index_add``."""
        events, warped = self._warp(xy, z, bin, p, batch, flows, shape)
        return splat(warped, events, base, shape)
