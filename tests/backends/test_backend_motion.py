"""The linear motion model against the iterative one (docs/design.md §3 and the cheaper variant)."""

from __future__ import annotations

import pytest
import torch

from evdepth.loss import cm_loss


def relative_error(actual: torch.Tensor, expected: torch.Tensor) -> float:
    return float((actual - expected).abs().max() / expected.abs().max().clamp_min(1e-30))


@pytest.mark.parametrize("name", ["naive", "batched"])
def test_linear_equals_iterative_for_a_uniform_flow(name, make_backend, random_case):
    """Flow constant over space and bins: the iterated steps add up to the straight line x + (r - z)·u."""
    case = random_case(31, batch_size=2, num_bins=4, height=9, width=12, base=3)
    flows = torch.zeros_like(case.flows)
    flows[0, :, 0], flows[0, :, 1], flows[1, :, 0], flows[1, :, 1] = 0.7, -0.4, -0.9, 0.3
    iterative = make_backend(name, "iterative").warp_splat(*case.args(flows=flows))
    linear = make_backend(name, "linear").warp_splat(*case.args(flows=flows))
    assert float(iterative[0].sum()) > 0
    for a, b in zip(linear, iterative, strict=True):
        assert relative_error(a, b) < 1e-12


def test_linear_equals_iterative_for_one_bin(make_backend, random_case):
    """With T = 1 both chains take one step from the original position in map 0: the models coincide."""
    case = random_case(32, batch_size=2, num_bins=1, height=7, width=10, base=1)
    iterative = make_backend("batched", "iterative").warp_splat(*case.args())
    linear = make_backend("batched", "linear").warp_splat(*case.args())
    for a, b in zip(linear, iterative, strict=True):
        assert relative_error(a, b) < 1e-12


def test_linear_differs_from_iterative_for_a_varying_flow(make_backend, random_case):
    case = random_case(33, batch_size=2, num_bins=4, height=9, width=12, base=3)
    iterative = make_backend("batched", "iterative").warp_splat(*case.args())
    linear = make_backend("batched", "linear").warp_splat(*case.args())
    assert relative_error(linear[0], iterative[0]) > 1e-2
    assert abs(float(cm_loss(*linear)) - float(cm_loss(*iterative))) > 1e-4


def test_linear_uses_the_own_bin_map_at_the_original_position(backend_name, make_backend):
    """One event in bin 1 of 3: only map 1 matters, sampled at the event's own position."""
    height, width = 8, 10
    flows = torch.zeros(1, 3, 2, height, width, dtype=torch.float64)
    flows[0, 0] = 5.0  # other maps would throw the event out if they were used
    flows[0, 2] = -5.0
    flows[0, 1, 0] = torch.arange(width, dtype=torch.float64) * 0.1  # u = 0.1·x: 0.45 at x = 4.5
    xy = torch.tensor([[4.5, 3.25]], dtype=torch.float64)
    z = torch.tensor([1.5], dtype=torch.float64)
    args = (xy, z, torch.tensor([1]), torch.tensor([1.0], dtype=torch.float64), torch.tensor([0]))
    iwe, _ = make_backend(backend_name, "linear").warp_splat(*args, flows, 3)
    for r in range(4):
        x = 4.5 + (r - 1.5) * 0.45
        cx = int(x // 1)
        expected = torch.zeros(width, dtype=torch.float64)
        expected[cx], expected[cx + 1] = (1 - (x - cx)) * 0.75, (x - cx) * 0.75  # row 3 gets 1 - 0.25
        torch.testing.assert_close(iwe[0, 1, r, 3], expected, rtol=0, atol=1e-12)
