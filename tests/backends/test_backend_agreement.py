"""All backends agree with the naive oracle on random ragged cases: images, CM loss and its flow gradient."""

from __future__ import annotations

import pytest
import torch

from evdepth.backends.bilinear import inside
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.loss import cm_loss

# (seed, B, T, H, W, base, max events per (window, bin)); H != W everywhere, base below, at and above T.
CASES = [
    (1, 1, 1, 5, 7, 1, 8),
    (2, 2, 3, 7, 9, 2, 6),
    (3, 2, 4, 6, 11, 4, 5),
    (4, 3, 2, 9, 5, 5, 4),
    (5, 1, 5, 8, 6, 2, 4),
]
TOLERANCE = {torch.float64: 1e-6, torch.float32: 1e-4}


def relative_error(actual: torch.Tensor, expected: torch.Tensor) -> float:
    return float((actual - expected).abs().max() / expected.abs().max().clamp_min(1e-30))


def outputs(backend, case):
    flows = case.flows.clone().requires_grad_(True)
    iwe, iwt = backend.warp_splat(*case.args(flows=flows))
    loss = cm_loss(iwe, iwt)
    loss.backward()
    return iwe.detach(), iwt.detach(), loss.detach(), flows.grad


@pytest.mark.parametrize("motion", ["iterative", "linear"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("seed,batch_size,num_bins,height,width,base,max_per_bin", CASES)
def test_backend_agrees_with_oracle(
    candidate_name,
    make_backend,
    random_case,
    motion,
    dtype,
    seed,
    batch_size,
    num_bins,
    height,
    width,
    base,
    max_per_bin,
):
    case = random_case(seed, batch_size, num_bins, height, width, base, max_per_bin).to(dtype)
    oracle = outputs(make_backend("naive", motion), case)
    candidate = outputs(make_backend(candidate_name, motion), case)
    assert oracle[0].sum() > 0, "the case must have contributing events"
    for name, got, expected in zip(("iwe", "iwt", "loss", "grad_flows"), candidate, oracle, strict=True):
        assert got.dtype == dtype and got.shape == expected.shape, name
        assert relative_error(got, expected) <= TOLERANCE[dtype], name


def test_random_cases_exercise_masking_and_empty_groups(random_case, make_backend):
    """The agreement cases are only meaningful if some events are masked and some groups are empty."""
    backend = make_backend("batched")
    for seed, batch_size, num_bins, height, width, base, max_per_bin in CASES:
        case = random_case(seed, batch_size, num_bins, height, width, base, max_per_bin)
        events, warped = backend.warp(*case.args()[:-1])
        started = events.valid & inside(events.x, events.y, height, width)
        assert bool((started & ~warped.alive).any()), f"seed {seed}: no event masked by the warp"
        if batch_size * num_bins > 1:
            assert bool((~events.valid.any(dim=2)).any()), f"seed {seed}: no empty (window, bin) group"
        if batch_size >= 3:
            assert not bool(events.valid[2].any()), f"seed {seed}: window 2 is not empty"


@pytest.mark.parametrize("motion", ["iterative", "linear"])
@pytest.mark.parametrize("base", [2, 5])
def test_kernel_agrees_with_batched_on_images_of_several_strips(make_backend, motion, base):
    """The kernel's warp and adjoint take the events strip by strip of 16 image rows (docs/design.md §3.8): on
    an image of five strips, with flows that carry events across strip boundaries, it agrees with the batched
    backend in images, loss and flow gradient (float64)."""
    inputs = synthetic_cm_inputs(
        400, batch_size=2, num_bins=5, height=70, width=36, base=base, max_flow=4.0, dtype=torch.float64
    )
    xy, z, bin, p, batch, flows = [t.detach() for t in inputs.args()]
    results = []
    for name in ("batched", "kernel"):
        leaf = flows.clone().requires_grad_(True)
        iwe, iwt = make_backend(name, motion).warp_splat(xy, z, bin, p, batch, leaf, base)
        loss = cm_loss(iwe, iwt)
        loss.backward()
        results.append((iwe.detach(), iwt.detach(), loss.detach(), leaf.grad))
    assert results[0][3].abs().sum() > 0, "the case must have a flow gradient"
    for expected, actual in zip(*results, strict=True):
        assert relative_error(actual, expected) < TOLERANCE[torch.float64]
