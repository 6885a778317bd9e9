"""The compute bound of the learning step (evdepth.bench.roofline): the network's FLOPs against a count by
hand from the architecture of docs/design.md §6, and the matmul rate's bookkeeping."""

from __future__ import annotations

import pytest
import torch

from evdepth.bench.roofline import MatmulRate, network_flops
from evdepth.errors import EvdepthInputError
from evdepth.model import DepthPoseNet


def _conv(c_in: int, c_out: int, kernel: int, height: int, width: int) -> int:
    """FLOPs of one convolution (a multiply-add = 2) with an output of height x width pixels."""
    return 2 * c_in * c_out * kernel * kernel * height * width


def _forward_flops_per_bin(height: int, width: int) -> tuple[int, int]:
    """(all convolutions, the stem) of one bin of the default DepthPoseNet at height x width."""
    h2, w2, h4, w4, h8, w8 = height // 2, width // 2, height // 4, width // 4, height // 8, width // 8
    h16, w16, h32, w32 = -(-h8 // 2), -(-w8 // 2), -(-h8 // 4), -(-w8 // 4)
    stem = _conv(2, 16, 7, h2, w2)
    encoder = _conv(16, 32, 3, h4, w4) * 2 + _conv(32, 32, 3, h4, w4)  # conv1 and skip, conv2
    encoder += _conv(32, 64, 3, h8, w8) * 2 + _conv(64, 64, 3, h8, w8)
    gru = 2 * _conv(64, 192, 3, h8, w8)  # conv_x and conv_h (the first step's on the zero state too)
    depth_head = _conv(64, 64, 3, h8, w8) + _conv(64, 1, 3, h8, w8)
    pose_head = _conv(64, 64, 3, h16, w16) + _conv(64, 64, 3, h32, w32) + _conv(64, 6, 3, h32, w32)
    return stem + encoder + gru + depth_head + pose_head, stem


@pytest.mark.parametrize("batch_over_time", [True, False])
def test_network_flops_match_the_architecture_count(batch_over_time):
    batch, steps, height, width = 2, 3, 48, 64
    net = DepthPoseNet(batch_over_time=batch_over_time)
    frames = torch.rand(batch, steps, 2, height, width, generator=torch.Generator().manual_seed(0))
    flops = network_flops(net, frames)
    per_bin, stem = _forward_flops_per_bin(height, width)
    assert flops.forward == batch * steps * per_bin
    # Every convolution's backward computes its weight gradient and its input gradient (one forward's FLOPs
    # each), except the stem's input gradient (the frames need none) and the first step's conv_h input
    # gradient (the state a window starts from is detached).
    first_state = _conv(64, 192, 3, height // 8, width // 8)
    assert flops.backward == batch * steps * (2 * per_bin - stem) - batch * first_state
    assert flops.total == flops.forward + flops.backward


def test_network_flops_leave_the_network_untouched():
    net = DepthPoseNet()
    frames = torch.rand(1, 2, 2, 40, 40)
    net.forward_window(frames)
    hidden = net.hidden.clone()
    network_flops(net, frames)
    assert torch.equal(net.hidden, hidden)
    assert all(p.grad is None for p in net.parameters())


def test_matmul_rate_summarises_its_calls():
    rate = MatmulRate(size=64)
    samples = [rate.measure() for _ in range(3)]
    assert all(s > 0 for s in samples) and rate.samples_gflops == samples
    assert rate.median_gflops(skip=1) == pytest.approx((samples[1] + samples[2]) / 2)  # median of two
    with pytest.raises(EvdepthInputError, match="skip"):
        rate.median_gflops(skip=3)
    with pytest.raises(EvdepthInputError, match="size"):
        MatmulRate(size=0)
