"""Checkpoints of online learning scored on the held-out test flight (Figures 5 right, 7): a tiny run."""

import csv
import json

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps import fly as fly_app
from evdepth.components import build_net
from evdepth.data.format import SequenceFile
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.fly.controller import yaw_rate_command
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
        # Its steering, recomputed from the re-scored depth with the controller and numpy: the same.
        depths = {}
        evaluate_sequences(
            net,
            [test_file],
            "batched",
            settings,
            on_depth=lambda _k, e, d, kept=depths: kept.update({e: d}),
            progress=False,
        )
        with SequenceFile(test_file) as sf:
            gt_depth = sf.read_gt(0, sf.n_bins, ("depth",))["depth"]
        edges = range(10, 31)  # past the first window
        net_cmd = np.array([yaw_rate_command(2.0 * depths[e], cfg.controller) for e in edges])
        gt_cmd = np.array([yaw_rate_command(gt_depth[e], cfg.controller) for e in edges])
        assert last.steering.bins == 21
        assert last.steering.correlation == pytest.approx(np.corrcoef(net_cmd, gt_cmd)[0, 1], abs=1e-6)
        assert last.steering.mae == pytest.approx(np.mean(np.abs(net_cmd - gt_cmd)), abs=1e-6)
        assert last.steering.constant_mae == pytest.approx(np.mean(np.abs(gt_cmd)), abs=1e-9)
        turning = np.abs(gt_cmd) >= cfg.heldout.steering_min_rate
        same = np.mean(np.sign(net_cmd[turning]) == np.sign(gt_cmd[turning]))
        assert last.steering.sign_agreement == pytest.approx(same)
        with open(run_dir / f"heldout_steering_{mode}.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert [int(r["step"]) for r in rows] == [0, 2, 4]
        assert float(rows[-1]["correlation"]) == pytest.approx(last.steering.correlation)
        # Learning changed the weights between step 0 and step 4.
        first = torch.load(scored[0].point.checkpoint, weights_only=True)
        assert any(not torch.equal(first[k], v) for k, v in net.state_dict().items())
        with open(run_dir / f"heldout_{mode}.csv", newline="") as f:
            assert [int(r["step"]) for r in csv.DictReader(f)] == [0, 2, 4]
    document = json.loads((run_dir / "result.json").read_text())
    assert [p["step"] for p in document["heldout"]["tfs"]] == [0, 2, 4]
    assert set(document["heldout"]["tfs"][-1]["steering"]) == {
        "bins",
        "correlation",
        "sign_agreement",
        "mae",
        "constant_mae",
    }
    for name in ("heldout_curves.png", "heldout_disparity.png", "heldout_steering.png"):
        assert (run_dir / "figures" / name).stat().st_size > 0
