"""Hand-computed cases of docs/design.md §3: positions, bilinear splat, time weights, window, masking."""

from __future__ import annotations

import math

import pytest
import torch

from evdepth.loss import cm_loss

HEIGHT, WIDTH = 8, 10


def events(rows, num_bins):
    """One window; rows are (x, y, z, p); returns warp_splat's event arguments."""
    t = torch.tensor(rows, dtype=torch.float64).reshape(-1, 4)
    bins = t[:, 2].floor().long().clamp_max(num_bins - 1)
    batch = torch.zeros(len(t), dtype=torch.int64)
    return t[:, :2].contiguous(), t[:, 2].contiguous(), bins, t[:, 3].contiguous(), batch


def constant_flows(per_bin, height=HEIGHT, width=WIDTH):
    """Flows (1, T, 2, H, W) equal to (u_j, v_j) everywhere in map j."""
    flows = torch.zeros(1, len(per_bin), 2, height, width, dtype=torch.float64)
    for j, (u, v) in enumerate(per_bin):
        flows[0, j, 0], flows[0, j, 1] = u, v
    return flows


def hand_splat(x, y, value):
    """The 4-pixel bilinear splat of ``value`` at (x, y), as a dict {(row, col): weight}."""
    cx, cy = math.floor(x), math.floor(y)
    fx, fy = x - cx, y - cy
    return {
        (cy, cx): value * (1 - fx) * (1 - fy),
        (cy, cx + 1): value * fx * (1 - fy),
        (cy + 1, cx): value * (1 - fx) * fy,
        (cy + 1, cx + 1): value * fx * fy,
    }


def test_single_event_positions_weights_and_polarity(backend_name, make_backend):
    """An event at (2.25, 3.5), z = 1.5, flow (0.5, -0.25) px/bin: at reference r it sits at x + (r - z)·u."""
    u, v, base = 0.5, -0.25, 3
    args = events([(2.25, 3.5, 1.5, -1.0)], num_bins=3)
    iwe, iwt = make_backend(backend_name).warp_splat(*args, constant_flows([(u, v)] * 3), base)
    assert iwe.shape == (1, 2, 4, HEIGHT, WIDTH)
    assert float(iwe[0, 1].abs().sum()) == 0 and float(iwt[0, 1].abs().sum()) == 0  # p < 0: channel 0 only
    for r in range(4):  # window 1 - 3 + 1 <= r <= 1 + 3: every reference
        expected_e = torch.zeros(HEIGHT, WIDTH, dtype=torch.float64)
        expected_t = torch.zeros(HEIGHT, WIDTH, dtype=torch.float64)
        x, y = 2.25 + (r - 1.5) * u, 3.5 + (r - 1.5) * v
        for (row, col), w in hand_splat(x, y, 1.0).items():
            expected_e[row, col] += w
            expected_t[row, col] += w * (1 - abs(r - 1.5) / base)
        torch.testing.assert_close(iwe[0, 0, r], expected_e, rtol=0, atol=1e-12)
        torch.testing.assert_close(iwt[0, 0, r], expected_t, rtol=0, atol=1e-12)


