"""Table 2 (DSEC disparity) scale modes on hand-computed cases: per-frame median, approx. from a training
ratio, and ONE best factor grid-searched over all frames; the evaluation loop's sparse GT and provenance."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from evdepth.data.format import write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.eval.disparity_metrics import (
    BestScaleSearch,
    DisparityAccumulator,
    ScaleGrid,
    disparity_errors,
    disparity_metrics,
    disparity_pair,
)
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events

# Per-frame hand case: after scale 2, errors 0.5, 1.5, 3, 0 on the four valid pixels (gt 0 = invalid).
D_GT = np.array([[10.0, 20.0, 30.0], [40.0, 0.0, 0.0]])
D_PRED = np.array([[10.5, 21.5, 27.0], [40.0, 99.0, 1.0]]) / 2.0


def test_approx_scale_by_hand():
    m = disparity_metrics(D_PRED, D_GT, scale="approx", ratio=2.0)
    assert m["scale"] == 2.0
    assert m["mae"] == pytest.approx((0.5 + 1.5 + 3 + 0) / 4)
    assert m["rmse"] == pytest.approx(math.sqrt((0.25 + 2.25 + 9 + 0) / 4))
    assert m["1pe"] == pytest.approx(50.0)  # 1.5 and 3 exceed 1 px
    assert m["2pe"] == pytest.approx(25.0)  # only 3 exceeds 2 px
    valid = D_GT > 0
    valid[0, 2] = False  # an explicit mask excluding the largest error
    m = disparity_metrics(D_PRED, D_GT, valid, scale="approx", ratio=2.0)
    assert m["mae"] == pytest.approx(2.0 / 3) and m["2pe"] == 0.0


def test_median_scale_by_hand():
    # median gt 25, median pred (10.75 + 13.5) / 2 = 12.125.
    m = disparity_metrics(D_PRED, D_GT, scale="median")
    s = 25.0 / 12.125
    err = np.abs(s * np.array([5.25, 10.75, 13.5, 20.0]) - np.array([10, 20, 30, 40]))
    assert m["scale"] == pytest.approx(s)
    assert m["mae"] == pytest.approx(err.mean())
    assert m["1pe"] == pytest.approx(100 * np.mean(err > 1))


def test_best_is_not_a_per_frame_mode_and_bad_modes():
    with pytest.raises(EvdepthInputError, match="BestScaleSearch"):
        disparity_metrics(D_PRED, D_GT, scale="best")
    with pytest.raises(EvdepthInputError, match="ratio"):
        disparity_metrics(D_PRED, D_GT, scale="approx")
    with pytest.raises(EvdepthInputError, match="scale"):
        disparity_metrics(D_PRED, D_GT, scale="mean")
    assert disparity_metrics(D_PRED, np.zeros_like(D_GT)) == {}
    with pytest.raises(EvdepthInputError, match="best_grid"):
        DisparityAccumulator(("best",))
    with pytest.raises(EvdepthInputError, match="approx_ratio"):
        DisparityAccumulator(("approx",))
    with pytest.raises(EvdepthInputError, match="high"):
        ScaleGrid(2.0, 1.0, 5)
    with pytest.raises(EvdepthInputError, match="steps"):
        ScaleGrid(1.0, 2.0, 1)


# Two frames for the one-factor search. Frame A: pred 1, 1, 1 vs gt 1.5, 1.5, 1.5 -> MAE_A(s) = |s - 1.5|;
# frame B: pred 2 vs gt 6 -> MAE_B(s) = 2 |s - 3|. The mean (|s - 1.5| + 2 |s - 3|) / 2 is least at s = 3
# (0.75), while each frame alone would pick its own scale (1.5 and 3, mean MAE 0).
FRAME_A = (np.ones(3), np.full(3, 1.5))
FRAME_B = (np.array([2.0]), np.array([6.0]))
GRID = ScaleGrid(0.75, 12.0, 5)  # 0.75, 1.5, 3, 6, 12


def test_best_scale_is_one_factor_for_all_frames():
    search = BestScaleSearch(GRID)
    search.add(*FRAME_A)
    search.add(*FRAME_B)
    best = search.result()
    assert best.frames == 2 and not best.at_grid_edge
    assert best.scale == pytest.approx(3.0)
    # At s = 3: A errors 1.5 (all > 1, none > 2), B error 0.
    assert best.errors == pytest.approx({"mae": 0.75, "rmse": 0.75, "1pe": 50.0, "2pe": 0.0})
    # Frame by frame, the best scales differ: the search is not per frame.
    for (pred, gt), own in ((FRAME_A, 1.5), (FRAME_B, 3.0)):
        alone = BestScaleSearch(GRID)
        alone.add(pred, gt)
        assert alone.result().scale == pytest.approx(own)


def test_best_scale_at_the_grid_edge_is_flagged():
    search = BestScaleSearch(ScaleGrid(0.1, 1.0, 5))
    search.add(*FRAME_B)
    best = search.result()
    assert best.at_grid_edge and best.scale == pytest.approx(1.0)
    assert best.errors["mae"] == pytest.approx(4.0)  # |2 * 1 - 6|


def test_best_scale_matches_brute_force_over_the_grid():
    rng = np.random.default_rng(3)
    grid = ScaleGrid(1.0, 100.0, 201)
    frames = [(rng.uniform(0.05, 1.0, n), rng.uniform(2.0, 60.0, n)) for n in (50, 80, 120)]
    search = BestScaleSearch(grid)
    for pred, gt in frames:
        search.add(pred, gt)
    brute = {
        s: {
            k: np.mean([disparity_errors(p, g, s)[k] for p, g in frames])
            for k in ("mae", "rmse", "1pe", "2pe")
        }
        for s in grid.values()
    }
    s_best = min(brute, key=lambda s: brute[s]["mae"])
    best = search.result()
    assert best.scale == s_best
    assert best.errors == pytest.approx(brute[s_best], rel=1e-9)


def test_approx_ratio_from_training_frames_then_used_on_test_frames():
    # Training frames with per-frame median scales 2, 3 and 10 -> ratio estimate = their median, 3.
    train = DisparityAccumulator(("median",))
    fb = 12.0  # gt disparity = 12 / gt depth
    gt_depth = np.array([[2.0, 4.0, 6.0]])  # disparities 6, 3, 2 (median 3)
    for scale in (10.0, 2.0, 3.0):
        # A constant predicted depth c has inverse 1 / c, so the frame's median scale is 3 / (1 / c) = 3 c.
        train.add(np.full((1, 3), scale / 3.0), gt_depth, fb)
    ratio = train.mean()["disp_ratio_estimate"]
    assert ratio == pytest.approx(3.0)
    # Test frame: predicted depth 1, 2, 4 -> inverse 1, 0.5, 0.25 -> x 3: 3, 1.5, 0.75 vs GT 6, 3, 2 px.
    test = DisparityAccumulator(("approx", "median"), ratio=ratio)
    test.add(np.array([[1.0, 2.0, 4.0]]), np.array([[2.0, 4.0, 6.0]]), fb)
    m = test.mean()
    assert m["disp_approx_scale"] == pytest.approx(3.0)
    assert m["disp_approx_mae"] == pytest.approx((3 + 1.5 + 1.25) / 3)
    assert m["disp_approx_1pe"] == pytest.approx(100.0) and m["disp_approx_2pe"] == pytest.approx(100 / 3)
    assert m["disp_median_scale"] == pytest.approx(6.0)  # median(6, 3, 2) / median(1, 0.5, 0.25)


def test_disparity_pair_and_constant_baseline():
    # fb = 8: GT depth 2, 4 -> disparity 4, 2 (depth 0 invalid); predicted depth 1, 2 -> inverse 1, 0.5.
    pred, gt = disparity_pair(np.array([[1.0, 2.0, 7.0]]), np.array([[2.0, 4.0, 0.0]]), 8.0)
    assert pred.tolist() == [1.0, 0.5] and gt.tolist() == [4.0, 2.0]
    with pytest.raises(EvdepthInputError, match="positive finite depth"):
        disparity_pair(np.array([[0.0, 2.0, 7.0]]), np.array([[2.0, 4.0, 0.0]]), 8.0)
    # The constant baseline predicts the median disparity 3 per frame: errors 1, 1; "best" one constant.
    base = DisparityAccumulator(("median", "best", "approx"), GRID, ratio=2.0, constant=True)
    base.add(np.array([[1.0, 2.0, 7.0]]), np.array([[2.0, 4.0, 0.0]]), 8.0)
    m = base.mean()
    assert m["disp_median_mae"] == 1.0 and m["disp_median_1pe"] == 0.0
    assert not any("approx" in k or k.endswith("scale") or "ratio" in k for k in m)
    assert m["disp_best_mae"] == pytest.approx(1.0)  # 3 is on the grid: |3 - 4|, |3 - 2|


H, W, N_BINS = 40, 48, 12
GT_EDGES = (3, 8, 11)  # sparse GT: only these edges have a depth frame


class ScaledDepthNet(torch.nn.Module):
    """Predicts the GT depth of the edge its bin ends at, divided by 3 (the monocular scale), zero pose."""

    def __init__(self, depth: np.ndarray) -> None:
        super().__init__()
        self.unused = torch.nn.Parameter(torch.zeros(1))
        self.depth = torch.tensor(depth[1:] / 3.0, dtype=torch.float32)
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def forward(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        j = self.calls
        self.calls += 1
        return self.depth[j][None, None].clone(), torch.zeros(1, 6)


def _sparse_file(path, fb: float):
    rng = np.random.default_rng(0)
    count, duration = N_BINS * 60, N_BINS * 0.01
    t = np.sort(rng.uniform(0.0, duration, count))
    ev = Events(t, rng.uniform(8, W - 9, count), rng.uniform(8, H - 9, count), rng.choice([-1, 1], count))
    bins = bin_events(ev.t, 0.01, t_start=0.0, t_end=duration)
    full = np.stack(
        [np.broadcast_to(4.0 + k + 8.0 * np.arange(W)[None] / W, (H, W)) for k in range(N_BINS + 1)]
    )
    depth = np.zeros_like(full, dtype=np.float32)
    depth[list(GT_EDGES)] = full[list(GT_EDGES)]
    K = np.array([[40.0, 0.0, W / 2], [0.0, 40.0, H / 2], [0.0, 0.0, 1.0]])
    attrs = {"focal_baseline": fb, "sequence": "zurich_city_12_a"}
    seq = Sequence(events=ev, bins=bins, K=K, height=H, width=W, depth=depth, attrs=attrs)
    return write_sequence(path, seq), full


def test_evaluation_scores_only_gt_edges_with_the_files_focal_baseline(tmp_path):
    path, full = _sparse_file(tmp_path / "seq.h5", fb=30.0)
    net = ScaledDepthNet(full)
    r = evaluate_sequences(
        net,
        [path],
        "batched",
        EvalSettings(
            window=5, base=2, disparity_scales=("median", "best"), best_grid=ScaleGrid(1.0, 100.0, 2001)
        ),
        progress=False,
    )
    # Edges 1..12 are predicted; 3 have GT; the 9 edges without a GT frame are not frames.
    assert (r.n_frames, r.n_skipped, r.n_disparity_frames) == (3, 9, 3)
    assert r.metrics["mae_30_dense"] == pytest.approx(0.0, abs=1e-5)
    assert r.metrics["scale"] == pytest.approx(3.0, rel=1e-6)
    # Disparity: predicted 3 / d vs GT 30 / d: the one best factor is 10 (on the grid up to its step).
    assert r.metrics["disp_best_scale"] == pytest.approx(10.0, rel=2.5e-3)
    assert r.metrics["disp_median_mae"] == pytest.approx(0.0, abs=1e-4)
    assert r.metrics["disp_ratio_estimate"] == pytest.approx(10.0, rel=1e-6)
    assert r.metrics["disp_best_mae"] < 0.01 * np.mean(30.0 / full[list(GT_EDGES)])
    assert r.baseline["disp_best_mae"] > 0.5 and not r.notes
