"""The timing, CSV and machine helpers shared by the speed study and the ``jobs/`` benchmark scripts."""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from evdepth.bench.machine import cpu_isa, cpu_model
from evdepth.bench.table import write_table
from evdepth.bench.timing import SplitTimer, stopwatch, summarize, time_call
from evdepth.errors import EvdepthInputError

REPO = Path(__file__).resolve().parents[2]


def test_time_call_warmup_repeats_and_statistics():
    calls = []
    stats = time_call(lambda: calls.append(1), repeats=5, warmup=2)
    assert len(calls) == 7 and stats.repeats == 5 and len(stats.samples_ms) == 5
    assert stats.min_ms <= stats.median_ms and stats.total_ms == pytest.approx(sum(stats.samples_ms))
    with pytest.raises(EvdepthInputError, match="repeats"):
        time_call(lambda: None, repeats=0)


def test_time_call_on_cuda_times_with_cuda_events(monkeypatch):
    events = []

    class FakeEvent:  # torch.cuda.Event without a GPU: every call "took" 2.5 ms of GPU time
        def __init__(self, enable_timing: bool) -> None:
            assert enable_timing

        def record(self) -> None:
            events.append(self)

        def elapsed_time(self, end: FakeEvent) -> float:
            return 2.5

    syncs = []
    monkeypatch.setattr(torch.cuda, "Event", FakeEvent)
    monkeypatch.setattr(torch.cuda, "synchronize", lambda device=None: syncs.append(device))
    calls = []
    stats = time_call(lambda: calls.append(len(events)), repeats=3, warmup=1, device="cuda")
    assert calls == [0, 1, 3, 5]  # warm-up unrecorded; then each call between its start and end event
    assert stats.samples_ms == (2.5, 2.5, 2.5) and len(syncs) == 3


def test_percentiles_linear_and_nearest_rank():
    samples = [float(v) for v in (7, 1, 3, 9, 5, 2, 8, 4, 6, 10)]
    stats = summarize(samples, [0.0] * len(samples))
    ordered = sorted(samples)
    for q in (10, 50, 90):
        assert stats.percentile_ms(q, method="nearest") == ordered[round(q / 100 * (len(ordered) - 1))]
    assert stats.percentile_ms(50) == pytest.approx(stats.median_ms)
    assert stats.percentile_ms(95) == pytest.approx(9.55)


def test_stopwatch_wall_and_cpu_time():
    with stopwatch() as waiting:
        time.sleep(0.02)
    assert waiting.wall_s >= 0.019 and waiting.cpu_s < 0.01
    synced = []
    with stopwatch(lambda: synced.append(1)):
        pass
    assert synced == [1, 1]  # before the clocks start and before they are read


def test_split_timer_parts_skip_and_totals():
    timer = SplitTimer()
    for _ in range(4):
        with timer.measure("read"):
            time.sleep(0.002)
        with timer.measure("decode"):
            pass
    stats = timer.stats(skip=1)
    assert list(stats) == ["read", "decode"] and stats["read"].repeats == 3
    total = timer.total(skip=1)
    assert total.repeats == 3
    sums = [a + b for a, b in zip(stats["read"].samples_ms, stats["decode"].samples_ms, strict=True)]
    assert total.samples_ms == pytest.approx(sums)
    with timer.measure("read"):
        pass
    with pytest.raises(EvdepthInputError, match="same number of samples"):
        timer.total()


@dataclass
class _Row:
    name: str
    value: float
    note: str | None


def test_write_table_dataclasses_and_mappings(tmp_path):
    path = write_table([_Row("a", 0.1, None), _Row("b", 2.0, "x")], tmp_path / "out" / "rows.csv")
    with path.open(newline="") as f:
        assert list(csv.reader(f)) == [["name", "value", "note"], ["a", "0.1", ""], ["b", "2.0", "x"]]
    path = write_table([{"k": 1, "v": "s"}], tmp_path / "map.csv", columns=("v", "k"))
    assert path.read_text().splitlines() == ["v,k", "s,1"]
    assert write_table([], tmp_path / "empty.csv", columns=("k",)).read_text().strip() == "k"
    with pytest.raises(EvdepthInputError, match="columns"):
        write_table([], tmp_path / "none.csv")
    with pytest.raises(EvdepthInputError, match="dataclass instances or mappings"):
        write_table([("a", 1)], tmp_path / "tuple.csv")
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == [
        "empty.csv",
        "map.csv",
        "rows.csv",
    ]  # nothing half-written, no temporary files left behind


def test_machine_description_columns():
    assert cpu_model() and cpu_isa()


BARE_IMPORTS = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {"hydra", "omegaconf", "mlflow", "lightning", "pytorch_lightning"}:
            raise ImportError("not on the bare PyTorch box: " + name)
sys.meta_path.insert(0, Block())
sys.path.insert(0, sys.argv[1])
from checkout import import_from_checkout
import_from_checkout()
import gpu_check, gpu_speed_study
import evdepth.backends.kernel, evdepth.bench.study_config, evdepth.bench.synthetic_inputs
import evdepth.bench.machine
import evdepth.bench.records, evdepth.bench.study, evdepth.bench.summary, evdepth.bench.table
import evdepth.bench.timing, evdepth.bench.worker, evdepth.loss
"""


def test_gpu_scripts_import_without_hydra_mlflow_or_lightning():
    proc = subprocess.run(
        [sys.executable, "-c", BARE_IMPORTS, str(REPO / "jobs")], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal is for machines without CUDA")
def test_gpu_speed_study_without_cuda_refuses_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "gpu.csv"
    proc = subprocess.run(
        [sys.executable, str(REPO / "jobs" / "gpu_speed_study.py"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("gpu_speed_study: --devices cuda needs CUDA") and "--devices cpu" in line
    assert not out.exists()