def test_iterative_steps_sample_the_current_map(backend_name, make_backend):
    """Different flow per bin: the event at z = 0.25 moves 0.75·u_0 to r = 1, then u_1, then u_2."""
    per_bin = [(1.0, 0.0), (0.5, 1.0), (-1.5, 0.5)]
    args = events([(1.5, 1.5, 0.25, 1.0)], num_bins=3)
    iwe, _ = make_backend(backend_name).warp_splat(*args, constant_flows(per_bin), 5)
    expected_positions = [(1.25, 1.5), (2.25, 1.5), (2.75, 2.5), (1.25, 3.0)]
    for r, (x, y) in enumerate(expected_positions):
        expected = torch.zeros(HEIGHT, WIDTH, dtype=torch.float64)
        for (row, col), w in hand_splat(x, y, 1.0).items():
            expected[row, col] += w
        torch.testing.assert_close(iwe[0, 1, r], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("bin_index,base", [(0, 1), (2, 1), (1, 2), (3, 2), (2, 4), (1, 9)])
def test_contribution_window(backend_name, make_backend, bin_index, base):
    num_bins = 4
    args = events([(4.4, 3.3, bin_index + 0.5, 1.0)], num_bins)
    iwe, iwt = make_backend(backend_name).warp_splat(*args, constant_flows([(0.0, 0.0)] * num_bins), base)
    got = [r for r in range(num_bins + 1) if float(iwe[0, 1, r].sum()) > 0]
    assert got == [r for r in range(num_bins + 1) if bin_index - base + 1 <= r <= bin_index + base]
    for r in got:  # a zero-flow event splats weight 1 in total, and 1 - |r - z| / base in iwt
        assert float(iwe[0, 1, r].sum()) == pytest.approx(1.0, abs=1e-12)
        assert float(iwt[0, 1, r].sum()) == pytest.approx(1 - abs(r - bin_index - 0.5) / base, abs=1e-12)


@pytest.mark.parametrize("chain", ["forward", "backward"])
def test_event_leaving_at_one_step_contributes_nowhere(backend_name, make_backend, chain):
    """With base = 1 the event only reaches its own bin's edges, yet leaving at a far step masks it."""
    num_bins = 3
    if chain == "forward":  # bin 0 event; map 1 (edge 1 -> 2) throws it out to the left
        args, push = events([(3.2, 3.5, 0.5, 1.0)], num_bins), 1
    else:  # bin 2 event; map 0 (edge 1 -> 0 backwards) throws it out to the left
        args, push = events([(3.2, 3.5, 2.5, 1.0)], num_bins), 0
    backend = make_backend(backend_name)
    still = constant_flows([(0.0, 0.0)] * num_bins)
    iwe_still, _ = backend.warp_splat(*args, still, 1)
    assert float(iwe_still.sum()) == pytest.approx(2.0)  # control: two references, weight 1 each
    pushed = still.clone()
    pushed[0, push, 0] = 10.0 if chain == "backward" else -10.0
    iwe, iwt = backend.warp_splat(*args, pushed, 1)
    assert float(iwe.abs().sum()) == 0 and float(iwt.abs().sum()) == 0


def test_border_events(backend_name, make_backend):
    """x = W-1 or y = H-1 never count (even moving inward); (0, 0) counts; landing on x = W-1 masks."""
    backend = make_backend(backend_name)
    inward = constant_flows([(-0.5, -0.5)] * 2)
    for x, y in [(WIDTH - 1.0, 3.0), (3.0, HEIGHT - 1.0), (WIDTH - 1.0, HEIGHT - 1.0), (-1e-9, 2.0)]:
        iwe, _ = backend.warp_splat(*events([(x, y, 0.5, 1.0)], 2), inward, 2)
        assert float(iwe.abs().sum()) == 0, (x, y)
    iwe, _ = backend.warp_splat(*events([(0.0, 0.0, 1.0, 1.0)], 2), constant_flows([(0.0, 0.0)] * 2), 2)
    assert float(iwe[0, 1, :, 0, 0].sum()) == pytest.approx(3.0)  # r = 0, 1, 2, all on the corner pixel
    # Starting at x = W-4 at z = 0 with u = 1 px/bin: x = W-1 exactly at r = 3 -> masked.
    rightward = constant_flows([(1.0, 0.0)] * 3)
    iwe, _ = backend.warp_splat(*events([(WIDTH - 4.0, 2.0, 0.0, 1.0)], 3), rightward, 1)
    assert float(iwe.abs().sum()) == 0
    iwe, _ = backend.warp_splat(*events([(WIDTH - 4.5, 2.0, 0.0, 1.0)], 3), rightward, 1)
    assert float(iwe.sum()) == pytest.approx(2.0)  # control: W - 1.5 at r = 3 is inside; base 1 -> r = 0, 1


def test_no_events_gives_zero_images_and_a_zero_gradient(backend_name, make_backend):
    flows = torch.randn(2, 3, 2, HEIGHT, WIDTH, dtype=torch.float64, requires_grad=True)
    empty_xy = torch.zeros(0, 2, dtype=torch.float64)
    empty = torch.zeros(0, dtype=torch.float64)
    no_index = torch.zeros(0, dtype=torch.int64)
    iwe, iwt = make_backend(backend_name).warp_splat(empty_xy, empty, no_index, empty, no_index, flows, 2)
    assert iwe.shape == iwt.shape == (2, 2, 4, HEIGHT, WIDTH)
    assert float(iwe.detach().abs().sum()) == 0 and float(iwt.detach().abs().sum()) == 0
    loss = cm_loss(iwe, iwt)
    assert float(loss.detach()) == 0
    loss.backward()
    assert flows.grad is not None and float(flows.grad.abs().sum()) == 0


def test_event_order_does_not_matter(backend_name, make_backend, random_case):
    case = random_case(21)
    backend = make_backend(backend_name)
    iwe, iwt = backend.warp_splat(*case.args())
    order = torch.randperm(case.num_events, generator=torch.Generator().manual_seed(0))
    shuffled = (
        case.xy[order],
        case.z[order],
        case.bin[order],
        case.p[order],
        case.batch[order],
        case.flows,
        case.base,
    )
    iwe_s, iwt_s = backend.warp_splat(*shuffled)
    torch.testing.assert_close(iwe_s, iwe, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(iwt_s, iwt, rtol=1e-12, atol=1e-12)
