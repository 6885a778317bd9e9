"""The CM loss and RSAT (docs/design.md §4) against hand computations."""

from __future__ import annotations

import pytest
import torch

from evdepth.backends import get_backend
from evdepth.errors import EvdepthInputError
from evdepth.loss import cm_loss, cm_loss_per_reference, rsat

EPS = 1e-9


def hand_images():
    """B = 1, two references, 2 x 3 pixels; reference 1 is empty."""
    iwe = torch.zeros(1, 2, 2, 2, 3, dtype=torch.float64)
    iwt = torch.zeros_like(iwe)
    iwe[0, 0, 0, 0] = torch.tensor([1.0, 0.0, 0.5], dtype=torch.float64)
    iwe[0, 1, 0, 0] = torch.tensor([0.0, 2.0, 0.5], dtype=torch.float64)
    iwt[0, 0, 0, 0] = torch.tensor([0.5, 0.0, 0.25], dtype=torch.float64)
    iwt[0, 1, 0, 0] = torch.tensor([0.0, 1.0, 0.1], dtype=torch.float64)
    return iwe, iwt


def test_cm_loss_matches_hand_computation():
    iwe, iwt = hand_images()
    sum_squares = (
        (0.5 / (1 + EPS)) ** 2 + (0.25 / (0.5 + EPS)) ** 2 + (1.0 / (2 + EPS)) ** 2 + (0.1 / (0.5 + EPS)) ** 2
    )
    expected_r0 = sum_squares / (3 + EPS)  # three pixels have events (the third in both polarities)
    per_reference = cm_loss_per_reference(iwe, iwt)
    assert per_reference.shape == (1, 2)
    assert float(per_reference[0, 0]) == pytest.approx(expected_r0, rel=1e-14)
    assert float(per_reference[0, 1]) == 0.0
    assert float(cm_loss(iwe, iwt)) == pytest.approx(expected_r0 / 2, rel=1e-14)


def test_cm_loss_gradient_treats_the_pixel_count_as_constant():
    iwe, iwt = hand_images()
    iwe.requires_grad_(True)
    iwt.requires_grad_(True)
    cm_loss(iwe, iwt).backward()
    n, terms = 3 + EPS, 2  # the mean is over two (b, r) terms
    # dL/d iwt = 2 avg / (iwe + eps) / n; dL/d iwe = -2 avg iwt / (iwe + eps)^2 / n (no term from n).
    assert float(iwt.grad[0, 0, 0, 0, 0]) == pytest.approx(2 * 0.5 / (1 + EPS) ** 2 / n / terms, rel=1e-12)
    expected = -2 * 0.5 * 1.0 / (2 + EPS) ** 2 / n / terms
    assert float(iwe.grad[0, 1, 0, 0, 1]) == pytest.approx(expected, rel=1e-9)
    assert float(iwe.grad[0, 0, 0, 1, 1]) == 0.0  # an empty pixel: avg = 0, no gradient
    assert torch.isfinite(iwe.grad).all() and torch.isfinite(iwt.grad).all()


def test_cm_loss_gradient_matches_autograd_of_the_formula_and_gradcheck():
    """The hand-written backward against autograd through the plain formula of docs/design.md §4 (an
    independent reference) and a float64 gradcheck, on random images with empty pixels and per-reference
    weights; a second derivative is refused rather than silently wrong."""
    g = torch.Generator().manual_seed(3)
    shape = (2, 2, 4, 5, 6)
    iwe = torch.rand(shape, generator=g, dtype=torch.float64) * (torch.rand(shape, generator=g) > 0.3)
    iwt = iwe * torch.rand(iwe.shape, generator=g, dtype=torch.float64)
    weights = torch.rand(2, 4, generator=g, dtype=torch.float64)

    def formula(e, t):
        average = t / (e + EPS)
        active = (e.detach().sum(dim=1) > 0).sum(dim=(-2, -1)).to(e.dtype)
        return (average**2).sum(dim=(1, 3, 4)) / (active + EPS)

    inputs = [iwe.clone().requires_grad_(True), iwt.clone().requires_grad_(True)]
    got = torch.autograd.grad((cm_loss_per_reference(*inputs) * weights).sum(), inputs)
    want = torch.autograd.grad((formula(*inputs) * weights).sum(), inputs)
    for a, b in zip(got, want, strict=True):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-15)
    shifted = [(iwe + 0.5).requires_grad_(True), iwt.clone().requires_grad_(True)]  # away from the kinks
    assert torch.autograd.gradcheck(lambda e, t: cm_loss_per_reference(e, t) * weights, shifted)
    (first,) = torch.autograd.grad(cm_loss(*inputs), inputs[1], create_graph=True)
    with pytest.raises(RuntimeError, match="differentiate twice|does not require grad"):
        first.sum().backward()


def test_cm_loss_rejects_bad_shapes():
    iwe, iwt = hand_images()
    with pytest.raises(EvdepthInputError, match="'iwe'"):
        cm_loss(iwe[:, :1], iwt[:, :1])
    with pytest.raises(EvdepthInputError, match="'iwt'"):
        cm_loss(iwe, iwt[..., :2])


def moving_point_events(num_bins=4, flow=(1.0, 0.5), per_bin=6):
    """Window 0: one point moving at ``flow`` px/bin, events at regular times; window 1: no events."""
    zs = torch.cat([i + torch.linspace(0.05, 0.95, per_bin, dtype=torch.float64) for i in range(num_bins)])
    xy = torch.stack([3.3 + zs * flow[0], 2.6 + zs * flow[1]], dim=1)
    n = len(zs)
    flows = torch.zeros(2, num_bins, 2, 10, 12, dtype=torch.float64)
    flows[:, :, 0], flows[:, :, 1] = flow
    polarity, batch = torch.ones(n, dtype=torch.float64), torch.zeros(n, dtype=torch.int64)
    return (xy, zs, zs.floor().long(), polarity, batch), flows


def test_rsat_per_window_with_backend_name_or_object():
    events, flows = moving_point_events()
    by_name = rsat(*events, flows, "batched")
    by_object = rsat(*events, flows, get_backend("batched"))
    assert by_name.shape == (2,)
    torch.testing.assert_close(by_name, by_object, rtol=0, atol=0)
    assert 0 < float(by_name[0]) < 0.9  # true motion: sharper than no motion
    assert float(by_name[1]) == 0.0  # a window without events
    still = rsat(*events, torch.zeros_like(flows), "naive")
    assert float(still[0]) == pytest.approx(1.0, abs=1e-8)


def test_rsat_is_the_last_reference_ratio_with_base_t():
    events, flows = moving_point_events()
    backend = get_backend("batched")
    num_bins = flows.shape[1]
    moved = cm_loss_per_reference(*backend.warp_splat(*events, flows, num_bins))[0, num_bins]
    zero = torch.zeros_like(flows)
    still = cm_loss_per_reference(*backend.warp_splat(*events, zero, num_bins))[0, num_bins]
    assert float(rsat(*events, flows, backend)[0]) == pytest.approx(float(moved / (still + EPS)), rel=1e-14)


def test_rsat_rejects_bad_flows():
    events, flows = moving_point_events()
    with pytest.raises(EvdepthInputError, match="'flows'"):
        rsat(*events, flows[0], "batched")
