"""``evdepth-eval`` on the checkpoint of an ``experiment=smoke`` training run: by default it evaluates what
the run's own held-out evaluation evaluated, the way it did (dataset, window, base, bins, model, backend from
the run's recorded config), reproduces its figures and logs them back into the run; the command line wins.

One smoke run (shrunk: 2 + 1 sequences, 2 learning steps; about 30 s on 2 CPU cores) serves the module. It
trains with ``loss.base=3`` and ``evaluate.max_bins=20``, both unlike evdepth-eval's own defaults (5,
all bins), so a figure only matches when the run's settings were taken.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from mlflow.tracking import MlflowClient

from evdepth.apps.eval import run
from evdepth.errors import EvdepthInputError
from evdepth.train.runner import train

SMOKE = [
    "experiment=smoke",
    "dataset.name=eval_of_training_run",
    "dataset.splits={train: 2, val: 0, test: 1}",
    "data.generate_workers=0",
    "trainer.max_steps=2",
    "evaluate.max_bins=20",
    "loss.base=3",
    "threads=2",
]
QUIET = ["progress=false", "images.every=null"]
# A config as composed: the plain-PyTorch backend (no compiler), 20 bins.
FAST = ["backend=batched", "max_bins=20", *QUIET]


def _compose(config: str, overrides: list[str]):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name=config, overrides=overrides)


def _evaluate(overrides: list[str], run_dir: Path):
    """evdepth-eval in this process, with ``overrides`` as its command line."""
    return run(_compose("eval", overrides), run_dir, overrides)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """(run folder, cache root, MLflow store, training result) of one smoke run."""
    root = tmp_path_factory.mktemp("smoke")
    cache, store = root / "cache", f"sqlite:///{root / 'mlflow.db'}"
    cfg = _compose("train", [*SMOKE, f"cache_root={cache}", f"logger.tracking_uri={store}"])
    result = train(cfg, root / "run")
    return root / "run", cache, store, result


@pytest.mark.slow  # a fresh evdepth-eval process (imports) on the smoke run's checkpoint
def test_eval_of_the_checkpoint_reproduces_the_runs_held_out_metrics(smoke, tmp_path):
    run_dir, cache, store, trained = smoke
    ckpt = trained.stages[0].checkpoint
    datasets = sorted(cache.iterdir())
    exe = Path(sys.executable).with_name("evdepth-eval")
    command = (
        [str(exe)] if exe.is_file() else [sys.executable, "-c", "from evdepth.apps.eval import main; main()"]
    )
    args = [f"ckpt={ckpt}", f"cache_root={cache}", "progress=false", f"hydra.run.dir={tmp_path / 'eval'}"]
    proc = subprocess.run([*command, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (
        "from the training run (checkpoint): dataset=eval_of_training_run 64x80, split=test, "
        "max_sequences=null, max_bins=20, model=DepthPoseNet, backend=batched, "
        "loss=window 10, base 3, iterative motion"
    ) in proc.stdout
    assert sorted(cache.iterdir()) == datasets  # the run's cached held-out split: nothing generated

    own = json.loads((run_dir / "eval.json").read_text())  # the training run's held-out evaluation
    evaluated = json.loads((tmp_path / "eval" / "eval.json").read_text())
    assert evaluated["sequences"] == own["files"] and evaluated["n_frames"] == own["n_frames"] == 20
    for figures, key in (
        ("metrics", "metrics"),
        ("baseline", "baseline"),
        ("reference_gt_flow", "reference"),
    ):
        assert set(own[key]) <= set(evaluated[figures])
        assert {k: evaluated[figures][k] for k in own[key]} == pytest.approx(own[key], rel=1e-6, abs=1e-9)
    # Logged back into the training run, next to the run's own test/* figures.
    logged = MlflowClient(store).get_run(trained.run_id).data.metrics
    for key in ("abs_rel", "mae_30_dense", "cm_loss", "rsat"):
        assert logged[f"eval/{key}"] == pytest.approx(logged[f"test/{key}"], rel=1e-6)


def test_command_line_settings_win_over_the_runs(smoke, tmp_path):
    _, cache, _, trained = smoke
    ckpt = trained.stages[0].checkpoint
    base = [f"ckpt={ckpt}", f"cache_root={cache}", "log_to_run=false", *QUIET]
    # A whole value, and a key of the run's loss section.
    _, doc = _evaluate([*base, "max_bins=10", "loss.base=2"], tmp_path / "a")
    assert doc["config"]["max_bins"] == 10 and doc["config"]["loss"]["base"] == 2 and doc["n_frames"] == 10
    assert (
        doc["config"]["loss"]["window"] == 10 and doc["config"]["dataset"]["name"] == "eval_of_training_run"
    )
    assert {"max_bins", "loss.base"} <= set(doc["set_on_command_line"])
    assert "max_bins" not in doc["from_run"] and doc["from_run"]["backend"] == "batched"
    # A key inside a run section changes that key of the run's section; data_path names the data.
    held_out = doc["sequences"][0]
    _, doc = _evaluate(
        [*base, f"data_path={held_out}", "dataset.min_events_per_bin=5", "loss.motion=linear"],
        tmp_path / "b",
    )
    dataset = doc["config"]["dataset"]
    assert dataset["name"] == "eval_of_training_run" and dataset["min_events_per_bin"] == 5
    assert doc["config"]["backend"] == {"_target_": "evdepth.backends.get_backend", "name": "batched"}
    assert (
        doc["config"]["loss"]["motion"] == "linear" and doc["config"]["loss"]["base"] == 3
    )  # the run's base
    assert not {"split", "max_sequences", "max_bins"} & set(doc["from_run"])  # the data is named
    assert (
        doc["from_run"]["loss"] == "window 10, base 3, iterative motion" and doc["config"]["max_bins"] is None
    )
    assert doc["sequences"] == [held_out] and doc["n_frames"] == 30  # all 30 bins of the 0.6 s sequence


def test_a_plain_state_dict_needs_the_data_named(smoke, tmp_path):
    _, cache, _, trained = smoke
    weights = torch.load(trained.stages[0].checkpoint, map_location="cpu", weights_only=True)["state_dict"]
    bare = tmp_path / "net.pt"
    torch.save({k.removeprefix("net."): v for k, v in weights.items()}, bare)
    with pytest.raises(
        EvdepthInputError, match=r"net\.pt.*dataset=<name> or data_path=.*no recorded training config"
    ):
        _evaluate([f"ckpt={bare}", f"cache_root={cache}", *QUIET], tmp_path / "a")
    # Named: the eval config as composed (the loss group's window and base), the run's dataset by its keys.
    named = [
        f"dataset.{k}"
        for k in ("name=eval_of_training_run", "height=64", "width=80", "sequence_duration=0.6")
    ]
    splits = "dataset.splits={train: 2, val: 0, test: 1}"
    _, doc = _evaluate(
        [f"ckpt={bare}", f"cache_root={cache}", "dataset=synthetic", *named, splits, *FAST],
        tmp_path / "b",
    )
    assert doc["run_config"] is None and doc["from_run"] == {}
    assert doc["config"]["loss"]["base"] == 5 and doc["n_frames"] == 20
    assert len(list(cache.iterdir())) == 1  # the same dataset, by its keys: found in the cache


def test_run_id_of_a_run_whose_checkpoint_is_a_state_dict_uses_its_logged_config(smoke, tmp_path):
    # A run whose checkpoint artifact records nothing: the config comes from its config.yaml artifact.
    run_dir, cache, store, trained = smoke
    client = MlflowClient(store)
    source_run = client.get_run(trained.run_id)
    config_yaml = Path(client.download_artifacts(trained.run_id, "config.yaml", str(tmp_path)))
    weights = torch.load(trained.stages[0].checkpoint, map_location="cpu", weights_only=True)["state_dict"]
    bare = tmp_path / "checkpoint" / "last.ckpt"
    bare.parent.mkdir()
    torch.save({"state_dict": weights, "global_step": 2}, bare)
    other = client.create_run(source_run.info.experiment_id).info.run_id
    client.log_artifact(other, str(bare), "checkpoints")
    client.log_artifact(other, str(config_yaml))
    client.set_terminated(other)
    _, doc = _evaluate(
        [f"run_id={other}", f"tracking_uri={store}", f"cache_root={cache}", *QUIET], tmp_path / "eval"
    )
    assert (
        doc["run_config"] == f"MLflow run {other} config.yaml"
        and doc["from_run"]["loss"] == "window 10, base 3, iterative motion"
    )
    own = json.loads((run_dir / "eval.json").read_text())
    assert doc["metrics"]["cm_loss"] == pytest.approx(own["metrics"]["cm_loss"], rel=1e-6)
    assert client.get_run(other).data.metrics["eval/cm_loss"] == pytest.approx(own["metrics"]["cm_loss"])


def test_a_run_recorded_before_the_loss_group_evaluates_as_it_did(smoke, tmp_path):
    """A checkpoint whose recorded config keeps its loss settings in ``schedule`` and ``backend`` and has no
    backend ``_target_`` (the layout before the ``loss`` group) is evaluated with its own settings: the
    same figures as the same weights recorded in the current layout."""
    _, cache, _, trained = smoke
    checkpoint = torch.load(trained.stages[0].checkpoint, map_location="cpu", weights_only=True)
    current, old = tmp_path / "current.ckpt", tmp_path / "old.ckpt"  # no run record beside: no logging
    torch.save(checkpoint, current)
    config = checkpoint["evdepth"]["config"]
    loss = config.pop("loss")
    config["schedule"] |= {k: loss[k] for k in ("window", "base", "geo_weight", "geo_direction", "guard")}
    name = config["backend"]["name"]
    config["backend"] = {
        "name": name,
        "motion": loss["motion"],
        "window": loss["window"],
        "base": loss["base"],
    }
    torch.save(checkpoint, old)
    _, now = _evaluate([f"ckpt={current}", f"cache_root={cache}", *QUIET], tmp_path / "a")
    _, then = _evaluate([f"ckpt={old}", f"cache_root={cache}", *QUIET], tmp_path / "b")
    assert then["from_run"]["loss"] == "window 10, base 3, iterative motion"
    assert then["config"]["backend"] == {"_target_": "evdepth.backends.get_backend", "name": name}
    assert then["n_frames"] == now["n_frames"] == 20 and then["metrics"] == now["metrics"]
