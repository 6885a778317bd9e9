"""Planning and running the speed study on tiny cases: one row per case and phase, memory method named."""

from __future__ import annotations

import pytest

from evdepth.bench.memory import MEMORY_METHODS
from evdepth.bench.phases import PHASES
from evdepth.bench.pipeline import PIPELINE_PHASES
from evdepth.bench.study import BenchCase, measure_case_isolated, plan_cases, run_study
from evdepth.bench.study_config import (
    CMStudyConfig,
    PipelineConfig,
    StudyConfig,
    study_config_from_dict,
    study_config_to_dict,
)
from evdepth.bench.timing import TimingPolicy
from evdepth.errors import EvdepthInputError

FAST = TimingPolicy(warmup=0, repeats=2, min_repeats=1, budget_s=1e-6)


def tiny(backends=("naive", "batched"), sizes=(1, 4), pipeline=False, isolate_cpu=False) -> StudyConfig:
    return StudyConfig(
        cm=CMStudyConfig(
            backend=backends,
            events_per_bin=sizes,
            device=("cpu", "cuda"),
            num_bins=3,
            height=24,
            width=24,
            max_flow=1.0,
            max_events_per_bin={"cpu": {"naive": 1}, "cuda": {}},
        ),
        pipeline=PipelineConfig(
            enabled=pipeline,
            backend=("batched",),
            events_per_bin=(20,),
            device=("cpu",),
            num_bins=2,
            height=48,
            width=48,
            base=1,
        ),
        timing=FAST,
        threads=1,
        isolate_cpu=isolate_cpu,
    )


def test_plan_applies_caps_and_skips_a_missing_gpu():
    import torch

    cases, skipped = plan_cases(tiny())
    cpu = [c for c in cases if c.device == "cpu"]
    assert cpu == [
        BenchCase("cm", "naive", "cpu", 1),
        BenchCase("cm", "batched", "cpu", 1),
        BenchCase("cm", "batched", "cpu", 4),
    ]
    reasons = {(c.backend, c.device, c.events_per_bin): why for c, why in skipped}
    assert "max_events_per_bin.cpu.naive = 1" in reasons[("naive", "cpu", 4)]
    if not torch.cuda.is_available():
        assert all(c.device == "cpu" for c in cases)
        assert "cuda" in reasons[("batched", "cuda", 4)]
    with pytest.raises(EvdepthInputError, match="backend"):
        plan_cases(tiny(backends=("fast",)))


@pytest.mark.slow
def test_one_row_per_case_and_phase_with_memory_method():
    result = run_study(tiny(pipeline=True), progress=lambda _: None)
    assert not result.failures
    keys = [(r.study, r.backend, r.device, r.events_per_bin, r.phase) for r in result.rows]
    assert len(keys) == len(set(keys))
    expected = {("cm", "naive", "cpu", 1, p) for p in PHASES if p not in ("warp", "splat")}
    expected |= {("cm", "batched", "cpu", n, p) for n in (1, 4) for p in PHASES}
    expected |= {("pipeline", "batched", "cpu", 20, p) for p in PIPELINE_PHASES}
    assert set(keys) == expected
    for r in result.rows:
        assert r.memory_method in MEMORY_METHODS and r.threads == 1
        assert r.median_ms > 0 and r.iqr_ms >= 0 and r.repeats >= 1
        assert (r.B, r.T) == ((1, 3) if r.study == "cm" else (1, 2))
        assert r.base == (
            3 if r.study == "cm" else 1
        )  # base = T for the op study, the training base otherwise
        if r.memory_method != "none":
            assert r.peak_mem_mb is not None and r.peak_mem_mb >= 0


def test_config_round_trip_and_single_values_from_overrides():
    config = tiny()
    assert study_config_from_dict(study_config_to_dict(config)) == config
    values = study_config_to_dict(config)
    values["backend"] = "kernel"  # what `-m bench.backend=batched,kernel` gives one job
    values["events_per_bin"] = 1000
    parsed = study_config_from_dict(values)
    assert parsed.cm.backend == ("kernel",) and parsed.cm.events_per_bin == (1000,)
    with pytest.raises(EvdepthInputError, match="unknown"):
        study_config_from_dict({**values, "bogus": 1})


@pytest.mark.slow
def test_isolated_case_runs_in_a_fresh_process():
    rows = measure_case_isolated(BenchCase("cm", "batched", "cpu", 4), tiny(isolate_cpu=True))
    assert [r.phase for r in rows] == list(PHASES)
    assert all(r.events_per_bin == 4 and r.H == 24 for r in rows)


def test_backend_timing_overrides_one_backend_and_survives_the_worker_round_trip():
    from dataclasses import replace

    config = replace(tiny(), backend_timing={"naive": {"warmup": 0, "min_repeats": 1, "repeats": 1}})
    assert config.timing_for("naive") == TimingPolicy(warmup=0, repeats=1, min_repeats=1, budget_s=1e-6)
    assert config.timing_for("batched") == FAST
    assert study_config_from_dict(study_config_to_dict(config)) == config
    with pytest.raises(EvdepthInputError, match="backend_timing.naive"):
        replace(tiny(), backend_timing={"naive": {"warm_up": 0}})
    with pytest.raises(EvdepthInputError, match="min_repeats"):
        replace(tiny(), backend_timing={"naive": {"min_repeats": 5}})  # above repeats = 2
    with pytest.raises(EvdepthInputError, match="mapping"):
        replace(tiny(), backend_timing={"naive": 3})
