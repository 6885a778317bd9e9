"""Checkpoints of online learning scored on the held-out test flight (Figures 5 right, 7): a tiny run."""

import csv
import json

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps import fly as fly_app
from evdepth.components import build_net
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.fly.heldout import figure_edges

TINY = [
    "experiment=fly_smoke",
    "modes=[pt_ol,tfs]",
    "flights=1",
    "duration=1.2",  # 60 bins: 6 learning steps of T = 10 per mode
    "dataset.height=40",
    "dataset.width=48",
    "dataset.sim.texture_size=128",
    "threads=1",
    "logger.enabled=false",
    "perception.depth_scale=2.0",
    "heldout.duration=0.6",  # 30 bins
    "heldout.every=2",
    "heldout.max_step=4",
    "heldout.figure_bins=2",
    "dataset.min_events_per_bin=40",  # the flight's empty-bin threshold, unlike evaluate_sequences' default
]


def test_checkpoints_are_scored_on_the_test_flight(tmp_path):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("fly", overrides=TINY)
    run_dir = tmp_path / "run"
    results = fly_app.run(cfg, run_dir)
    test_file = run_dir / "flights" / "test" / "flight_2000.h5"
    assert test_file.is_file()
    for mode in ("pt_ol", "tfs"):
        scored = results[mode].heldout
        assert [c.point.step for c in scored] == [0, 2, 4]
        for c in scored:
            assert np.isfinite(c.point.mae) and c.point.mae > 0 and np.isfinite(c.point.rsat)
            assert sorted(c.depth) == figure_edges(30, 10, 2) == [10, 30]
        # The checkpoint file holds the network that was scored: re-scored independently, the same MAE.
        last = scored[-1]
        net = build_net(cfg.model)
        net.load_state_dict(torch.load(last.point.checkpoint, weights_only=True))
        settings = EvalSettings(window=10, base=cfg.loss.base, min_events=cfg.dataset.min_events_per_bin)
        again = evaluate_sequences(net, [test_file], "batched", settings, progress=False)
        assert again.metrics["mae_10_dense"] == pytest.approx(last.point.mae, rel=1e-5)
        assert again.metrics["rsat"] == pytest.approx(last.point.rsat, rel=1e-5)
        # Scored at the flight's threshold: evaluate_sequences' default of 10 gives another RSAT.
        default = evaluate_sequences(net, [test_file], "batched", EvalSettings(window=10, base=cfg.loss.base))
        assert default.metrics["rsat"] != pytest.approx(last.point.rsat, rel=1e-5)
        # Learning changed the weights between step 0 and step 4.
        first = torch.load(scored[0].point.checkpoint, weights_only=True)
        assert any(not torch.equal(first[k], v) for k, v in net.state_dict().items())
        with open(run_dir / f"heldout_{mode}.csv", newline="") as f:
            assert [int(r["step"]) for r in csv.DictReader(f)] == [0, 2, 4]
    document = json.loads((run_dir / "result.json").read_text())
    assert [p["step"] for p in document["heldout"]["tfs"]] == [0, 2, 4]
    for name in ("heldout_curves.png", "heldout_disparity.png"):
        assert (run_dir / "figures" / name).stat().st_size > 0
