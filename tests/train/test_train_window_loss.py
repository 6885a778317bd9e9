"""The window loss L_CM + λ·L_geo: agreement with an independent composition, the motion it prefers,
the geometric term, and that its gradient reaches every part of the network."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from train_helpers import learning_settings

from evdepth.backends import get_backend
from evdepth.events.batch import EventBatch
from evdepth.geometry import flow_from_depth_pose, make_intrinsics
from evdepth.loss import cm_loss
from evdepth.loss.window import window_loss, window_rsat
from evdepth.model import DepthPoseNet

H, W, T = 40, 48, 4
#: The loss settings of the calls that use the defaults of conf/loss/default.yaml (the guard off).
LOSS = {"base": 5, "geo_weight": 0.05, "geo_direction": "later_to_earlier"}
FX = 40.0


def _K(B: int) -> torch.Tensor:
    return torch.as_tensor(make_intrinsics(FX, FX, (W - 1) / 2, (H - 1) / 2), dtype=torch.float32).expand(
        B, 3, 3
    )


def translating_events(u: float, v: float, B: int = 1, per_bin: int = 150, seed: int = 0) -> EventBatch:
    """Events of points moving with a constant flow (u, v) px/bin; each point fires once per bin."""
    rng = np.random.default_rng(seed)
    xy, z, bins, batch = [], [], [], []
    for b in range(B):
        x0 = rng.uniform(8, W - 9, size=per_bin)
        y0 = rng.uniform(8, H - 9, size=per_bin)
        for i in range(T):
            zi = np.sort(i + rng.uniform(0, 1, size=per_bin))
            xy.append(np.stack([x0 + u * zi, y0 + v * zi], axis=1))
            z.append(zi)
            bins.append(np.full(per_bin, i))
            batch.append(np.full(per_bin, b))
    n = sum(len(a) for a in z)
    return EventBatch(
        xy=torch.tensor(np.concatenate(xy), dtype=torch.float32),
        z=torch.tensor(np.concatenate(z), dtype=torch.float32),
        bin=torch.tensor(np.concatenate(bins), dtype=torch.int64),
        p=torch.ones(n),
        batch=torch.tensor(np.concatenate(batch), dtype=torch.int64),
        B=B,
        T=T,
    )


def _constant(depth: float, tx: float, B: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    depths = torch.full((B, T, 1, H, W), depth)
    poses = torch.zeros(B, T, 6)
    poses[..., 3] = tx
    return depths, poses


def test_cm_term_equals_an_independent_composition_per_bin():
    events = translating_events(1.5, -0.5, B=2)
    gen = torch.Generator().manual_seed(1)
    depths = 2 + torch.rand(2, T, 1, H, W, generator=gen)
    poses = 0.02 * torch.randn(2, T, 6, generator=gen)
    K = _K(2)
    terms = window_loss(
        depths,
        poses,
        K,
        events,
        get_backend("batched"),
        base=2,
        geo_weight=0.0,
        geo_direction="later_to_earlier",
    )
    # Independent: one flow per (window, bin) with a (3, 3) K, the naive oracle backend, the §4 loss.
    flows = torch.stack(
        [
            torch.stack(
                [flow_from_depth_pose(depths[b, k][None], poses[b, k][None], K[0])[0] for k in range(T)]
            )
            for b in range(2)
        ]
    )
    iwe, iwt = get_backend("naive").warp_splat(
        events.xy, events.z, events.bin, events.p, events.batch, flows, 2
    )
    torch.testing.assert_close(terms.flows, flows, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(terms.cm, cm_loss(iwe, iwt), rtol=1e-4, atol=1e-6)
    assert float(terms.geo) == 0.0 and torch.equal(terms.total, terms.cm)


def test_true_motion_gives_the_sharpest_images():
    u, depth = 1.2, 3.0
    events = translating_events(u, 0.0)
    backend = get_backend("batched")
    tx_true = -u * depth / FX  # u = x - x' = -fx tx / D for a pure translation
    losses = {}
    for name, tx in {"true": tx_true, "still": 0.0, "opposite": -tx_true, "double": 2 * tx_true}.items():
        depths, poses = _constant(depth, tx)
        terms = window_loss(
            depths, poses, _K(1), events, backend, base=2, geo_weight=0.0, geo_direction="later_to_earlier"
        )
        losses[name] = float(terms.cm)
        if name == "true":
            torch.testing.assert_close(
                terms.flows[:, :, 0], torch.full((1, T, H, W), u), rtol=1e-4, atol=1e-4
            )
            assert float(window_rsat(terms.flows, events, backend)[0]) < 0.9
    assert losses["true"] < min(losses["still"], losses["opposite"], losses["double"])


def test_geo_term_is_zero_for_consistent_depths_and_weighted_by_lambda():
    events = translating_events(0.5, 0.0)
    backend = get_backend("batched")
    # A fronto-parallel plane at constant depth with a pure sideways motion: the depth maps agree exactly.
    depths, poses = _constant(3.0, 0.01)
    consistent = window_loss(
        depths, poses, _K(1), events, backend, base=5, geo_weight=0.05, geo_direction="later_to_earlier"
    )
    assert float(consistent.geo) == pytest.approx(0.0, abs=1e-6)
    # Depth maps that change from bin to bin are inconsistent: geo > 0, total = cm + λ geo.
    depths = depths * torch.linspace(1.0, 2.0, T)[None, :, None, None, None]
    for lam in (0.05, 0.5):
        terms = window_loss(
            depths, poses, _K(1), events, backend, base=5, geo_weight=lam, geo_direction="later_to_earlier"
        )
        assert float(terms.geo) > 0.05
        torch.testing.assert_close(terms.total, terms.cm + lam * terms.geo)


def test_gradient_reaches_every_network_part():
    torch.manual_seed(0)
    net = DepthPoseNet()
    events = translating_events(1.0, 0.5)
    frames = torch.zeros(1, T, 2, H, W)
    for i in range(T):  # count frames of the events of each bin
        sel = events.bin == i
        x, y = events.xy[sel, 0].round().long(), events.xy[sel, 1].round().long()
        frames[0, i, 1].index_put_((y, x), torch.ones(len(x)), accumulate=True)
    depths, poses = zip(*(net(frames[:, i]) for i in range(T)), strict=True)
    terms = window_loss(
        torch.stack(depths, 1), torch.stack(poses, 1), _K(1), events, get_backend("batched"), **LOSS
    )
    terms.total.backward()
    for part in ("encoder", "memory", "depth_head", "pose_head"):
        grads = [p.grad for p in getattr(net, part).parameters()]
        assert all(g is not None and torch.isfinite(g).all() for g in grads), part
        assert sum(float(g.abs().sum()) for g in grads) > 0, part


def test_mismatched_events_are_rejected():
    depths, poses = _constant(3.0, 0.0)
    with pytest.raises(ValueError, match="events"):
        window_loss(depths, poses, _K(1), translating_events(0, 0, B=2), get_backend("batched"), **LOSS)


def test_diagnostic_variants_use_gt_pose_or_supervise_depth():
    """gt_pose: the flows come from the GT poses, not the network's; supervised_depth: the total is the
    scale-invariant error to GT depth (the CM terms are the self-supervised ones, for monitoring)."""
    from evdepth.errors import EvdepthInputError
    from evdepth.loss.supervised import scale_invariant_depth_loss
    from evdepth.train.recurrent import RecurrentSchedule

    events = translating_events(1.0, 0.0)
    depths, wrong = _constant(2.0, 0.0)
    _, gt_poses = _constant(2.0, -1.0 * 2.0 / FX)  # u = -fx tx / D = 1 px/bin
    gt_depths = torch.rand(1, T, H, W) + 1
    K = _K(1)

    def schedule(variant: str) -> RecurrentSchedule:
        learning = learning_settings(geo_weight=0.0, guard_weight=0.0, variant=variant)
        return RecurrentSchedule(DepthPoseNet(), get_backend("batched"), learning)

    plain = schedule("self_supervised").window_loss(depths, wrong, K, events)
    gt_pose = schedule("gt_pose").window_loss(depths, wrong, K, events, gt_depths, gt_poses)
    expected = window_loss(
        depths,
        gt_poses,
        K,
        events,
        get_backend("batched"),
        base=5,
        geo_weight=0.0,
        geo_direction="later_to_earlier",
    )
    assert torch.equal(gt_pose.flows, expected.flows) and not torch.equal(plain.flows, gt_pose.flows)
    assert gt_pose.cm < plain.cm  # the true motion sharpens the events

    supervised = schedule("supervised_depth").window_loss(depths, wrong, K, events, gt_depths, gt_poses)
    assert torch.equal(supervised.total, scale_invariant_depth_loss(depths, gt_depths))
    assert torch.equal(supervised.cm, plain.cm)
    with pytest.raises(EvdepthInputError, match="variant"):
        schedule("gt_pose").window_loss(depths, wrong, K, events)  # no GT in the batch
    with pytest.raises(EvdepthInputError, match="'variant'"):
        learning_settings(variant="cheating")
