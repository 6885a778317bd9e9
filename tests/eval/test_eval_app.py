"""The ``evdepth-eval`` app: config composition, checkpoints, data sources, MLflow round trip, bad input."""

from __future__ import annotations

import builtins
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps.eval import run
from evdepth.errors import EvdepthInputError
from evdepth.eval.result_report import format_table
from evdepth.model import DepthPoseNet

# Plain-PyTorch backend (no compiler needed), one sequence, a 5-bin window of its first 5 bins, its pictures.
FAST = [
    "backend=batched",
    "device=cpu",
    "progress=false",
    "loss.window=5",
    "loss.base=2",
    "max_bins=5",
    "images.every=1",
    "images.max_windows=1",
    "images.scale=1",
    "max_sequences=1",
]


def _cfg(overrides: list[str]):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name="eval", overrides=overrides)


def _run(overrides: list[str], run_dir: Path):
    """evdepth-eval in this process, with ``overrides`` as its command line."""
    return run(_cfg(overrides), run_dir, overrides)


def _lightning_checkpoint(net: torch.nn.Module, path: Path, step: int = 42) -> Path:
    state = {f"net.{k}": v for k, v in net.state_dict().items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": state, "global_step": step, "epoch": 0}, path)
    return path


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, eval_files):
    folder = tmp_path_factory.mktemp("held_out")
    for f in eval_files:
        shutil.copy(f, folder / Path(f).name)
    return folder


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.manual_seed(0)
    return _lightning_checkpoint(DepthPoseNet(), tmp_path_factory.mktemp("ckpt") / "last.ckpt")


