"""The one learning step (evdepth.train.step): its loss, gradients and update equal the formula every caller
used before it (T forwards, ``L_CM + λ·L_geo``, backward, gradient-norm clip, Adam, detach), bit for bit; its
phase timer sees every phase; the benchmarks' grouping of phases keeps one sample per part and step."""

from __future__ import annotations

import copy

import pytest
import torch
from train_helpers import learning_settings

from evdepth.backends import get_backend
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.bench.timing import SplitTimer
from evdepth.geometry import flow_from_depth_pose, make_intrinsics, window_geometric_consistency
from evdepth.loss import cm_loss
from evdepth.model import DepthPoseNet
from evdepth.train.step import STEP_PHASES, learning_step

B, T, H, W, BASE = 2, 3, 40, 48, 2


def _window(seed: int = 0):
    """A fixed window: count-like frames (B, T, 2, H, W), K (B, 3, 3) and the events of the CM op."""
    gen = torch.Generator().manual_seed(seed)
    frames = torch.poisson(torch.full((B, T, 2, H, W), 0.3), generator=gen)
    K = torch.as_tensor(make_intrinsics(30.0, 30.0, (W - 1) / 2, (H - 1) / 2), dtype=torch.float32)
    events = synthetic_cm_inputs(40, batch_size=B, num_bins=T, height=H, width=W, base=BASE, seed=seed).events
    return frames, K.expand(B, 3, 3), events


def _reference_step(net, optimizer, backend, frames, K, events, geo_weight, grad_clip, own_loss=True):
    """The step as bench_online / the pipeline wrote it before the one step existed, from the pieces."""
    depths, poses = net.forward_window(frames)
    flows = flow_from_depth_pose(depths, poses, K[:, None].expand(-1, T, -1, -1))
    iwe, iwt = backend.warp_splat(events.xy, events.z, events.bin, events.p, events.batch, flows, BASE)
    cm = cm_loss(iwe, iwt, backend=backend if own_loss else None)
    geo = window_geometric_consistency(depths, poses, K).loss
    optimizer.zero_grad(set_to_none=True)
    total = cm + geo_weight * geo
    total.backward()
    torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
    optimizer.step()
    net.detach()
    return cm, geo, total


@pytest.mark.parametrize("own_loss", [True, False])
def test_step_equals_the_formula_bit_for_bit(own_loss):
    torch.manual_seed(0)
    net = DepthPoseNet()
    reference, initial = copy.deepcopy(net), copy.deepcopy(net)
    learning = learning_settings(
        lr=1e-3, grad_clip=0.5, geo_weight=0.05, window=T, base=BASE, guard_weight=0.0
    )
    backend = get_backend("batched")
    opt = torch.optim.Adam(net.parameters(), lr=learning.lr, fused=learning.fused_adam)
    ref_opt = torch.optim.Adam(reference.parameters(), lr=learning.lr, fused=learning.fused_adam)
    for step in range(2):  # the second step runs from the carried, detached hidden state and Adam's moments
        frames, K, events = _window(seed=step)
        terms = learning_step(net, opt, backend, learning, frames, K, events, own_cm_loss=own_loss)
        cm, geo, total = _reference_step(reference, ref_opt, backend, frames, K, events, 0.05, 0.5, own_loss)
        assert torch.equal(terms.cm, cm) and torch.equal(terms.geo, geo) and torch.equal(terms.total, total)
        assert float(terms.guard) == 0.0 and float(terms.geo.detach()) > 0.0
        pairs = list(zip(net.named_parameters(), reference.parameters(), strict=True))
        for (name, p), q in pairs:
            assert torch.equal(p.grad, q.grad), f"gradient of {name} after step {step}"
            assert torch.equal(p, q), f"{name} after step {step}"
        moved = zip(net.parameters(), initial.parameters(), strict=True)
        assert any(not torch.equal(p, q) for p, q in moved)  # the step did update the weights
    assert net.hidden is not None and not net.hidden.requires_grad  # detached, not reset


def test_the_clip_and_the_loss_settings_come_from_the_learning_config():
    torch.manual_seed(1)
    net = DepthPoseNet()
    frames, K, events = _window()
    backend = get_backend("batched")
    for geo_weight, grad_clip in ((0.0, None), (0.2, 1e-3)):
        trial = copy.deepcopy(net)
        learning = learning_settings(
            geo_weight=geo_weight, grad_clip=grad_clip, window=T, base=BASE, guard_weight=0.0
        )
        opt = torch.optim.SGD(trial.parameters(), lr=1.0)
        terms = learning_step(trial, opt, backend, learning, frames, K, events)
        assert torch.equal(terms.total, terms.cm + geo_weight * terms.geo)
        norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in trial.parameters()]))
        if grad_clip is None:
            assert norm > 1e-3  # not clipped
        else:
            assert norm == pytest.approx(grad_clip, rel=1e-3)  # clip_grad_norm_ divides by norm + 1e-6


def test_the_phase_timer_sees_every_phase_once_per_step():
    torch.manual_seed(2)
    net = DepthPoseNet()
    frames, K, events = _window()
    learning = learning_settings(window=T, base=BASE, guard_weight=0.1)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    timer = SplitTimer()
    grouped = SplitTimer(parts={"net_forward": "forward", "flow": "cm_loss"})  # jobs/bench_online.py's
    for _ in range(2):
        learning_step(net, opt, get_backend("batched"), learning, frames, K, events, timer=timer)
        learning_step(net, opt, get_backend("batched"), learning, frames, K, events, timer=grouped)
    stats = timer.stats()
    assert tuple(stats) == STEP_PHASES and all(s.repeats == 2 for s in stats.values())
    parts = grouped.stats()
    assert tuple(parts) == ("forward", "cm_loss", "geo_loss", "guard", "backward", "optimizer")
    assert all(s.repeats == 2 for s in parts.values())
    assert grouped.total().repeats == 2
