"""Plan and run the speed study: cases, per-case measurement (in this process or a fresh one), rows.

A case is (study, backend, device, events per bin). The CM study (``study = "cm"``) measures every phase of
:mod:`evdepth.bench.phases`, the pipeline study (``"pipeline"``) every phase of
:mod:`evdepth.bench.pipeline`. For each case, in this order: a tiny warm-up call (1 event per bin; loads or
JIT-builds the kernel, starts thread pools), one memory measurement per phase, then the timing of every
phase (:class:`~evdepth.bench.timing.TimingPolicy`).

CPU cases run by default in a fresh process each (``python -m evdepth.bench.worker``), so that the RSS-based
memory figures of one case are not distorted by the heap a previous case left behind.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from evdepth.atomic import atomic_path
from evdepth.backends import BACKEND_NAMES
from evdepth.bench.machine import available_cpus, device_name, kernel_build_isa, machine_description
from evdepth.bench.memory import NO_METHOD, memory_method, peak_memory_increase_mb
from evdepth.bench.phases import phases_for
from evdepth.bench.pipeline import learning_step_memory, pipeline_step, time_learning_steps
from evdepth.bench.records import Measurement
from evdepth.bench.study_config import StudyConfig, study_config_from_dict, study_config_to_dict
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
from evdepth.bench.timing import synchronizer, time_phase
from evdepth.checks import check_int
from evdepth.errors import input_error
from evdepth.phase_timer import NO_TIMER

STUDIES: tuple[str, ...] = ("cm", "pipeline")
DEVICES: tuple[str, ...] = ("cpu", "cuda")
#: Events per bin of the warm-up call that precedes every case.
WARMUP_EVENTS_PER_BIN = 1


@dataclass(frozen=True)
class BenchCase:
    """One measured configuration; every phase of it becomes one CSV row."""

    study: str
    backend: str
    device: str
    events_per_bin: int


@dataclass(frozen=True)
class CaseFailure:
    """A case that could not be measured, with the reason (reported, never silently dropped)."""

    case: BenchCase
    reason: str


@dataclass
class StudyResult:
    """The rows of all measured cases, the cases skipped by the caps or a missing device, and failures."""

    rows: list[Measurement]
    skipped: list[tuple[BenchCase, str]]
    failures: list[CaseFailure]


def cuda_unavailable_reason() -> str | None:
    """None if a CUDA device is usable by torch here, else why not."""
    if torch.version.cuda is None:
        return f"torch {torch.__version__} is a CPU-only build"
    if not torch.cuda.is_available():
        return "no CUDA device is visible"
    return None


def _check_names(values: Sequence[str], allowed: Sequence[str], field: str) -> None:
    for v in values:
        if v not in allowed:
            raise input_error("bench", field, f"values in {list(allowed)}", repr(v))


def plan_cases(config: StudyConfig) -> tuple[list[BenchCase], list[tuple[BenchCase, str]]]:
    """All cases of ``config`` in run order, and those skipped (with the reason)."""
    cm, pipe = config.cm, config.pipeline
    _check_names(cm.backend, BACKEND_NAMES, "backend")
    _check_names(cm.device, DEVICES, "device")
    _check_names(pipe.backend, BACKEND_NAMES, "pipeline.backend")
    _check_names(pipe.device, DEVICES, "pipeline.device")
    for n in (*cm.events_per_bin, *pipe.events_per_bin):
        check_int("bench", "events_per_bin", n, low=1, expected="integers >= 1")
    no_cuda = cuda_unavailable_reason()
    planned: list[BenchCase] = []
    skipped: list[tuple[BenchCase, str]] = []

    def add(case: BenchCase) -> None:
        if case.device == "cuda" and no_cuda is not None:
            skipped.append((case, f"cuda: {no_cuda}"))
            return
        if case.study == "cm":
            cap = cm.max_events_per_bin.get(case.device, {}).get(case.backend)
            if cap is not None and case.events_per_bin > cap:
                skipped.append((case, f"above max_events_per_bin.{case.device}.{case.backend} = {cap}"))
                return
        planned.append(case)

    for device in cm.device:
        for backend in cm.backend:
            for n in sorted(cm.events_per_bin):
                add(BenchCase("cm", backend, device, n))
    if pipe.enabled:
        for device in pipe.device:
            for backend in pipe.backend:
                for n in sorted(pipe.events_per_bin):
                    add(BenchCase("pipeline", backend, device, n))
    return planned, skipped


def _threads(config: StudyConfig) -> int:
    threads = available_cpus() if config.threads is None else config.threads
    return check_int("bench", "threads", threads, low=1, expected="an integer >= 1 or null (all CPUs)")


def _row(
    case: BenchCase, config: StudyConfig, phase: str, stats, peak: float | None, method: str, threads: int
) -> Measurement:
    if case.study == "cm":
        c = config.cm
        geometry = dict(
            B=c.batch_size,
            T=c.num_bins,
            H=c.height,
            W=c.width,
            base=c.resolved_base,
            padding_fraction=c.padding_fraction,
            max_flow=c.max_flow,
            seed=c.seed,
        )
    else:
        c = config.pipeline
        # max_flow 0: the pipeline's flows are the network's, not random ones.
        geometry = dict(
            B=c.batch_size,
            T=c.num_bins,
            H=c.height,
            W=c.width,
            base=c.base,
            padding_fraction=c.padding_fraction,
            max_flow=0.0,
            seed=c.seed,
        )
    return Measurement(
        study=case.study,
        backend=case.backend,
        device=case.device,
        events_per_bin=case.events_per_bin,
        phase=phase,
        median_ms=stats.median_ms,
        cpu_ms=stats.cpu_median_ms,
        iqr_ms=stats.iqr_ms,
        repeats=stats.repeats,
        peak_mem_mb=peak,
        memory_method=method if peak is not None else NO_METHOD,
        threads=threads,
        machine=machine_description(),
        torch_version=torch.__version__,
        device_name=device_name(case.device),
        **geometry,
        kernel_isa=kernel_build_isa(case.device) if case.backend == "kernel" else "",
    )


def _cm_inputs(config: StudyConfig, events_per_bin: int, device: str):
    c = config.cm
    return synthetic_cm_inputs(
        events_per_bin,
        batch_size=c.batch_size,
        num_bins=c.num_bins,
        height=c.height,
        width=c.width,
        base=c.base,
        padding_fraction=c.padding_fraction,
        max_flow=c.max_flow,
        flow_grid=c.flow_grid,
        seed=c.seed,
        device=device,
    )


def measure_case(case: BenchCase, config: StudyConfig) -> list[Measurement]:
    """Measure every phase of ``case`` in this process; one :class:`Measurement` per phase."""
    threads = _threads(config)
    torch.set_num_threads(threads)
    method = memory_method(case.device)
    rows = []
    if case.study == "cm":
        for phase in phases_for(
            case.backend, _cm_inputs(config, WARMUP_EVENTS_PER_BIN, case.device), config.cm.motion
        ):
            phase.run(phase.setup())
        phases = phases_for(
            case.backend, _cm_inputs(config, case.events_per_bin, case.device), config.cm.motion
        )
        peaks = {}
        for phase in phases:
            state = phase.setup()
            peaks[phase.name] = peak_memory_increase_mb(lambda p=phase, s=state: p.run(s), case.device)
            del state
        sync = synchronizer(case.device)
        for phase in phases:
            stats = time_phase(phase.run, phase.setup, config.timing_for(case.backend), sync)
            rows.append(_row(case, config, phase.name, stats, peaks[phase.name], method, threads))
        return rows
    if case.study == "pipeline":
        pipeline_step(case.backend, WARMUP_EVENTS_PER_BIN, case.device, config.pipeline)(NO_TIMER)
        step = pipeline_step(case.backend, case.events_per_bin, case.device, config.pipeline)
        peaks = learning_step_memory(step, case.device)
        stats = time_learning_steps(step, config.timing_for(case.backend), case.device)
        return [_row(case, config, name, s, peaks[name], method, threads) for name, s in stats.items()]
    raise input_error("bench", "study", f"one of {list(STUDIES)}", repr(case.study))


def default_worker_command() -> list[str]:
    """The command of a fresh measuring process (spec and output paths are appended)."""
    return [sys.executable, "-m", "evdepth.bench.worker"]


def measure_case_isolated(
    case: BenchCase, config: StudyConfig, worker_command: Sequence[str] | None = None
) -> list[Measurement]:
    """Measure ``case`` in a fresh process; raises ``RuntimeError`` with the process's stderr on failure."""
    command = list(worker_command or default_worker_command())
    with tempfile.TemporaryDirectory(prefix="evdepth-bench-") as tmp:
        spec, out = Path(tmp) / "spec.json", Path(tmp) / "rows.json"
        spec.write_text(json.dumps({"case": asdict(case), "config": study_config_to_dict(config)}))
        try:
            proc = subprocess.run(
                [*command, str(spec), str(out)],
                capture_output=True,
                text=True,
                timeout=config.case_timeout_s,
                env=os.environ.copy(),
            )
        except subprocess.TimeoutExpired:
            raise RuntimeError(
                f"the measuring process exceeded case_timeout_s = {config.case_timeout_s}"
            ) from None
        if proc.returncode != 0 or not out.is_file():
            tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-15:]
            raise RuntimeError(f"the measuring process exited with {proc.returncode}: " + "\n".join(tail))
        return [Measurement(**r) for r in json.loads(out.read_text())]


