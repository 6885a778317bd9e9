"""Scale-out through the CLI: a 2-job Hydra multirun with the joblib launcher (parent + child runs) and
offline DDP over 2 CPU processes (one MLflow run)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient
from train_helpers import TINY_DATASET, TINY_RUN, run_cli

pytestmark = pytest.mark.slow


def _cli_overrides(cache_root, store) -> list[str]:
    return [
        f"cache_root={cache_root}",
        f"logger.tracking_uri={store}",
        *TINY_DATASET,
        *TINY_RUN,
        "evaluate.enabled=false",
        "trainer.max_steps=2",
        "threads=1",
    ]


def test_joblib_multirun_creates_a_parent_run_with_one_child_per_job(cache_root, store, tmp_path):
    sweep_dir = tmp_path / "sweep"
    proc = run_cli(
        [
            "-m",
            *_cli_overrides(cache_root, store),
            "hydra/launcher=local_joblib",
            "loss.geo_weight=0,0.05",
            f"hydra.sweep.dir={sweep_dir}",
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Joblib" in proc.stdout + proc.stderr  # the joblib launcher ran the jobs
    client = MlflowClient(store)
    experiment = client.get_experiment_by_name("evdepth")
    runs = client.search_runs([experiment.experiment_id])
    parents = [r for r in runs if r.data.tags.get("evdepth.role") == "sweep"]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id]
    assert sorted(float(r.data.params["loss.geo_weight"]) for r in children) == [0.0, 0.05]
    assert all(r.info.status == "FINISHED" for r in children)
    # The store and the experiment existed before any job started.
    assert all(parents[0].info.start_time <= r.info.start_time for r in children)
    assert len(list(sweep_dir.glob("*/checkpoints/last.ckpt"))) == 2
    # jobs/ablation_summary.py: one row per child with the swept param, and the per-step loss history.
    summary, history = tmp_path / "summary.csv", tmp_path / "history.csv"
    script = Path(__file__).resolve().parents[2] / "jobs" / "ablation_summary.py"
    done = subprocess.run(
        [sys.executable, str(script), str(sweep_dir), "--out", str(summary), "--history", str(history)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    with open(summary, newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(float(r["loss.geo_weight"]) for r in rows) == [0.0, 0.05]
    assert all(float(r["wall_s"]) > 0 and r["status"] == "FINISHED" for r in rows)
    with open(history, newline="") as f:
        points = list(csv.DictReader(f))
    for child in children:
        logged = sorted(client.get_metric_history(child.info.run_id, "train/loss"), key=lambda m: m.step)
        mine = [p for p in points if p["run_id"] == child.info.run_id]
        assert [float(p["train/loss"]) for p in mine] == [m.value for m in logged]


def test_ddp_over_two_cpu_processes(cache_root, store, tmp_path):
    run_dir = tmp_path / "ddp"
    proc = run_cli(
        [
            *_cli_overrides(cache_root, store),
            "trainer=ddp_cpu",
            "data.batch_size=1",
            f"hydra.run.dir={run_dir}",
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (
        "world_size: 2" in (proc.stdout + proc.stderr).replace("WORLD_SIZE", "world_size")
        or "Initializing distributed: GLOBAL_RANK: 1" in proc.stdout + proc.stderr
    )
    client = MlflowClient(store)
    runs = client.search_runs([client.get_experiment_by_name("evdepth").experiment_id])
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"  # only rank 0 logs
    assert runs[0].data.tags["evdepth.strategy"] == "ddp" and "train/loss" in runs[0].data.metrics
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()
