"""Finite-difference checks of the batched backend's gradient w.r.t. the flows (float64).

Bilinear sampling and splatting are only piecewise smooth: their derivative jumps where a position crosses an
integer pixel line, and masking jumps at the image border. The case below is built so that every position of
every event at every reference stays at least ``MARGIN`` px away from any integer line (asserted), far more
than the finite-difference step moves it, so the numerical Jacobian is that of one smooth piece.
"""

from __future__ import annotations

import pytest
import torch

from evdepth.backends import get_backend
from evdepth.loss import cm_loss

MARGIN = 1e-3


def tiny_case(motion: str):
    generator = torch.Generator().manual_seed(7)
    num_bins, height, width = 3, 6, 7
    xy = torch.tensor(
        [[2.3, 2.6], [3.7, 1.4], [1.6, 3.3], [4.2, 2.2], [2.7, 3.8], [3.4, 2.9]], dtype=torch.float64
    )
    z = torch.tensor([0.3, 0.8, 1.25, 1.6, 2.4, 2.9], dtype=torch.float64)
    bin = z.floor().long()
    p = torch.tensor([1.0, -1.0, 1.0, 1.0, -1.0, 1.0], dtype=torch.float64)
    batch = torch.zeros(6, dtype=torch.int64)
    flows = 0.15 * torch.randn(1, num_bins, 2, height, width, generator=generator, dtype=torch.float64)
    backend = get_backend("batched", motion)
    events, warped = backend.warp(xy, z, bin, p, batch, flows)
    assert bool(warped.alive[events.valid].all()), "all events must stay inside for this check"
    for coordinate in (warped.x, warped.y):
        live = coordinate[:, events.valid]
        assert float((live - live.round()).abs().min()) > MARGIN, "a position is too close to a pixel line"
    return backend, (xy, z, bin, p, batch), flows


@pytest.mark.parametrize("motion,fast_mode", [("iterative", False), ("linear", True)])
def test_batched_images_gradcheck(motion, fast_mode):
    """The full Jacobian of both images (iterative model); a random projection of it (linear model)."""
    backend, events, flows = tiny_case(motion)
    flows.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda f: backend.warp_splat(*events, f, 2), (flows,), eps=1e-6, atol=1e-6, fast_mode=fast_mode
    )


def test_batched_loss_gradcheck():
    backend, events, flows = tiny_case("iterative")
    flows.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda f: cm_loss(*backend.warp_splat(*events, f, 3)), (flows,), eps=1e-6, atol=1e-6
    )


def test_gradient_reaches_flows_only(backend_name, make_backend, random_case):
    backend = make_backend(backend_name)
    case = random_case(11)
    xy, z, p = (t.clone().requires_grad_(True) for t in (case.xy, case.z, case.p))
    flows = case.flows.clone().requires_grad_(True)
    cm_loss(*backend.warp_splat(xy, z, case.bin, p, case.batch, flows, case.base)).backward()
    assert flows.grad is not None and float(flows.grad.abs().sum()) > 0
    assert xy.grad is None and z.grad is None and p.grad is None