def run_worker(spec_path: str, out_path: str) -> None:
    """Entry point of a measuring process: read the case and config, measure, write the rows (atomic)."""
    spec = json.loads(Path(spec_path).read_text())
    rows = measure_case(BenchCase(**spec["case"]), study_config_from_dict(spec["config"]))
    with atomic_path(out_path) as tmp:
        tmp.write_text(json.dumps([asdict(r) for r in rows]))


def run_study(
    config: StudyConfig,
    progress: Callable[[str], None] = print,
    worker_command: Sequence[str] | None = None,
    on_case_done: Callable[[list[Measurement]], None] | None = None,
) -> StudyResult:
    """Plan and measure every case of ``config``; a failing case is recorded and the study goes on.

    ``on_case_done(rows)`` is called with all rows so far after every measured case (e.g. to keep a partial
    CSV on disk, so that an interrupted study loses at most the running case).
    """
    cases, skipped = plan_cases(config)
    for case, reason in skipped:
        progress(f"skip {case.study} {case.backend} {case.device} {case.events_per_bin} ev/bin: {reason}")
    rows: list[Measurement] = []
    failures: list[CaseFailure] = []
    for k, case in enumerate(cases, start=1):
        progress(f"[{k}/{len(cases)}] {case.study} {case.backend} {case.device} {case.events_per_bin} ev/bin")
        isolate = config.isolate_cpu if case.device == "cpu" else config.isolate_cuda
        try:
            case_rows = (
                measure_case_isolated(case, config, worker_command) if isolate else measure_case(case, config)
            )
        except (RuntimeError, OSError, MemoryError) as exc:
            failures.append(CaseFailure(case, str(exc)))
            progress(f"  FAILED: {exc}")
            if case.device == "cuda":
                torch.cuda.empty_cache()  # an out-of-memory case must not starve the next one
            continue
        for r in case_rows:
            progress(
                f"  {r.phase:<12} {r.median_ms:12.3f} ms (IQR {r.iqr_ms:.3f}, n={r.repeats})  "
                f"peak {'-' if r.peak_mem_mb is None else f'{r.peak_mem_mb:.1f} MiB'}"
            )
        rows.extend(case_rows)
        if on_case_done is not None:
            on_case_done(rows)
    return StudyResult(rows=rows, skipped=skipped, failures=failures)
