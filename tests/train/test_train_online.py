"""Online schedule and pretrain -> online (parent and child runs) end to end into a temporary MLflow store;
a killed online run and a killed pretrain -> online run resume into the same runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient
from train_helpers import TINY_STREAM

from evdepth.components import build_backend, build_net
from evdepth.data.format import SequenceFile
from evdepth.data.stream import EventStream
from evdepth.errors import EvdepthInputError
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.eval.weights import load_weights
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.tracking.run_record import read_run_record
from evdepth.train.checkpoints import latest_checkpoint
from evdepth.train.job_settings import dataset_files
from evdepth.train.offline import OfflineSchedule
from evdepth.train.online import OnlineSchedule
from evdepth.train.runner import train
from evdepth.train.stages import online_files


def _weights(path) -> dict[str, torch.Tensor]:
    state = torch.load(path, map_location="cpu", weights_only=False)["state_dict"]
    return {k: v for k, v in state.items() if k.startswith("net.")}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_online_run_learns_on_the_stream_and_records_the_curve(tiny, store, tmp_path):
    result = train(tiny("schedule=online", *TINY_STREAM), tmp_path / "run")
    stage = result.stages[0]
    client = MlflowClient(store)
    run = client.get_run(result.run_id)
    assert run.data.params["schedule.lr"] == "1e-05" and run.data.params["schedule.kind"] == "online"
    # 1 sequence of 20 bins = 4 windows of 5 bins; curve points (= checkpoints) every 2 windows and at 0.
    assert [p.step for p in stage.curve] == [0, 2, 4]
    history = client.get_metric_history(result.run_id, "heldout/abs_rel")
    assert sorted(m.step for m in history) == [0, 2, 4]
    for key in ("online/bins_per_s", "online/step_latency_ms", "train/cm", "online/mean_bins_per_s"):
        assert math.isfinite(run.data.metrics[key]) and run.data.metrics[key] >= 0, key
    assert stage.throughput["online/windows"] == 4
    artifacts = {
        a.path
        for d in client.list_artifacts(result.run_id)
        if d.is_dir
        for a in client.list_artifacts(result.run_id, d.path)
    }
    assert {"plots/heldout_curve.png", "plots/heldout_curve.csv", "checkpoints/last.ckpt"} <= artifacts
    ckpt_dir = stage.checkpoint.parent
    assert not _same(_weights(ckpt_dir / "window_000000.ckpt"), _weights(ckpt_dir / "window_000004.ckpt"))


def test_frozen_online_run_keeps_its_weights(tiny, tmp_path):
    result = train(
        tiny("schedule=online", "schedule.learn=false", "logger=none", *TINY_STREAM), tmp_path / "run"
    )
    ckpt_dir = result.stages[0].checkpoint.parent
    assert _same(_weights(ckpt_dir / "window_000000.ckpt"), _weights(ckpt_dir / "last.ckpt"))


@pytest.mark.slow
def test_pretrain_online_creates_a_parent_with_child_runs(tiny, store, tmp_path):
    cfg = tiny(
        "schedule=pretrain_online",
        *TINY_STREAM,
        "schedule.stream_dataset.splits.train=1",
        "schedule.stream_dataset.splits.test=1",
        "evaluate.enabled=false",
        "trainer.max_steps=2",
    )
    result = train(cfg, tmp_path / "run")
    client = MlflowClient(store)
    parent = client.get_run(result.run_id)
    children = client.search_runs(
        [parent.info.experiment_id], filter_string=f"tags.mlflow.parentRunId = '{result.run_id}'"
    )
    assert sorted(c.info.run_name for c in children) == sorted(["pretrain", "PT", "PT+OL", "TFS"])
    assert all(c.info.status == "FINISHED" for c in children) and parent.info.status == "FINISHED"
    assert "plots/transfer_curves.png" in {a.path for a in client.list_artifacts(result.run_id, "plots")}
    stages = {s.name: s for s in result.stages}
    pretrained = _weights(stages["pretrain"].checkpoint)
    assert _same(_weights(stages["PT"].checkpoint), pretrained)  # frozen
    assert not _same(_weights(stages["PT+OL"].checkpoint), pretrained)  # learned online from the checkpoint
    tfs_start = _weights(stages["TFS"].checkpoint.parent / "window_000000.ckpt")
    assert not _same(tfs_start, pretrained)  # from scratch
    for name in ("PT", "PT_OL", "TFS"):
        assert f"{name}/heldout_abs_rel" in parent.data.metrics


def test_a_stream_started_at_window_k_continues_the_full_stream_there(tiny, cache_root):
    cfg = tiny()
    files = dataset_files(cfg.dataset, str(cache_root), "train", 2, "test", 0)  # 2 files of 4 windows
    full = EventStream(files, 5, passes=2, max_windows=14)
    order = [(w.sequence, w.index) for w in full]
    assert len(order) == len(full) == 14 and order[:5] == [(0, 0), (0, 1), (0, 2), (0, 3), (1, 0)]
    for k in (0, 3, 4, 9, 14):
        resumed = EventStream(files, 5, passes=2, max_windows=14, start=k)
        assert [(w.sequence, w.index) for w in resumed] == order[k:] and len(resumed) == 14 - k
        if k < 14:
            position = full.position(k)
            assert (position.sequence, position.index) == order[k] and position.pass_index == k // 8
    with pytest.raises(EvdepthInputError, match="start"):
        EventStream(files, 5, passes=2, max_windows=14, start=15)


class StreamRecorder:
    """Patches :class:`OnlineSchedule` to record every window it learns on, and to die at a chosen one."""

    def __init__(self, monkeypatch) -> None:
        self.windows: list[tuple[bool, int, int, float]] = []  # (learn, sequence, index in it, loss)
        self.kill_at: int | None = None  # raise in the window after this many windows of a learning run
        step, loss = OnlineSchedule.training_step, OnlineSchedule.window_loss

        def training_step(module, item, batch_idx):
            if module.learn and module.windows_seen == self.kill_at:
                self.kill_at = None
                raise RuntimeError("simulated kill")
            step(module, item, batch_idx)
            self.windows.append((module.learn, item.sequence, item.index, module.recorded_loss))

        def window_loss(module, *args):
            terms = loss(module, *args)
            module.recorded_loss = float(terms.total.detach())
            return terms

        monkeypatch.setattr(OnlineSchedule, "training_step", training_step)
        monkeypatch.setattr(OnlineSchedule, "window_loss", window_loss)


def _steps(client: MlflowClient, run_id: str, key: str) -> list[int]:
    return sorted(m.step for m in client.get_metric_history(run_id, key))


def _adam_steps(path) -> int:
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    return int(ckpt["optimizer_states"][0]["state"][0]["step"])


@pytest.mark.slow
def test_killed_online_run_resumes_its_stream_into_the_same_run(tiny, store, tmp_path, monkeypatch):
    # 1 sequence of 20 bins = 4 windows of 5; checkpoints (curve points) at 0, 2, 4; metrics every window.
    recorder = StreamRecorder(monkeypatch)
    recorder.kill_at = 3  # dies in window 3 (index 3), after logging steps 1..3; last checkpoint: step 2
    run_dir = tmp_path / "run"
    with pytest.raises(RuntimeError, match="simulated kill"):
        train(tiny("schedule=online", *TINY_STREAM), run_dir)
    ckpt_dir = run_dir / "checkpoints"
    record = read_run_record(ckpt_dir)
    client = MlflowClient(store)
    assert client.get_run(record.run_id).info.status == "FAILED"
    assert _steps(client, record.run_id, "train/loss") == [1, 2, 3]
    assert latest_checkpoint(ckpt_dir) == ckpt_dir / "window_000002.ckpt"
    saved = torch.load(ckpt_dir / "window_000002.ckpt", map_location="cpu", weights_only=False)["online"]
    assert saved["windows_seen"] == 2 and saved["hidden"] is not None
    assert saved["next"] == {"window": 2, "pass_index": 0, "sequence": 0, "index": 2}
    killed = recorder.windows[:]

    # Resuming with another schedule or another stream is refused, naming the checkpoint.
    with pytest.raises(EvdepthInputError, match="OfflineSchedule"):
        train(tiny(f"resume={run_dir}"), tmp_path / "wrong_schedule")
    with pytest.raises(EvdepthInputError, match="window_000002.ckpt"):
        train(
            tiny("schedule=online", *TINY_STREAM, "schedule.stream.sequences=2", f"resume={run_dir}"),
            tmp_path / "wrong_stream",
        )

    recorder.windows.clear()
    result = train(tiny("schedule=online", *TINY_STREAM, f"resume={run_dir}"), tmp_path / "resumed")
    assert result.run_id == record.run_id and client.get_run(record.run_id).info.status == "FINISHED"
    # The stream continues at the window after the checkpoint: sequence 0, window 2 (bins 10..14) ...
    assert [(s, i) for _, s, i, _ in recorder.windows] == [(0, 2), (0, 3)]
    # ... from the same weights, Adam state and hidden state: window 2 gives the loss it gave before.
    assert recorder.windows[0][3] == pytest.approx(killed[2][3], rel=1e-5)
    # One point per step, none lost: steps 1..3 from the killed run, 4 after the resume.
    assert _steps(client, record.run_id, "train/loss") == [1, 2, 3, 4]
    assert _steps(client, record.run_id, "heldout/abs_rel") == [0, 2, 4]
    stage = result.stages[0]
    assert [p.step for p in stage.curve] == [0, 2, 4]  # the curve (and its plot) covers the whole run
    assert stage.checkpoint == ckpt_dir / "last.ckpt" and _adam_steps(stage.checkpoint) == 4
    assert stage.throughput["online/windows"] == 4
    assert (tmp_path / "resumed" / "heldout_curve.png").is_file()


def test_online_resume_without_a_checkpoint_names_the_folder(tiny, tmp_path):
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    with pytest.raises(EvdepthInputError, match="no checkpoint in .*checkpoints"):
        train(tiny("schedule=online", f"resume={tmp_path / 'run'}"), tmp_path / "resumed")
    with pytest.raises(EvdepthInputError, match="pretrain_online run"):
        train(tiny("schedule=pretrain_online", f"resume={tmp_path / 'run'}"), tmp_path / "resumed")


@pytest.mark.slow
def test_interrupted_pretrain_online_resumes_its_stages(tiny, store, tmp_path, monkeypatch):
    overrides = (
        "schedule=pretrain_online",
        *TINY_STREAM,
        "schedule.stream_dataset.splits.train=1",
        "schedule.stream_dataset.splits.test=1",
        "evaluate.enabled=false",
        "trainer.max_steps=2",
        "schedule.variants=[PT+OL,TFS]",
    )
    recorder = StreamRecorder(monkeypatch)
    recorder.kill_at = 3  # pretrain finishes; PT+OL dies in window 3; TFS has not started
    run_dir = tmp_path / "run"
    with pytest.raises(RuntimeError, match="simulated kill"):
        train(tiny(*overrides), run_dir)
    parent_id = read_run_record(run_dir).run_id
    pt_ol_id = read_run_record(run_dir / "PT_OL" / "checkpoints").run_id
    assert [p.parent.name for p in run_dir.glob("*/stage.json")] == ["pretrain"]
    with pytest.raises(EvdepthInputError, match="schedule=pretrain_online"):
        train(tiny("schedule=online", *TINY_STREAM, f"resume={run_dir}"), tmp_path / "wrong_schedule")

    recorder.windows.clear()
    offline_batches = []
    step = OfflineSchedule.training_step
    monkeypatch.setattr(
        OfflineSchedule, "training_step", lambda m, b, i: offline_batches.append(i) or step(m, b, i)
    )
    result = train(tiny(*overrides, f"resume={run_dir}"), tmp_path / "resumed")
    assert result.run_id == parent_id and result.run_dir == run_dir
    assert offline_batches == []  # the finished pretrain stage is not redone
    # PT+OL continues at window 2, then TFS runs its whole stream.
    assert [(learn, s, i) for learn, s, i, _ in recorder.windows] == [
        (True, 0, 2),
        (True, 0, 3),
        *[(True, 0, i) for i in range(4)],
    ]
    client = MlflowClient(store)
    experiment = client.get_run(parent_id).info.experiment_id
    children = client.search_runs([experiment], filter_string=f"tags.mlflow.parentRunId = '{parent_id}'")
    by_name = {c.info.run_name: c for c in children}
    assert len(children) == 3 and set(by_name) == {"pretrain", "PT+OL", "TFS"}
    assert all(c.info.status == "FINISHED" for c in children)
    assert client.get_run(parent_id).info.status == "FINISHED"
    assert by_name["PT+OL"].info.run_id == pt_ol_id  # resumed into its own child run
    assert _steps(client, pt_ol_id, "train/loss") == [1, 2, 3, 4]
    assert {s.name: [p.step for p in s.curve] for s in result.stages[1:]} == {
        "PT+OL": [0, 2, 4],
        "TFS": [0, 2, 4],
    }
    assert "plots/transfer_curves.png" in {a.path for a in client.list_artifacts(parent_id, "plots")}
    assert (run_dir / "transfer_curves.png").is_file()


@pytest.mark.slow  # an online run and two held-out evaluations: about 25 s on 2 cores
def test_the_online_curve_scores_with_the_datasets_empty_bin_threshold(tiny, tmp_path):
    """The held-out curve evaluates with ``dataset.min_events_per_bin`` (it used evaluate_sequences' default
    of 10): its first point is the evaluation of the window-0 checkpoint at the dataset's threshold."""
    overrides = ("schedule=online", "logger=none", *TINY_STREAM)
    cfg = tiny(*overrides)
    _, heldout = online_files(cfg, cfg.dataset)
    with SequenceFile(heldout[0], check="index") as sf:
        counts = np.sort(np.diff(sf.bins.offsets)[: cfg.schedule.heldout.max_bins])
    threshold = int(counts[len(counts) // 2])  # about half the evaluated bins count as empty
    assert threshold > MIN_EVENTS_PER_BIN
    cfg = tiny(*overrides, f"dataset.min_events_per_bin={threshold}")
    stage = train(cfg, tmp_path / "run").stages[0]
    net = build_net(cfg.model)
    load_weights(net, stage.checkpoint.parent / "window_000000.ckpt")
    _, heldout = online_files(cfg, cfg.dataset)

    def cm_loss(min_events: int) -> float:
        settings = EvalSettings(
            window=cfg.loss.window,
            base=cfg.loss.base,
            max_bins=cfg.schedule.heldout.max_bins,
            min_events=min_events,
        )
        backend = build_backend(cfg.backend, cfg.loss.motion)
        return evaluate_sequences(
            net, heldout, backend, settings, device=torch.device("cpu"), progress=False
        ).metrics["cm_loss"]

    first = stage.curve[0]
    assert first.step == 0 and first.cm_loss == pytest.approx(cm_loss(threshold), rel=1e-6)
    assert first.cm_loss != pytest.approx(cm_loss(MIN_EVENTS_PER_BIN), rel=1e-3)
