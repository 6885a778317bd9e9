"""``evdepth-bench`` end to end on a tiny config, into a temporary MLflow store."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from mlflow.tracking import MlflowClient

from evdepth.apps.bench import run
from evdepth.bench.phases import PHASES
from evdepth.bench.records import read_csv

TINY = [
    "bench.backend=[batched]",
    "bench.events_per_bin=[2,5]",
    "bench.device=[cpu]",
    "bench.num_bins=2",
    "bench.height=16",
    "bench.width=16",
    "bench.threads=1",
    "bench.isolate_cpu=false",
    "bench.timing.warmup=0",
    "bench.timing.repeats=1",
    "bench.timing.min_repeats=1",
    "bench.pipeline.enabled=false",
]


@pytest.mark.slow
def test_app_writes_csv_and_figure_and_logs_them_to_mlflow(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path}/store/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="bench", overrides=TINY)
    result, written = run(cfg, tmp_path / "run")
    names = {p.name for p in written}
    assert {"speed_study.csv", "speed_study.png"} <= names
    rows = read_csv(tmp_path / "run" / "speed_study.csv")
    assert len(rows) == 2 * len(PHASES) == len(result.rows)
    assert {r.memory_method for r in rows} <= {"cpu_vmhwm_reset", "cpu_rss_polling", "none"}
    assert "cases_not_measured.txt" not in names

    client = MlflowClient(uri)
    (experiment,) = [e for e in client.search_experiments() if e.name == "speed_study"]
    (mlrun,) = client.search_runs([experiment.experiment_id])
    artifacts = {a.path for a in client.list_artifacts(mlrun.info.run_id)}
    assert {"speed_study.csv", "speed_study.png"} <= artifacts
    assert mlrun.data.params["bench.events_per_bin"] == "[2, 5]"
    assert mlrun.data.tags["backend"] == "batched" and mlrun.data.tags["device"] == "cpu"
    # The merged view: no new measurement, the CSV of this run as extra input.
    merged = compose_merge(tmp_path)
    result2, _ = run(merged, tmp_path / "merged")
    assert len(result2.rows) == len(rows)


def compose_merge(tmp_path: Path):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(
            config_name="bench",
            overrides=[
                "bench.backend=[]",
                "bench.pipeline.enabled=false",
                "mlflow.enabled=false",
                f"extra_csv=[{tmp_path / 'run' / 'speed_study.csv'}]",
            ],
        )


def _tiny_cfg(*overrides: str, hydra_node: bool = False):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name="bench", overrides=[*TINY, *overrides], return_hydra_config=hydra_node)


@pytest.mark.slow
def test_a_sweep_of_backends_is_compared_in_the_sweep_folder(tmp_path, monkeypatch):
    import torch

    from evdepth.apps.bench import compare_sweep
    from evdepth.bench.summary import kernel_ratios

    uri = f"sqlite:///{tmp_path}/store/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    sweep = tmp_path / "sweep"
    # What `evdepth-bench -m bench.backend=batched,kernel` runs: one job per backend, each in its folder.
    for job, backend in enumerate(("batched", "kernel")):
        run(_tiny_cfg(f"bench.backend=[{backend}]", "bench.device=[cpu,cuda]"), sweep / str(job))
    # The callback's config, as Hydra hands it over at the end of a sweep: with the hydra node.
    written = compare_sweep(_tiny_cfg("bench.device=[cpu,cuda]", hydra_node=True), sweep)
    assert {p.name for p in written} >= {"speed_study.csv", "speed_study.png", "ratios.txt"}
    merged = read_csv(sweep / "speed_study.csv")
    assert {r.backend for r in merged} == {"batched", "kernel"}
    ratios = kernel_ratios(merged, phases=("warp+splat", "backward", "total"))
    assert {(r.other, r.events_per_bin) for r in ratios} == {("batched", 2), ("batched", 5)}
    assert "batched" in (sweep / "ratios.txt").read_text()
    client = MlflowClient(uri)
    (experiment,) = [e for e in client.search_experiments() if e.name == "speed_study"]
    names = sorted(r.info.run_name for r in client.search_runs([experiment.experiment_id]))
    devices = "cpu+cuda" if torch.cuda.is_available() else "cpu"  # a skipped CUDA is not in the names
    assert names == sorted([f"batched {devices}", f"kernel {devices}", "comparison of 2 jobs"])
    # Two jobs that measured the same cases (a sweep of something else, e.g. bench.threads): nothing merged.
    again = tmp_path / "same"
    for job in range(2):
        (again / str(job)).mkdir(parents=True)
        shutil.copy(sweep / "0" / "speed_study.csv", again / str(job) / "speed_study.csv")
    assert compare_sweep(_tiny_cfg("mlflow.enabled=false"), again) == []
    assert not (again / "speed_study.csv").exists()
