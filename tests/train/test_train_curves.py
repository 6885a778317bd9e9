"""The held-out learning curve (evdepth.train.curves) on held-out files without GT depth (UZH-FPV)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch

from evdepth.backends import get_backend
from evdepth.data.format import write_sequence
from evdepth.eval.protocol import EvalSettings
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events
from evdepth.model import DepthPoseNet
from evdepth.train.curves import OfflineCurve, plot_curves, write_curve_csv


def _events_only_sequence(path, height: int = 40, width: int = 48, n_bins: int = 4, per_bin: int = 200):
    rng = np.random.default_rng(0)
    duration = n_bins * 0.01
    t = np.sort(rng.uniform(0.0, duration, n_bins * per_bin))
    events = Events(
        t, rng.uniform(4, width - 5, t.size), rng.uniform(4, height - 5, t.size), rng.choice([-1, 1], t.size)
    )
    K = np.array([[40.0, 0.0, width / 2], [0.0, 40.0, height / 2], [0.0, 0.0, 1.0]])
    bins = bin_events(t, 0.01, t_start=0.0, t_end=duration)
    return write_sequence(path, Sequence(events=events, bins=bins, K=K, height=height, width=width))


def test_a_curve_point_on_files_without_depth_has_the_motion_figures_and_nan_depth(tmp_path):
    path = _events_only_sequence(tmp_path / "flight.h5")
    torch.manual_seed(0)
    module = SimpleNamespace(
        net=DepthPoseNet(),
        backend=get_backend("batched"),
        device=torch.device("cpu"),
    )
    curve = OfflineCurve([path], every=1, settings=EvalSettings(window=2, base=1))
    curve.on_train_start(SimpleNamespace(global_step=0), module)  # raised KeyError 'abs_rel' before
    [point] = curve.points
    assert point.step == 0 and math.isfinite(point.rsat) and math.isfinite(point.cm_loss)
    assert (
        math.isnan(point.abs_rel) and math.isnan(point.baseline_abs_rel) and math.isnan(point.abs_rel_ratio)
    )
    assert math.isnan(point.mae)
    assert "nan" in write_curve_csv(curve.points, tmp_path / "curve.csv").read_text()
    assert plot_curves({"offline": curve.points}, tmp_path / "curve.png").stat().st_size > 0
