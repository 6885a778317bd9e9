"""The warp-out guard: a flow-bound penalty plus the network's depth floor (docs/design.md §4.1)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evdepth.backends import get_backend
from evdepth.events.batch import collate_events
from evdepth.events.clip import make_clip
from evdepth.loss import kept_fraction, motion_bound_penalty, warp_window, window_loss
from evdepth.model import DepthPoseNet
from evdepth.sim.config import SimConfig
from evdepth.sim.world import simulate_sequence

T, H, W = 10, 48, 64


def test_penalty_is_zero_within_the_bounds_and_quadratic_beyond():
    depths = torch.full((1, T, 1, H, W), 2.0)
    poses = torch.zeros(1, T, 6)
    poses[..., 0] = 0.1  # |ω| at the rotation bound
    poses[..., 5] = 0.5  # |t| = 0.25 of the depth: at the translation bound
    assert motion_bound_penalty(depths, poses, 0.1, 0.25) == 0
    poses[..., 0] = 0.3  # (3 - 1)^2 = 4 for every bin
    poses[..., 5] = 1.0  # (2 - 1)^2 = 1 at every pixel
    assert motion_bound_penalty(depths, poses, 0.1, 0.25).item() == pytest.approx(5.0)
    poses.requires_grad_(True)
    depths.requires_grad_(True)
    motion_bound_penalty(depths, poses, 0.1, 0.25).backward()
    assert (poses.grad[..., 0] > 0).all() and (poses.grad[..., 5] > 0).all()  # pulls the motion back
    assert (depths.grad < 0).all()  # and the depth up


def test_kept_fraction_counts_masked_contributions():
    xy = torch.tensor([[10.0, 10.0], [30.0, 20.0]])
    events = collate_events([[_events(xy[:1])] + [_events(xy[1:])] + [_events(xy[:0])] * (T - 2)])
    backend = get_backend("naive")
    iwe, _ = warp_window(torch.zeros(1, T, 2, H, W), events, backend, base=5)
    assert kept_fraction(iwe, events, 5).item() == pytest.approx(1.0)
    flows = torch.zeros(1, T, 2, H, W)
    flows[:, :, 0, :, 25:] = 100.0  # the second event (x = 30) is warped out; the first stays
    iwe, _ = warp_window(flows, events, backend, base=5)
    # event 0 in bin 0 contributes to r = 0..5 (6 refs), event 1 in bin 1 to r = 0..6 (7 refs)
    assert kept_fraction(iwe, events, 5).item() == pytest.approx(6 / 13)


def _events(xy: torch.Tensor):
    from evdepth.events.types import Events

    n = xy.shape[0]
    # 12 identical events per bin so that a bin with one position is not empty (min 10 events)
    t = np.linspace(0.0, 0.001, 12 * n) if n else np.zeros(0)
    return Events(t, np.repeat(xy[:, 0].numpy(), 12), np.repeat(xy[:, 1].numpy(), 12), np.ones(12 * n))


@pytest.fixture(scope="module")
def drone_clip():
    cfg = SimConfig(
        scene="forest_noise",
        motion="drone",
        room_length=12.0,
        room_width=10.0,
        room_height=4.0,
        drone_speed=3.0,
        drone_height=1.5,
    )
    seq = simulate_sequence(cfg, height=H, width=W, duration=0.4, bin_duration=0.02, bin_cap=None, seed=1)
    offsets = seq.bins.offsets
    bins = [seq.events[int(offsets[i]) : int(offsets[i + 1])] for i in range(seq.n_bins)]
    return make_clip(bins, seq.K, H, W), torch.tensor(seq.K, dtype=torch.float32)[None]


def _train_at_high_lr(drone_clip, guarded: bool, steps: int = 36, lr: float = 1e-2) -> list[float]:
    """Kept fraction per learning step of the network trained on the two windows of the clip."""
    clip, K = drone_clip
    torch.manual_seed(0)
    net = DepthPoseNet(min_depth=0.1 if guarded else 0.0)
    optimizer = torch.optim.Adam(net.parameters(), lr=lr)
    backend = get_backend("batched")
    frames = torch.from_numpy(clip.frames)
    kept = []
    for step in range(steps):
        w = step % (clip.n_bins // T)
        if w == 0:
            net.reset()
        events = collate_events([clip.events[w * T : (w + 1) * T]])
        outputs = [net(frames[w * T + k][None]) for k in range(T)]
        depths = torch.stack([d for d, _ in outputs], 1)
        poses = torch.stack([p for _, p in outputs], 1)
        loss = window_loss(
            depths,
            poses,
            K,
            events,
            backend,
            base=5,
            geo_weight=0.0,
            geo_direction="later_to_earlier",
            guard_weight=1.0 if guarded else 0.0,
            guard_rotation=0.1,
            guard_translation=0.25,
        )
        kept.append(float(kept_fraction(loss.iwe, events, 5)))
        optimizer.zero_grad()
        loss.total.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        optimizer.step()
        net.detach()
    return kept


@pytest.mark.slow
def test_high_learning_rate_collapses_without_the_guard_and_not_with_it(drone_clip):
    paper = _train_at_high_lr(drone_clip, guarded=False)
    guarded = _train_at_high_lr(drone_clip, guarded=True)
    assert paper[0] > 0.5 and guarded[0] > 0.5  # both start with most events inside the image
    assert max(paper[-8:]) < 0.02  # every event warped out: the masked loss's degenerate minimum, for good
    assert np.mean(guarded[-8:]) > 0.4  # the guard brings training back out of it
