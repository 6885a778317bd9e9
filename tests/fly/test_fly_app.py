"""evdepth-fly end to end: a 2-second flight in each mode, its outputs and MLflow runs, replay, bad input."""

import csv
import json

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from mlflow.tracking import MlflowClient

from evdepth.apps import fly as fly_app
from evdepth.components import build_net
from evdepth.data.datamodule import EventDataModule
from evdepth.errors import EvdepthInputError
from evdepth.fly.modes import MODES

TINY = [
    "experiment=fly_smoke",
    "flights=1",
    "duration=2.0",
    "dataset.height=40",
    "dataset.width=48",
    "dataset.sim.texture_size=128",
    "threads=1",
    "dataset.sim.max_time_step=0.02",  # renders bounded by image motion only (fast)
]


def config(tmp_path, *overrides):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        return compose("fly", overrides=[*TINY, f"logger.tracking_uri={uri}", *overrides])


def test_every_mode_flies_and_logs(tmp_path):
    cfg = config(tmp_path)
    results = fly_app.run(cfg, tmp_path / "run")
    assert list(results) == list(MODES)
    for mode, result in results.items():
        assert result.summary.collisions == 0
        assert result.summary.flights == 1
        assert (result.summary.learning_steps > 0) == MODES[mode].learns  # 100 bins: 10 steps of T = 10
        # A depth check every 5 bins in the network modes (20 per flight), none when steering by GT.
        assert len(result.records[0].depth_checks) == (20 if MODES[mode].network else 0)
        assert (result.summary.depth_abs_rel is None) == (not MODES[mode].network)
    document = json.loads((tmp_path / "run" / "result.json").read_text())
    assert document["depth_scale_calibrated"] and document["depth_scale"] > 0
    with open(tmp_path / "run" / "interventions.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["mode"] for r in rows} == set(MODES)
    assert sum(float(r["distance_m"]) for r in rows if r["mode"] == "gt") <= 0.5 * 2.0 + 1e-9
    figures = tmp_path / "run" / "figures"
    assert (figures / "distance_between_interventions.png").stat().st_size > 0
    assert len(list(figures.glob("top_view_*.png"))) == len(MODES)
    client = MlflowClient(cfg.logger.tracking_uri)
    runs = client.search_runs([client.get_experiment_by_name("fly").experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and sorted(r.info.run_name for r in children) == sorted(MODES)
    assert all(r.data.tags["mlflow.parentRunId"] == parents[0].info.run_id for r in children)
    assert "gt/interventions" in parents[0].data.metrics
    artifacts = {a.path for a in client.list_artifacts(parents[0].info.run_id)}
    assert {"interventions.csv", "figures", "table.txt"} <= artifacts

    # The recorded flight replays through the datamodule: 100 bins, GT depth at the edges.
    flight = tmp_path / "run" / "flights" / "pt_ol" / "flight_0000.h5"
    data = EventDataModule(
        files_by_split={"test": [flight]}, slice_len=50, window=10, batch_size=1, num_workers=0
    )
    data.setup("test")
    batches = list(data.test_dataloader())
    assert len(batches) == 2
    assert batches[0].frames.shape == (1, 50, 2, 40, 48)
    assert batches[0].depth.shape == (1, 51, 40, 48) and float(batches[0].depth.min()) > 0


def test_bad_input_is_named(tmp_path):
    with pytest.raises(EvdepthInputError, match="perception.depth_scale"):
        fly_app.run(config(tmp_path, "perception.depth_scale=auto", "logger.enabled=false"), tmp_path / "s")
    with pytest.raises(EvdepthInputError, match="unknown mode 'ol'"):
        fly_app.run(config(tmp_path, "modes=[gt,ol]", "logger.enabled=false"), tmp_path / "a")
    with pytest.raises(EvdepthInputError, match="cannot start"):
        fly_app.run(
            config(tmp_path, "modes=[gt]", "arena.start=[-1,1,0]", "logger.enabled=false"), tmp_path / "b"
        )
    cfg = config(tmp_path, "modes=[pt]", "logger.enabled=false", "allow_random_checkpoint=false")
    net = build_net(cfg.model)
    ckpt = tmp_path / "other_size.ckpt"
    torch.save(
        {
            "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()},
            "evdepth": {"config": {"dataset": {"height": 128, "width": 160}}},
        },
        ckpt,
    )
    with pytest.raises(EvdepthInputError, match=r"other_size.ckpt.*128 x 160"):
        fly_app.run(config(tmp_path, "modes=[pt]", f"ckpt={ckpt}", "logger.enabled=false"), tmp_path / "c")
    with pytest.raises(EvdepthInputError, match="ckpt"):
        fly_app.run(cfg, tmp_path / "d")
    # tfs alone has no checkpoint to calibrate the depth scale with: a number is asked for.
    no_ckpt = config(tmp_path, "modes=[tfs]", "logger.enabled=false", "allow_random_checkpoint=false")
    with pytest.raises(EvdepthInputError, match=r"perception.depth_scale.*a number when no ckpt"):
        fly_app.run(no_ckpt, tmp_path / "e")
    with pytest.raises(EvdepthInputError, match="warmup"):
        fly_app.run(config(tmp_path, "modes=[gt]", "warmup=-1", "logger.enabled=false"), tmp_path / "f")


def test_learning_carries_over_between_flights(tmp_path):
    """With online.carry_over the second flight starts from the weights the first one learned; without,
    from the checkpoint again: the first flights agree, the second ones differ."""
    runs = {}
    for carry in (True, False):
        cfg = config(
            tmp_path,
            "modes=[pt_ol]",
            "flights=2",
            f"online.carry_over={str(carry).lower()}",
            "online.lr=1e-3",  # large enough that one flight's steps change the next flight's commands
            "perception.depth_scale=1.0",
            "record.flights=0",
            "plots.top_views=0",
            "logger.enabled=false",
        )
        runs[carry] = fly_app.run(cfg, tmp_path / f"carry_{carry}")["pt_ol"].records
    assert np.array_equal(runs[True][0].command, runs[False][0].command)
    assert not np.array_equal(runs[True][1].command, runs[False][1].command)


GT_ONLY = ["modes=[gt]", "duration=1.0"]


def test_rerun_into_the_same_folder_is_refused(tmp_path):
    cfg = config(tmp_path, *GT_ONLY, "logger.enabled=false")
    fly_app.run(cfg, tmp_path / "run")
    with pytest.raises(EvdepthInputError, match=r"hydra\.run\.dir.*result\.json"):
        fly_app.run(cfg, tmp_path / "run")


def test_sigterm_marks_parent_and_child_killed(tmp_path, monkeypatch):
    from evdepth.apps.cli import Terminated

    def stopped(self, mode):
        raise Terminated(15)

    monkeypatch.setattr(fly_app.FlightStudy, "fly_mode", stopped)
    cfg = config(tmp_path, *GT_ONLY)
    with pytest.raises(Terminated):
        fly_app.run(cfg, tmp_path / "run")
    client = MlflowClient(cfg.logger.tracking_uri)
    runs = client.search_runs([client.get_experiment_by_name("fly").experiment_id])
    assert len(runs) == 2 and {r.info.status for r in runs} == {"KILLED"}


def test_runs_of_a_dead_process_are_closed_by_the_next_study(tmp_path, capsys):
    """kill -9 leaves a study's runs RUNNING: the next study on this host marks them KILLED (and says so);
    a RUNNING run whose owner lives, and one without owner tags, are left alone."""
    import subprocess
    import sys

    from evdepth.tracking.run_owner import HOST_TAG, PID_TAG, STARTED_TAG, owner_tags

    cfg = config(tmp_path, *GT_ONLY)
    uri = cfg.logger.tracking_uri
    # A study killed with SIGKILL mid-flight: its parent run stays RUNNING.
    script = (
        "import os, signal, sys\n"
        "from evdepth.tracking.training_run import TrainingRun\n"
        "from evdepth.tracking.run_owner import owner_tags\n"
        f"run = TrainingRun.start({uri!r}, 'fly', 'killed', None, owner_tags())\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == -9, done.stderr
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("fly").experiment_id
    [killed] = client.search_runs([experiment])
    assert killed.info.status == "RUNNING" and killed.data.tags[HOST_TAG]
    alive = client.create_run(experiment, run_name="alive", tags=owner_tags()).info.run_id
    recycled = {**owner_tags(), STARTED_TAG: "1"}  # this pid, but another process's start time
    reused = client.create_run(experiment, run_name="recycled", tags=recycled).info.run_id
    foreign = client.create_run(experiment, run_name="no owner").info.run_id
    fly_app.run(cfg, tmp_path / "run")
    status = {r.info.run_id: r.info.status for r in client.search_runs([experiment])}
    assert status[killed.info.run_id] == "KILLED" and status[reused] == "KILLED"
    assert status[alive] == "RUNNING" and status[foreign] == "RUNNING"
    assert "marked KILLED 2 run(s) left RUNNING by dead processes" in capsys.readouterr().out
    assert killed.data.tags[PID_TAG].isdigit()


# One row per bad setting (issue 30): the override, and the words the one-line error must hold. Each is
# refused before any flight.
BAD_SETTINGS = [
    ("arena.start=abc", r"arena\.start.*\[x m, y m, heading deg\]"),
    ("arena.start=[nan,1,0]", r"arena\.start.*x.*finite number.*nan"),
    ("arena.start=[1,2]", r"arena\.start.*\[x m, y m, heading deg\]"),
    ("drone.speed=1e6", r"drone\.speed.*at most pilot\.distance / dataset\.bin_duration = 15 m/s"),
    ("warmup=5", r"warmup.*less than the flight's duration \(1 s\).*5 s"),
    ("dataset.bin_duration=0", r"dataset\.bin_duration.*positive finite number"),
]


@pytest.mark.parametrize(("override", "words"), BAD_SETTINGS, ids=[o for o, _ in BAD_SETTINGS])
def test_bad_settings_are_one_clear_error(tmp_path, override, words):
    cfg = config(tmp_path, *GT_ONLY, "logger.enabled=false", override)
    with pytest.raises(EvdepthInputError, match=words):
        fly_app.run(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "flights").exists()


def test_a_checkpoint_size_is_read_only_where_the_config_recorded_one():
    """A checkpoint trained on a recording whose size came from the file records null dataset sizes."""
    from evdepth.fly.modes import checkpoint_size

    def stored(dataset: dict) -> dict:
        return {"evdepth": {"config": {"dataset": dataset}}}

    assert checkpoint_size(stored({"height": 120, "width": 160})) == (120, 160)
    assert checkpoint_size(stored({"height": None, "width": None})) is None
    assert checkpoint_size({"state_dict": {}}) is None
