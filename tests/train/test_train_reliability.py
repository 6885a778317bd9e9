"""Faults and bad inputs of evdepth-train (issue 13; docs/reliability.md): malicious checkpoints, non-finite
values, shared run folders, changed settings on resume, exact offline resume, SIGTERM, a tracking server
that goes away, bad config values."""

from __future__ import annotations

import builtins
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlparse

import pytest
import torch
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf
from train_helpers import TINY_DATASET, TINY_RUN, compose_train, run_cli

import evdepth.conf
from evdepth.errors import EvdepthInputError
from evdepth.tracking.run_record import RUN_FILE, read_run_record, write_run_record
from evdepth.train.checkpoints import AtomicCheckpointIO
from evdepth.train.offline import OfflineSchedule
from evdepth.train.recurrent import NonFiniteError
from evdepth.train.runner import train

# No evaluation, few steps: these tests are about what happens around training.
QUICK = ["evaluate.enabled=false", "trainer.max_steps=2"]


class Payload:
    """Unpickling this runs code: it creates ``marker`` (what ``os.system`` in a real attack would do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (builtins.exec, (f"open({str(self.marker)!r}, 'w').close()",))


def plant_payload(ckpt: Path, marker: Path) -> None:
    """Rewrite the checkpoint ``ckpt`` with the payload added (still a valid checkpoint otherwise)."""
    content = torch.load(ckpt, map_location="cpu", weights_only=True)
    torch.save(content | {"payload": Payload(marker)}, ckpt)


@pytest.fixture(scope="module")
def finished(tmp_path_factory, cache_root):
    """A finished 2-step offline run logged into its own store: (run dir, store URI, run id). Tests resume
    copies of its folder."""
    root = tmp_path_factory.mktemp("finished")
    store = f"sqlite:///{root / 'mlruns' / 'mlflow.db'}"
    cfg = compose_train(
        [f"cache_root={cache_root}", f"logger.tracking_uri={store}", *TINY_DATASET, *TINY_RUN, *QUICK]
    )
    result = train(cfg, root / "run")
    return root / "run", store, result.run_id


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    return copy


def _status(store: str, run_id: str) -> str:
    return MlflowClient(store).get_run(run_id).info.status


def test_a_malicious_checkpoint_runs_nothing_on_resume_and_leaves_the_run(finished, cache_root, tmp_path):
    run_dir, store, run_id = finished
    copy = _copy(run_dir, tmp_path)
    marker = tmp_path / "pwned"
    plant_payload(copy / "checkpoints" / "last.ckpt", marker)
    cfg = compose_train(
        [
            f"cache_root={cache_root}",
            f"logger.tracking_uri={store}",
            *TINY_DATASET,
            *TINY_RUN,
            *QUICK,
            f"resume={copy}",
        ]
    )
    with pytest.raises(EvdepthInputError, match=r"last.ckpt.*builtins.exec.*refused, nothing of it was run"):
        train(cfg, tmp_path / "resumed")
    assert not marker.exists()
    assert _status(store, run_id) == "FINISHED"  # the refused resume did not touch the run


def test_resume_with_a_changed_setting_is_refused_naming_it_unless_allowed(finished, cache_root, tmp_path):
    run_dir, store, run_id = finished
    copy = _copy(run_dir, tmp_path)
    base = [f"cache_root={cache_root}", f"logger.tracking_uri={store}", *TINY_DATASET, *TINY_RUN, *QUICK]
    with pytest.raises(
        EvdepthInputError, match=r"resume_allow=\[schedule.lr\].*changed schedule.lr: 0.0001 -> 0.001"
    ):
        train(compose_train([*base, "schedule.lr=1e-3", f"resume={copy}"]), tmp_path / "refused")
    assert _status(store, run_id) == "FINISHED"
    # Allowed explicitly (and one step more): the run continues, and the change is recorded.
    with pytest.warns(UserWarning, match="changed settings"):
        train(
            compose_train(
                [
                    *base,
                    "schedule.lr=1e-3",
                    "resume_allow=[schedule.lr]",
                    "trainer.max_steps=3",
                    f"resume={copy}",
                ]
            ),
            tmp_path / "allowed",
        )
    run = MlflowClient(store).get_run(run_id)
    assert (
        run.info.status == "FINISHED"
        and run.data.tags["evdepth.resume_changed"] == "schedule.lr: 0.0001 -> 0.001"
    )
    assert run.data.params["schedule.lr"] == "0.0001"  # params keep the values the run started with


def test_a_folder_written_by_two_runs_is_refused(finished, cache_root, tmp_path):
    run_dir, store, run_id = finished
    copy = _copy(run_dir, tmp_path)
    record = read_run_record(copy / "checkpoints")
    other = MlflowClient(store).create_run(record.experiment_id).info.run_id
    write_run_record(copy / "checkpoints", dataclasses.replace(record, run_id=other))
    cfg = compose_train(
        [
            f"cache_root={cache_root}",
            f"logger.tracking_uri={store}",
            *TINY_DATASET,
            *TINY_RUN,
            *QUICK,
            f"resume={copy}",
        ]
    )
    with pytest.raises(EvdepthInputError, match=f"run {other} named by .*{RUN_FILE}.*run {run_id}"):
        train(cfg, tmp_path / "resumed")


def test_a_new_run_refuses_a_folder_another_run_wrote(finished, cache_root):
    run_dir, store, run_id = finished
    cfg = compose_train(
        [f"cache_root={cache_root}", f"logger.tracking_uri={store}", *TINY_DATASET, *TINY_RUN, *QUICK]
    )
    experiment = read_run_record(run_dir / "checkpoints").experiment_id
    runs_before = len(MlflowClient(store).search_runs([experiment]))
    with pytest.raises(EvdepthInputError, match=f"hydra.run.dir.*run {run_id}"):
        train(cfg, run_dir)
    assert len(MlflowClient(store).search_runs([experiment])) == runs_before  # no run was started


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("schedule.lr=inf", "schedule.lr"),
        ("schedule.grad_clip=nan", "schedule.grad_clip"),
        ("loss.geo_weight=inf", "loss.geo_weight"),
        ("model.pose_scale=inf", "pose_scale"),
        ("seed=-1", "seed"),
        ("threads=0", "threads"),
        ("trainer.max_steps=abc", "trainer.max_steps"),
        ("resume_allow=schedule.lr", "resume_allow"),
        # A held-out split without sequences: refused before training, not after it (issue 30).
        ("dataset.splits.test=0", r"evaluate\.split: field 'split'.*'test', which it declares none for"),
        ("evaluate.curve.every=2 dataset.splits.val=0", r"evaluate\.curve\.split: field 'split'.*'val'"),
    ],
)
def test_bad_settings_are_refused_before_any_run_starts(tiny, store, tmp_path, override, key):
    with pytest.raises(EvdepthInputError, match=key):
        train(tiny(*override.split()), tmp_path / "run")
    assert MlflowClient(store).search_experiments(filter_string="name = 'evdepth'") == []
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_the_pretrain_stage_settings_are_named_by_their_keys(tiny, tmp_path):
    with pytest.raises(EvdepthInputError, match=r"schedule\.pretrain\.lr: field 'lr'.*inf"):
        train(tiny("schedule=pretrain_online", "schedule.pretrain.lr=inf", "logger=none"), tmp_path / "run")


def test_a_zero_learning_rate_warns_that_nothing_will_learn(tiny, tmp_path):
    with pytest.warns(UserWarning, match="schedule.lr = 0"):
        train(tiny("schedule.lr=0", "logger=none", *QUICK), tmp_path / "run")


def test_a_checkpoint_with_non_finite_weights_is_never_written(tmp_path):
    state = {"state_dict": {"net.w": torch.tensor([1.0, float("nan")])}}
    with pytest.raises(NonFiniteError, match=r"weight 'net.w' \(2,\) holds 1 non-finite"):
        AtomicCheckpointIO().save_checkpoint(state, tmp_path / "last.ckpt")
    assert list(tmp_path.iterdir()) == []


def test_absurd_pose_scale_stops_with_a_clear_error_and_a_failed_run(cache_root, store, tmp_path):
    # 1e30 is finite (config validation takes it), but the flows it gives are not: before the fix the
    # process died with signal 11 in grid_sample's backward and the run stayed RUNNING.
    proc = run_cli(
        [
            f"cache_root={cache_root}",
            f"logger.tracking_uri={store}",
            *TINY_DATASET,
            *TINY_RUN,
            *QUICK,
            "model.pose_scale=1e30",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        cwd=tmp_path,
    )
    assert proc.returncode == 1, proc.stderr[-3000:]
    reported = [line for line in proc.stderr.splitlines() if line.startswith("evdepth-train: ")]
    assert len(reported) == 1, proc.stderr[-3000:]
    assert reported[0].startswith("evdepth-train: NonFiniteError: non-finite values after 0 learning steps")
    assert "flows" in reported[0]
    record = read_run_record(tmp_path / "run" / "checkpoints")
    assert _status(store, record.run_id) == "FAILED"


def test_two_runs_started_in_the_same_second_keep_their_own_folders(cache_root, store, tmp_path):
    # The run-dir pattern of conf/train.yaml with its time fields frozen to one second, as for two runs
    # started together.
    train_yaml = OmegaConf.to_container(OmegaConf.load(Path(evdepth.conf.__file__).parent / "train.yaml"))
    pattern = train_yaml["hydra"]["run"]["dir"]
    same_second = pattern.replace("${now:%Y-%m-%d}", "day").replace("${now:%H-%M-%S}", "second")
    args = [
        f"cache_root={cache_root}",
        f"logger.tracking_uri={store}",
        *TINY_DATASET,
        *TINY_RUN,
        *QUICK,
        "threads=1",
        f"hydra.run.dir={tmp_path / same_second}",
    ]
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "evdepth.train", *args],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, err[-3000:]
    folders = sorted((tmp_path / same_second).parent.iterdir())
    assert len(folders) == 2, folders
    run_ids = {read_run_record(f / "checkpoints").run_id for f in folders}
    assert len(run_ids) == 2 and all((f / "checkpoints" / "last.ckpt").is_file() for f in folders)
    assert {json.loads((f / "result.json").read_text())["run_id"] for f in folders} == run_ids


class LossRecorder:
    """Records the loss of every offline learning step by step number (global step before the step)."""

    def __init__(self, monkeypatch, kill_at: int | None = None) -> None:
        self.losses: dict[int, float] = {}
        learning_step, training_step = OfflineSchedule.learning_step, OfflineSchedule.training_step

        def record(module, loss, outputs=(), where=""):
            self.losses[module.global_step] = float(loss.detach())
            return learning_step(module, loss, outputs, where)

        def crash(module, batch, batch_idx):
            if kill_at is not None and module.global_step >= kill_at:
                raise RuntimeError("simulated kill")
            return training_step(module, batch, batch_idx)

        monkeypatch.setattr(OfflineSchedule, "learning_step", record)
        monkeypatch.setattr(OfflineSchedule, "training_step", crash)


def test_an_interrupted_offline_run_resumed_equals_the_uninterrupted_one(tiny, tmp_path, monkeypatch):
    # 4 slices of 10 bins in batches of 2, 2 windows each: 4 learning steps per epoch; 6 steps cross an
    # epoch. Augmentation on (the default): its draws must be reproduced too.
    settings = (
        "logger=none",
        "evaluate.enabled=false",
        "trainer.max_steps=6",
        "callbacks.checkpoint.every_n_train_steps=2",
    )
    whole = LossRecorder(monkeypatch)
    train(tiny(*settings), tmp_path / "whole")
    monkeypatch.undo()
    assert sorted(whole.losses) == list(range(6))

    killed = LossRecorder(monkeypatch, kill_at=2)  # dies in the second batch, after the step-2 checkpoint
    with pytest.raises(RuntimeError, match="simulated kill"):
        train(tiny(*settings), tmp_path / "killed")
    monkeypatch.undo()
    resumed = LossRecorder(monkeypatch)
    train(tiny(*settings, f"resume={tmp_path / 'killed'}"), tmp_path / "resumed")
    assert sorted(killed.losses) == [0, 1] and sorted(resumed.losses) == [2, 3, 4, 5]
    for step in range(6):
        expected = whole.losses[step]
        assert (killed.losses | resumed.losses)[step] == pytest.approx(expected, rel=1e-6, abs=1e-9), step


def test_sigterm_ends_a_run_promptly_with_a_non_zero_status(cache_root, store, tmp_path):
    run_dir = tmp_path / "run"
    args = [
        f"cache_root={cache_root}",
        f"logger.tracking_uri={store}",
        *TINY_DATASET,
        *TINY_RUN,
        "evaluate.enabled=false",
        "trainer.max_steps=100000",
        f"hydra.run.dir={run_dir}",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "evdepth.train", *args],
        cwd=tmp_path,
        env=os.environ | {"PYTHONUNBUFFERED": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 300
        while not (run_dir / "checkpoints" / RUN_FILE).is_file():  # the run has started
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1][-3000:]
            time.sleep(0.5)
        time.sleep(3)  # in the training loop by now
        proc.send_signal(signal.SIGTERM)
        sent = time.monotonic()
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err[-3000:]
    assert time.monotonic() - sent < 60
    assert "evdepth-train: stopped by SIGTERM" in err
    assert _status(store, read_run_record(run_dir / "checkpoints").run_id) == "KILLED"


class VanishingStore:
    """A minimal MLflow tracking server on 127.0.0.1 that answers until the first metrics arrive, then goes
    away (the port is closed: connections are refused). Artifacts go to a local folder (the runs'
    artifact URI), as with a server whose artifact store is shared."""

    def __init__(self, artifacts: Path) -> None:
        self.artifacts = artifacts.resolve().as_uri()
        self.gone = threading.Event()
        store = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def _reply(self) -> None:
                size = int(self.headers.get("Content-Length") or 0)
                payload = json.loads(self.rfile.read(size)) if size else {}
                path = urlparse(self.path).path
                if path.endswith("/runs/log-batch") and payload.get("metrics"):
                    store.go_away()
                    code, doc = 503, {"error_code": "TEMPORARILY_UNAVAILABLE"}
                else:
                    code, doc = 200, store.answer(path)
                body = json.dumps(doc).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            do_GET = do_POST = _reply

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.uri = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def answer(self, path: str) -> dict:
        info = {
            "run_id": "run0",
            "run_uuid": "run0",
            "experiment_id": "1",
            "status": "RUNNING",
            "start_time": 0,
            "artifact_uri": f"{self.artifacts}/run0",
            "lifecycle_stage": "active",
            "run_name": "vanishing",
        }
        if path.endswith("/experiments/get-by-name"):
            return {
                "experiment": {
                    "experiment_id": "1",
                    "name": "evdepth",
                    "artifact_location": self.artifacts,
                    "lifecycle_stage": "active",
                }
            }
        if path.endswith(("/runs/create", "/runs/get")):
            return {"run": {"info": info, "data": {}}}
        if path.endswith("/runs/update"):
            return {"run_info": info}
        return {}

    def go_away(self) -> None:
        if not self.gone.is_set():
            self.gone.set()
            threading.Thread(
                target=lambda: (self.server.shutdown(), self.server.server_close()), daemon=True
            ).start()

    def close(self) -> None:
        self.go_away()


def test_training_goes_on_when_the_tracking_server_goes_away(cache_root, tmp_path):
    server = VanishingStore(tmp_path / "artifacts")
    run_dir = tmp_path / "run"
    try:
        start = time.monotonic()
        proc = run_cli(
            [
                f"cache_root={cache_root}",
                f"logger.tracking_uri={server.uri}",
                *TINY_DATASET,
                *TINY_RUN,
                "evaluate.enabled=false",
                "trainer.max_steps=4",
                f"hydra.run.dir={run_dir}",
            ],
            cwd=tmp_path,
            timeout=240,  # MLflow's own defaults (7 retries, exponential backoff) take minutes per call
        )
        elapsed = time.monotonic() - start
    finally:
        server.close()
    assert server.gone.is_set()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"MLflow store {server.uri} did not take metrics" in proc.stderr
    assert "its end (FINISHED) not logged" in proc.stderr
    assert (run_dir / "checkpoints" / "last.ckpt").is_file() and elapsed < 240


def test_bad_input_on_the_command_line_is_one_clear_line(tmp_path):
    (tmp_path / "a_file").write_text("")
    for override, expected in (
        (
            "trainer.max_steps=abc",
            "evdepth-train: error: trainer.max_steps: field 'max_steps': expected an integer",
        ),
        (
            f"hydra.run.dir={tmp_path / 'a_file' / 'run'}",
            "error: hydra.run.dir: cannot create the output folder",
        ),
    ):
        proc = run_cli(["logger=none", override], cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr[-3000:]
        assert "Traceback" not in proc.stderr and expected in proc.stderr, proc.stderr[-3000:]


def test_a_bad_event_found_while_training_names_the_file_and_the_event(tiny, cache_root, tmp_path):
    import h5py

    from evdepth.data.datamodule import ClipDataset
    from evdepth.train.job_settings import dataset_files
    from evdepth.train.training_data import SeededItems

    cfg = tiny()
    source = dataset_files(cfg.dataset, str(cache_root), "train", 1, "test", 0)[0]
    path = tmp_path / "seq.h5"
    shutil.copy(source, path)
    with h5py.File(path, "r+") as f:
        index = int(f["bins/offsets"][3])  # the first event of bin 3, inside the first slice
        f["events/x"][index] = 1e6
    # Generated datasets are read with the index check only (the writer checked the events).
    items = SeededItems(ClipDataset([path], 20, random_slices=False, check="index"))
    with pytest.raises(EvdepthInputError, match=rf"{path}: field 'events/x'.*x\[{index}\]=1000000.0"):
        items[(0, 0, 0)]


def test_non_finite_gradients_stop_the_run_naming_the_parameter(tiny, store, tmp_path, monkeypatch):
    from evdepth.train.recurrent import RecurrentSchedule

    window_loss = RecurrentSchedule.window_loss

    def finite_loss_nan_gradient(module, depths, poses, K, events, *gt):
        terms = window_loss(module, depths, poses, K, events, *gt)
        # sqrt at 0: the value is 0, the derivative infinite (times 0: NaN in every gradient).
        return dataclasses.replace(terms, total=terms.total + torch.sqrt(depths.sum() * 0.0))

    monkeypatch.setattr(RecurrentSchedule, "window_loss", finite_loss_nan_gradient)
    with pytest.raises(NonFiniteError, match=r"non-finite gradients after 0 learning steps .*: grad of \S+ "):
        train(tiny(*QUICK), tmp_path / "run")
    record = read_run_record(tmp_path / "run" / "checkpoints")
    assert _status(store, record.run_id) == "FAILED"
    assert not (tmp_path / "run" / "checkpoints" / "last.ckpt").exists()


def test_an_unreachable_tracking_store_at_start_is_one_line(cache_root, tmp_path):
    """evdepth-train with a tracking server that does not answer: one line naming the URI, exit status 2,
    no traceback (issue 30: 68 lines before)."""
    args = [
        f"cache_root={cache_root}",
        "logger.tracking_uri=http://127.0.0.1:9",
        *TINY_DATASET,
        *TINY_RUN,
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    done = subprocess.run(
        [sys.executable, "-m", "evdepth.train", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    [line] = [ln for ln in done.stderr.splitlines() if ln.startswith("evdepth-train:")]
    assert "'http://127.0.0.1:9' is unreachable" in line


@pytest.mark.parametrize("recipe", ["mvsec", "dsec", "uzh_fpv"])
def test_a_real_data_recipe_without_data_root_names_data_root(recipe, tmp_path):
    from evdepth.errors import EvdepthInputError
    from evdepth.train.job_settings import learning_config
    from evdepth.train.runner import validate_job

    cfg = compose_train([f"experiment={recipe}", "logger=none"])
    with pytest.raises(EvdepthInputError, match=r"^data_root: field 'data_root': expected the folder of the"):
        validate_job(cfg, tmp_path / "run", learning_config(cfg.schedule, cfg.loss))
