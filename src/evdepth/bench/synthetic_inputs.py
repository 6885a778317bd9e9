"""Seeded synthetic inputs of the CM op for the speed study (docs/design.md §3, the paper's Figure 2).

Every (window b, bin i) holds exactly ``events_per_bin`` event slots, in the flat ragged layout of
:class:`~evdepth.events.batch.EventBatch` (ordered by window, then bin, then bin time):

- the first ``events_per_bin - num_padding`` slots are real events, uniform over the image
  (``x ~ U[0, W-1)``, ``y ~ U[0, H-1)``, strictly inside in the sense of docs/design.md §3.1), bin time
  ``z = i + tau`` with ``tau ~ U[0, 1]`` sorted, polarity ±1 with probability 1/2;
- the last ``num_padding = floor(padding_fraction * events_per_bin)`` slots are **padding**: events at
  ``(-1, -1)``, outside the image from the start, so by docs/design.md §3.1 they contribute nothing. This is
  the paper's "10% of each bin is padding": a fixed-size per-bin buffer that is not full. The batched backend
  warps and splats these lanes like every other lane (it pays for them); the kernel tests ``inside`` once
  per event and skips them.

Flows (B, T, 2, H, W), px/bin: a coarse ``flow_grid`` x ``flow_grid`` grid per (window, bin, component),
uniform in ``[-max_flow, max_flow]``, bilinearly upsampled to H x W: smooth random motion of a few
pixels per bin, so that a realistic share of events leaves the image during the T-bin warp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from evdepth.checks import check_int
from evdepth.errors import input_error
from evdepth.events.batch import EventBatch

#: Position of padding events: one pixel outside the image in x and y (not inside, docs/design.md §3.1).
PADDING_POSITION = -1.0


@dataclass
class CMInputs:
    """One call's inputs: ``events`` (flat, ragged), ``flows`` (B, T, 2, H, W) leaf with ``requires_grad``."""

    events: EventBatch
    flows: torch.Tensor
    base: int
    num_padding_per_bin: int

    def args(self) -> tuple[torch.Tensor, ...]:
        """``(xy, z, bin, p, batch, flows)``, the tensor arguments of ``warp_splat`` in order."""
        e = self.events
        return e.xy, e.z, e.bin, e.p, e.batch, self.flows


def num_padding(events_per_bin: int, padding_fraction: float) -> int:
    """Padding slots per bin: ``floor(padding_fraction * events_per_bin)`` (0 for 1 event per bin at 10%)."""
    return int(math.floor(padding_fraction * events_per_bin + 1e-9))


def synthetic_cm_inputs(
    events_per_bin: int,
    *,
    batch_size: int = 1,
    num_bins: int = 10,
    height: int = 128,
    width: int = 128,
    base: int | None = None,
    padding_fraction: float = 0.1,
    max_flow: float = 2.0,
    flow_grid: int = 4,
    seed: int = 0,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float32,
) -> CMInputs:
    """Build the seeded inputs described in the module docstring.

    Args:
        events_per_bin: event slots per (window, bin), padding included, >= 1.
        batch_size, num_bins, height, width: B, T, H, W.
        base: contribution half-width in bins; None means T (the speed-study protocol, base = T).
        padding_fraction: share of each bin's slots that are padding, in [0, 1).
        max_flow: bound of the coarse flow values, px/bin.
        flow_grid: side of the coarse flow grid (>= 2).
        seed: seed of the CPU generator; the same seed gives the same inputs on every device.
        device, dtype: where and in which floating dtype the tensors live.
    """
    source = "synthetic_cm_inputs"
    for name, value, low in (
        ("events_per_bin", events_per_bin, 1),
        ("batch_size", batch_size, 1),
        ("num_bins", num_bins, 1),
        ("height", height, 2),
        ("width", width, 2),
        ("flow_grid", flow_grid, 2),
    ):
        check_int(source, name, value, low=low)
    if not 0.0 <= padding_fraction < 1.0:
        raise input_error(source, "padding_fraction", "a fraction in [0, 1)", padding_fraction)
    if not (math.isfinite(max_flow) and max_flow >= 0.0):
        raise input_error(source, "max_flow", "a finite value >= 0 (px/bin)", max_flow)
    base = num_bins if base is None else base
    check_int(source, "base", base, low=1, expected="an integer >= 1 or null (= T)")

    gen = torch.Generator().manual_seed(seed)
    groups = batch_size * num_bins
    pad = num_padding(events_per_bin, padding_fraction)
    real = events_per_bin - pad

    x = torch.rand(groups, events_per_bin, generator=gen, dtype=torch.float64) * (width - 1)
    y = torch.rand(groups, events_per_bin, generator=gen, dtype=torch.float64) * (height - 1)
    tau = torch.rand(groups, events_per_bin, generator=gen, dtype=torch.float64)
    p = torch.where(torch.rand(groups, events_per_bin, generator=gen) < 0.5, -1.0, 1.0)
    x[:, real:] = PADDING_POSITION
    y[:, real:] = PADDING_POSITION
    tau[:, :real] = torch.sort(tau[:, :real], dim=1).values
    tau[:, real:] = 1.0  # padding sits at the end of its bin's buffer
    bin_index = torch.arange(num_bins).repeat(batch_size)  # group g = b * T + i
    window_index = torch.arange(batch_size).repeat_interleave(num_bins)
    z = bin_index.unsqueeze(1).to(torch.float64) + tau

    coarse = (
        torch.rand(batch_size * num_bins, 2, flow_grid, flow_grid, generator=gen, dtype=torch.float64) * 2.0
        - 1.0
    ) * max_flow
    flows = F.interpolate(coarse, size=(height, width), mode="bilinear", align_corners=True)
    flows = flows.reshape(batch_size, num_bins, 2, height, width)

    events = EventBatch(
        xy=torch.stack([x, y], dim=-1).reshape(-1, 2).to(device=device, dtype=dtype),
        z=z.reshape(-1).to(device=device, dtype=dtype),
        bin=bin_index.unsqueeze(1).expand(-1, events_per_bin).reshape(-1).to(device),
        p=p.reshape(-1).to(device=device, dtype=dtype),
        batch=window_index.unsqueeze(1).expand(-1, events_per_bin).reshape(-1).to(device),
        B=batch_size,
        T=num_bins,
    )
    flows = flows.to(device=device, dtype=dtype).requires_grad_(True)
    return CMInputs(events=events, flows=flows, base=base, num_padding_per_bin=pad)