@pytest.mark.slow  # a fresh interpreter importing torch and hydra
def test_help_works():
    exe = Path(sys.executable).with_name("evdepth-eval")
    fallback = [sys.executable, "-c", "from evdepth.apps.eval import main; main()"]
    command = [str(exe)] if exe.is_file() else fallback
    out = subprocess.run([*command, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ckpt" in out.stdout and "run_id" in out.stdout


def test_evaluates_checkpoint_on_data_path(tmp_path, data_dir, ckpt):
    result, doc = _run([f"ckpt={ckpt}", f"data_path={data_dir}", *FAST], tmp_path)
    written = json.loads((tmp_path / "eval.json").read_text())
    assert written["metrics"] == pytest.approx(result.metrics) and written["global_step"] == 42
    assert written["run_id"] is None and written["sequences"] == [str(data_dir / "a.h5")]
    assert result.n_frames == 5 and result.n_windows == 1
    both = set(written["metrics"]) & set(written["baseline"])
    assert {"mae_10_events", "abs_rel", "rsat", "cm_loss"} <= both
    pngs = sorted(p.name for p in (tmp_path / "images").iterdir())
    assert pngs == sorted(f"{k}.png" for k in result.images) and "seq000_w0000_summary.png" in pngs
    table = format_table(result)
    assert "mae_10_events" in table and "baseline" in table and "GT flow" in table


def test_bad_input_errors(tmp_path, data_dir, ckpt):
    small = _lightning_checkpoint(DepthPoseNet(hidden_channels=32), tmp_path / "small.ckpt")
    with pytest.raises(EvdepthInputError, match=r"memory\..*\(192, 64, 3, 3\).*\(96, 64, 3, 3\)"):
        _run([f"ckpt={small}", f"data_path={data_dir}", *FAST], tmp_path)
    with pytest.raises(EvdepthInputError, match="does not exist"):
        _run([f"ckpt={tmp_path / 'nope.ckpt'}", f"data_path={data_dir}", *FAST], tmp_path)
    with pytest.raises(EvdepthInputError, match="data_path.*does not exist"):
        _run([f"ckpt={ckpt}", f"data_path={tmp_path / 'no_data'}", *FAST], tmp_path)
    (tmp_path / "empty").mkdir()
    with pytest.raises(EvdepthInputError, match="no sequence file"):
        _run([f"ckpt={ckpt}", f"data_path={tmp_path / 'empty'}", *FAST], tmp_path)
    with pytest.raises(EvdepthInputError, match="exactly one of ckpt"):
        _run([f"data_path={data_dir}", *FAST], tmp_path)


@pytest.mark.slow
def test_mlflow_run_round_trip(tmp_path, data_dir, ckpt, monkeypatch):
    from mlflow.tracking import MlflowClient

    from evdepth.tracking.run_record import RunRecord, write_run_record

    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    (tmp_path / "mlruns").mkdir()
    client = MlflowClient(uri)
    artifacts_root = (tmp_path / "mlruns" / "artifacts").as_uri()
    exp = client.create_experiment("eval-test", artifact_location=artifacts_root)
    run_id = client.create_run(exp).info.run_id
    client.log_artifact(run_id, str(ckpt), "checkpoints")
    client.set_terminated(run_id)

    result, doc = _run([f"run_id={run_id}", f"data_path={data_dir}", *FAST], tmp_path / "by_id")
    assert doc["run_id"] == run_id and Path(doc["checkpoint"]).name == "last.ckpt"
    logged = client.get_run(run_id).data.metrics
    assert logged["eval/abs_rel"] == pytest.approx(result.metrics["abs_rel"])
    assert logged["eval/baseline/abs_rel"] == pytest.approx(result.baseline["abs_rel"])
    assert logged["eval/gt_flow/rsat"] == pytest.approx(result.reference["rsat"])
    history = client.get_metric_history(run_id, "eval/rsat")
    assert [m.step for m in history] == [42]  # the checkpoint's global step
    artifacts = {a.path for a in client.list_artifacts(run_id, "eval")}
    assert {"eval/eval.json", "eval/images"} <= artifacts

    # A checkpoint file whose folder names its run (run.json of evdepth-train) is logged back too.
    run_dir = tmp_path / "train_run" / "checkpoints"
    local = _lightning_checkpoint(DepthPoseNet(), run_dir / "step_000007.ckpt", step=7)
    write_run_record(run_dir, RunRecord(tracking_uri=uri, experiment_id=exp, run_id=run_id))
    _run([f"ckpt='{local}'", f"data_path={data_dir}", *FAST], tmp_path / "by_file")
    assert [m.step for m in client.get_metric_history(run_id, "eval/rsat")] == [42, 7]

    with pytest.raises(EvdepthInputError, match="run_id.*'0123456789abcdef'"):
        _run(["run_id=0123456789abcdef", f"data_path={data_dir}", *FAST], tmp_path / "unknown")


@pytest.mark.slow
def test_default_synthetic_test_split(tmp_path, ckpt):
    overrides = [
        f"ckpt={ckpt}",
        f"cache_root={tmp_path / 'cache'}",
        "num_workers=0",
        "dataset=synthetic",  # the checkpoint records no config: the data is named
        "dataset.height=40",
        "dataset.width=48",
        "dataset.sequence_duration=0.1",
        "dataset.splits.train=0",
        "dataset.splits.val=0",
        "dataset.splits.test=1",
        *FAST,
    ]
    result, doc = _run(overrides, tmp_path / "run")
    assert "(test)" in doc["data"] and len(doc["sequences"]) == 1
    assert result.n_frames == 5 and all(v == v for v in result.metrics.values())


class Payload:
    """Unpickling this runs code: it creates ``marker`` (``os.system`` in a real attack)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (builtins.exec, (f"open({str(self.marker)!r}, 'w').close()",))


def test_a_checkpoint_that_runs_code_is_refused_by_file_and_by_run_id(tmp_path, data_dir, ckpt, monkeypatch):
    from mlflow.tracking import MlflowClient

    marker = tmp_path / "pwned"
    evil = tmp_path / "evil" / "last.ckpt"
    evil.parent.mkdir()
    torch.save(torch.load(ckpt, weights_only=True) | {"payload": Payload(marker)}, evil)
    with pytest.raises(EvdepthInputError, match=r"last.ckpt.*builtins.exec.*refused, nothing of it was run"):
        _run([f"ckpt={evil}", f"data_path={data_dir}", *FAST], tmp_path / "by_file")
    # The same file as a run's artifact on a (shared) tracking store.
    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    (tmp_path / "mlruns").mkdir()
    client = MlflowClient(uri)
    exp = client.create_experiment(
        "eval-test", artifact_location=(tmp_path / "mlruns" / "artifacts").as_uri()
    )
    run_id = client.create_run(exp).info.run_id
    client.log_artifact(run_id, str(evil), "checkpoints")
    with pytest.raises(EvdepthInputError, match=r"builtins.exec.*refused"):
        _run([f"run_id={run_id}", f"data_path={data_dir}", *FAST], tmp_path / "by_id")
    assert not marker.exists()
    assert client.get_run(run_id).data.metrics == {}  # nothing was evaluated or logged back
