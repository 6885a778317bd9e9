"""evaluate_sequences on tiny sequence files written with the format writer.

An *oracle* network that returns the GT depth (edge j + 1) and GT pose of bin j checks the alignment of every
figure: depth errors vanish, and its CM loss / RSAT equal those of the GT flow. A constant network must score
exactly the constant-depth baseline. The real DepthPoseNet checks shapes and finiteness end to end.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from evdepth.eval.depth_metrics import depth_metric_keys
from evdepth.eval.disparity_metrics import ScaleGrid
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.model import DepthPoseNet

H, W = 40, 48  # the eval_case of conftest.py


class OracleNet(nn.Module):
    """Returns the GT depth at the end of bin j and the GT pose of bin j on its j-th call since reset().

    ``depth_scale`` scales depth and translation together: the monocular ambiguity, same flow.
    """

    def __init__(self, case, depth_scale: float = 1.0, constant: bool = False) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))
        depth, pose, _, _ = case.gt()
        self.depth = torch.tensor(depth[1:]) * depth_scale
        self.pose = torch.tensor(pose)
        self.pose[:, 3:] *= depth_scale
        self.constant = constant
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def forward(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        j = self.calls
        self.calls += 1
        if self.constant:
            return torch.full((1, 1, H, W), 5.0), torch.zeros(1, 6)
        return self.depth[j][None, None].clone(), self.pose[j][None].clone()


def test_oracle_network_scores_zero_error_and_gt_flow_figures(eval_files, eval_case):
    # Depth (and translation) predicted at 1/3 of the true scale: median scaling must undo it.
    r = evaluate_sequences(
        OracleNet(eval_case, depth_scale=1 / 3),
        eval_files,
        "batched",
        EvalSettings(
            window=5,
            base=2,
            image_every=4,
            max_image_windows=5,
            focal_baseline=20.0,
            disparity_scales=("median", "best"),
            best_grid=ScaleGrid(10.0 / 3, 40.0 / 3, 3),  # holds the one best factor 20 / 3 (fb x depth scale)
        ),
        progress=False,
    )
    # 12 frames per file; edge 7 of file a has no GT (frame of bin 6).
    assert (r.n_frames, r.n_skipped) == (23, 1)
    assert r.n_windows == 4  # two complete windows of 5 bins per file, the last 2 bins are depth-only
    for key in depth_metric_keys():
        expected = 3.0 if key == "scale" else 0.0
        assert r.metrics[key] == pytest.approx(expected, abs=1e-5), key
    for key in ("mae_10_dense", "abs_rel", "rmse", "disp_median_mae", "disp_best_mae"):
        assert r.baseline[key] > 0.1, key
    for key in ("disp_median_mae", "disp_best_mae", "disp_median_1pe", "disp_best_rmse"):
        assert r.metrics[key] == pytest.approx(0.0, abs=1e-4), key
    # The oracle's flow is the GT flow (same depth edge, same pose): identical CM loss and RSAT.
    assert r.metrics["cm_loss"] == pytest.approx(r.reference["cm_loss"], rel=1e-5)
    assert r.metrics["rsat"] == pytest.approx(r.reference["rsat"], rel=1e-5)
    assert r.baseline["rsat"] == 1.0
    assert r.metrics["rsat"] != pytest.approx(1.0, abs=1e-3)
    # Pictures of window 1: the middle of every 4 would be window 2, but that one is partial, so the last
    # complete window of the sequence is shown. The oracle's pictures match
    # the GT ones (depth median-scaled, flow and IWE) up to float rounding: one colour-map level (a few units)
    # except on the odd pixel at a colour-scale threshold; the wrong GT edge or bin would be off everywhere.
    assert {k[: len("seq000_w0001")] for k in r.images} == {"seq000_w0001", "seq001_w0001"}
    for seq in ("seq000", "seq001"):
        for kind in ("depth", "flow", "iwe"):
            pred = r.images[f"{seq}_w0001_{kind}_pred"].astype(int)
            gt = r.images[f"{seq}_w0001_{kind}_gt"].astype(int)
            assert np.mean(np.abs(pred - gt).max(axis=-1) > 4) < 0.01, (seq, kind)


def test_constant_network_equals_constant_baseline(eval_files, eval_case):
    net = OracleNet(eval_case, constant=True)
    r = evaluate_sequences(
        net, eval_files, "batched", EvalSettings(window=5, base=2, max_bins=5), progress=False
    )
    assert r.n_frames == 10 and r.n_windows == 2
    for key, value in r.baseline.items():
        if key not in ("cm_loss", "rsat"):
            assert r.metrics[key] == pytest.approx(value, rel=1e-9), key
    # Zero pose -> zero flow -> the zero-flow baseline exactly.
    assert r.metrics["cm_loss"] == pytest.approx(r.baseline["cm_loss"], rel=1e-6)
    assert r.metrics["rsat"] == pytest.approx(1.0, rel=1e-6)


def test_depth_pose_net_end_to_end_finite_metrics_and_images(eval_files, eval_case):
    torch.manual_seed(0)
    net = DepthPoseNet()
    net.train()
    net(torch.rand(1, 2, H, W))  # mid-TBPTT: a hidden state that carries an autograd graph
    hidden = net.hidden
    assert hidden.requires_grad and not hidden.is_leaf
    settings = EvalSettings(window=5, base=2, max_bins=5, image_every=1)
    r = evaluate_sequences(net, eval_files[1:], "batched", settings, progress=False)
    assert net.hidden is hidden and net.training  # the caller's network is untouched
    assert r.n_frames == 5 and r.n_windows == 1
    assert set(depth_metric_keys()) | {"cm_loss", "rsat"} == set(r.metrics)
    assert all(np.isfinite(v) for v in [*r.metrics.values(), *r.baseline.values(), *r.reference.values()])
    kinds = ["events", "iwe_pred", "iwe_gt", "depth_pred", "depth_gt", "flow_pred", "flow_gt"]
    assert sorted(r.images) == sorted(f"seq000_w0000_{k}" for k in [*kinds, "summary"])
    for k in kinds:
        img = r.images[f"seq000_w0000_{k}"]
        assert img.shape == (H, W, 3) and img.dtype == np.uint8
    summary = r.images["seq000_w0000_summary"]  # the titled strip with its keys (tests/core/test_panels.py)
    assert summary.dtype == np.uint8 and summary.shape[0] > H and summary.shape[1] > len(kinds) * W


def test_bad_arguments(eval_files, eval_case, tmp_path):
    from evdepth.errors import EvdepthInputError

    settings = EvalSettings(window=5, base=2)
    with pytest.raises(EvdepthInputError, match="no such file"):
        evaluate_sequences(
            OracleNet(eval_case), [tmp_path / "missing.h5"], "batched", settings, progress=False
        )
    with pytest.raises(EvdepthInputError, match="window"):
        EvalSettings(window=0, base=2)
    with pytest.raises(EvdepthInputError, match="approx_ratio"):
        approx = EvalSettings(window=5, base=2, focal_baseline=10.0, disparity_scales=("approx",))
        evaluate_sequences(OracleNet(eval_case), eval_files, "batched", approx, progress=False)
    with pytest.raises(EvdepthInputError, match="files"):
        evaluate_sequences(OracleNet(eval_case), [], "batched", settings, progress=False)


def _with_focal_baseline(path, value: object) -> None:
    """Rewrite the provenance ``focal_baseline`` of the sequence file ``path`` ("absent": remove it)."""
    import h5py

    from evdepth.data.format import SequenceFile

    with SequenceFile(path) as sf:
        attrs = dict(sf.attrs)
    attrs.pop("focal_baseline", None)
    if value != "absent":
        attrs["focal_baseline"] = value
    with h5py.File(path, "r+") as f:
        f.attrs["provenance"] = json.dumps(attrs, sort_keys=True)


def _evaluate_oracle(eval_case, path):
    return evaluate_sequences(
        OracleNet(eval_case),
        [path],
        "batched",
        EvalSettings(window=5, base=2, max_bins=5, disparity_scales=("median",)),
        progress=False,
    )


@pytest.mark.parametrize("value", [None, "absent"])
def test_monocular_file_is_scored_without_disparity(tmp_path, eval_case, value):
    """A converter writes ``focal_baseline: null`` for a monocular recording (MVSEC's left camera, UZH-FPV,
    AEDAT4): depth is scored and no disparity figure is, exactly as for a file without the attribute."""
    path = eval_case.write(tmp_path / "mono.h5", 3)
    _with_focal_baseline(path, value)
    r = _evaluate_oracle(eval_case, path)
    assert r.n_frames == 5 and r.n_disparity_frames == 0
    assert r.metrics["mae_10_events"] == pytest.approx(0.0, abs=1e-6)
    assert not any(k.startswith("disp_") for k in r.metrics)


@pytest.mark.parametrize("value", [0.0, -3.0, "12"])
def test_bad_provenance_focal_baseline_names_the_file(tmp_path, eval_case, value):
    from evdepth.errors import EvdepthInputError

    path = eval_case.write(tmp_path / "bad.h5", 4)
    _with_focal_baseline(path, value)
    with pytest.raises(EvdepthInputError, match=r"bad\.h5.*provenance/focal_baseline"):
        _evaluate_oracle(eval_case, path)
