"""The depth-observability gate (jobs/depth_observability.py) on a small street case.

With the GT pose, the GT depth must explain the events better than the same pose with every depth map
replaced by its median: otherwise the CM loss carries no depth signal for the network to learn from.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from evdepth.backends import get_backend
from evdepth.events.batch import collate_events
from evdepth.sim.config import SimConfig
from evdepth.sim.world import simulate_sequence

JOB = Path(__file__).resolve().parents[2] / "jobs" / "depth_observability.py"
T = 10


def load_job():
    spec = importlib.util.spec_from_file_location("depth_observability", JOB)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def window():
    """One window of T bins of the street world at 48 x 64: (events, GT flows)."""
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        sim = compose(config_name="dataset/synthetic_street").dataset.sim
    cfg = SimConfig.from_mapping(OmegaConf.to_container(sim))
    seq = simulate_sequence(cfg, height=48, width=64, duration=0.2, bin_duration=0.02, bin_cap=None, seed=2)
    assert seq.n_bins == T
    bins = [seq.events[seq.bins.offsets[i] : seq.bins.offsets[i + 1]] for i in range(T)]
    events = collate_events([bins], dtype=torch.float64)
    flows = load_job().window_flows(seq.depth, seq.rel_pose, seq.K, seq.flow)
    return events, flows


def test_true_depth_scores_a_lower_cm_loss_than_constant_depth(window):
    events, flows = window
    job = load_job()
    assert len(events) > 1000
    losses = job.window_losses(events, flows, get_backend("batched"), base=5)
    assert losses["gt_depth_pose"] < losses["constant_depth"] < losses["zero"]
    assert losses["gt_depth_pose"] == pytest.approx(losses["gt_flow"], rel=0.02)
    assert job.depth_share(losses) > 0.1
    assert job.translational_share(flows) > 0.9  # driving ahead: the flow is mostly translation


def test_summary_has_one_row_per_dataset_and_base():
    job = load_job()
    rows = [
        {
            "dataset": d,
            "base": b,
            "zero": 1.0,
            "rotation_only": 0.9,
            "constant_depth": c,
            "gt_depth_pose": 0.5,
            "gt_flow": 0.5,
            "trans_share": 0.8,
            "abs_rel": 0.3,
        }
        for d in ("a", "b")
        for b in (5, 10)
        for c in (0.6, 0.8)
    ]
    summary = job.summarise(rows)
    assert [(s["dataset"], s["base"]) for s in summary] == [("a", 5), ("a", 10), ("b", 5), ("b", 10)]
    assert all(s["windows"] == 2 for s in summary)
    np.testing.assert_allclose([s["depth_share"] for s in summary], 0.4)  # (0.7 - 0.5) / (1 - 0.5)
