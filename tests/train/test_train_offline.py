"""Offline schedule end to end into a temporary MLflow store; resume after an interruption; bad input."""

from __future__ import annotations

import math

import pytest
import torch
from mlflow.tracking import MlflowClient

from evdepth.errors import EvdepthInputError
from evdepth.tracking.run_record import read_run_record
from evdepth.train.offline import OfflineSchedule
from evdepth.train.runner import train


def _artifacts(client: MlflowClient, run_id: str, path: str | None = None) -> list[str]:
    out = []
    for a in client.list_artifacts(run_id, path):
        out += _artifacts(client, run_id, a.path) if a.is_dir else [a.path]
    return out


def _optimizer_steps(ckpt_path) -> int:
    ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    return int(ckpt["optimizer_states"][0]["state"][0]["step"])


def test_offline_run_logs_params_metrics_and_artifacts(tiny, store, tmp_path):
    cfg = tiny("callbacks.preview_images=true")
    result = train(cfg, tmp_path / "run")
    client = MlflowClient(store)
    run = client.get_run(result.run_id)
    assert run.info.status == "FINISHED"
    params = run.data.params
    assert params["schedule.lr"] == "0.0001" and params["backend.name"] == "batched"
    assert params["dataset.height"] == "48" and params["loss.base"] == "2"
    assert run.data.tags["evdepth.backend"] == "batched" and run.data.tags["git_sha"]
    for key in (
        "train/loss",
        "train/cm",
        "train/geo",
        "val/rsat",
        "val/cm",
        "test/abs_rel",
        "test_baseline/abs_rel",
    ):
        assert key in run.data.metrics and math.isfinite(run.data.metrics[key]), key
    assert len(client.get_metric_history(result.run_id, "train/loss")) >= 2
    artifacts = _artifacts(client, result.run_id)
    assert {"config.yaml", "eval.json", "checkpoints/last.ckpt"} <= set(artifacts)
    assert any(a.startswith("images/step_") and a.endswith("iwe_warped.png") for a in artifacts)
    assert any(a.startswith("images/test/") and a.endswith(".png") for a in artifacts)
    # max_steps = 4 learning steps = 4 Adam steps (one per window of T bins), recorded in the checkpoint.
    stage = result.stages[0]
    assert _optimizer_steps(stage.checkpoint) == 4
    assert stage.metrics["abs_rel"] > 0 and stage.baseline["abs_rel"] > 0
    assert read_run_record(stage.checkpoint.parent).run_id == result.run_id


def test_max_steps_is_exact_in_learning_steps_mid_batch(tiny, tmp_path):
    # 2 windows per batch (slice_len 10, window 5): 3 steps end inside the second batch, not at its end (4).
    result = train(tiny("trainer.max_steps=3", "evaluate.enabled=false", "logger=none"), tmp_path / "run")
    ckpt = torch.load(result.stages[0].checkpoint, map_location="cpu", weights_only=False)
    assert ckpt["global_step"] == 3
    assert _optimizer_steps(result.stages[0].checkpoint) == 3


def test_resume_after_interruption_continues_the_same_run(tiny, store, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"

    original_step = OfflineSchedule.training_step

    def crash(self, batch, batch_idx):  # the process dies in the second batch, after the step-2 checkpoint
        if self.global_step >= 2:
            raise RuntimeError("simulated kill")
        return original_step(self, batch, batch_idx)

    monkeypatch.setattr(OfflineSchedule, "training_step", crash)
    with pytest.raises(RuntimeError, match="simulated kill"):
        train(
            tiny(
                "trainer.max_steps=4", "callbacks.checkpoint.every_n_train_steps=2", "evaluate.enabled=false"
            ),
            run_dir,
        )
    monkeypatch.undo()
    record = read_run_record(run_dir / "checkpoints")
    client = MlflowClient(store)
    assert client.get_run(record.run_id).info.status == "FAILED"
    assert _optimizer_steps(run_dir / "checkpoints" / "last.ckpt") == 2
    logged_before = len(client.get_metric_history(record.run_id, "train/loss"))

    result = train(
        tiny("trainer.max_steps=4", "evaluate.enabled=false", f"resume={run_dir}"), tmp_path / "resumed"
    )
    assert result.run_id == record.run_id  # the same MLflow run
    run = client.get_run(record.run_id)
    assert run.info.status == "FINISHED"
    history = client.get_metric_history(record.run_id, "train/loss")
    assert len(history) > logged_before  # nothing lost: the old points stay, new ones follow
    assert max(m.step for m in history) > max(m.step for m in history[:logged_before])
    assert len({m.step for m in history}) == len(history)  # steps redone after the checkpoint: logged once
    assert _optimizer_steps(result.stages[0].checkpoint) == 4  # continued from step 2, not from 0
    assert result.stages[0].checkpoint.parent == run_dir / "checkpoints"


def test_bad_resume_inputs_name_the_problem(tiny, tmp_path):
    with pytest.raises(EvdepthInputError, match="does not exist"):
        train(tiny(f"resume={tmp_path / 'nowhere'}"), tmp_path / "run")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "last.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(EvdepthInputError, match="junk"):
        train(tiny(f"resume={tmp_path / 'junk'}"), tmp_path / "run")


def test_incompatible_checkpoint_is_rejected(tiny, tmp_path):
    first = train(tiny("trainer.max_steps=2", "evaluate.enabled=false", "logger=none"), tmp_path / "a")
    with pytest.raises(EvdepthInputError, match="last.ckpt"):
        train(tiny("model.hidden_channels=32", f"resume={first.stages[0].checkpoint}"), tmp_path / "b")


def test_unreachable_tracking_store_is_named(tiny, tmp_path):
    with pytest.raises(Exception, match="127.0.0.1:9"):
        train(tiny("logger.tracking_uri=http://127.0.0.1:9"), tmp_path / "run")
