"""The mode ``straight``: one constant depth, so the controller commands nothing and the drone flies
straight until the pilot turns it (the arena's reference without depth)."""

import json

import numpy as np
from hydra import compose, initialize_config_module

from evdepth.apps import fly as fly_app
from evdepth.fly.arena import ArenaConfig, build_arena
from evdepth.fly.controller import ControllerConfig
from evdepth.fly.dynamics import DroneConfig
from evdepth.fly.pilot import PilotConfig
from evdepth.fly.simulator import FlightSetup, PhaseTimes, fly


def test_a_constant_depth_flies_straight_into_the_wall_without_a_camera(empty_arena_sim):
    # From (2, 2) heading 0 deg: 4 m to the x = 6 wall; 10 s at 0.5 m/s would fly 5 m.
    arena = build_arena(empty_arena_sim, ArenaConfig(start=(2.0, 2.0, 0.0)), height=16, width=20, seed=0)
    setup = FlightSetup(empty_arena_sim, ControllerConfig(), DroneConfig(), PilotConfig(), 0.02, 500)
    times = PhaseTimes()
    record = fly(
        arena, setup, None, mode="straight", seed=0, keep_data=False, times=times, constant_depth=True
    )
    assert np.all(np.abs(record.command) < 1e-12)
    first = record.interventions[0]
    autonomous = record.t_edges[:-1] < first.t_end
    assert np.ptp(record.heading[:-1][autonomous]) == 0.0  # straight up to the intervention
    assert first.cause == "wall" and 6.0 - first.xy[0] < 1.0
    assert times.render == times.esim == times.gt_depth == 0.0  # nothing rendered


def test_the_app_flies_straight_next_to_gt_with_its_ratio(tmp_path):
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose(
            "fly",
            overrides=[
                "experiment=fly_smoke",
                "modes=[gt,straight]",
                "flights=2",
                "duration=6",
                "dataset.height=40",
                "dataset.width=48",
                "dataset.sim.texture_size=128",
                "logger.enabled=false",
                "record.flights=0",
            ],
        )
    results = fly_app.run(cfg, tmp_path / "run")
    assert set(results) == {"gt", "straight"}
    assert all(np.all(np.abs(r.command) < 1e-12) for r in results["straight"].records)
    assert not all(np.all(np.abs(r.command) < 1e-12) for r in results["gt"].records)
    document = json.loads((tmp_path / "run" / "result.json").read_text())
    assert "gt/straight" in document["ratios"] and "straight" in document["modes"]
    # The table's columns line up under the longest label ("straight").
    header, *rows = document["table"].splitlines()[:3]
    start = header.index("flights")
    assert [r[start : start + 7].strip() for r in rows] == ["2", "2"]
    assert [r.split()[0] for r in rows] == ["GT", "straight"]
