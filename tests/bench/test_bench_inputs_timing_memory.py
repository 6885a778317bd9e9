"""The speed study's building blocks: synthetic inputs, timing statistics, peak-memory measurement."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evdepth.backends.bilinear import inside
from evdepth.bench.memory import CPU_HWM_METHOD, memory_method, peak_memory_increase_mb
from evdepth.bench.synthetic_inputs import PADDING_POSITION, num_padding, synthetic_cm_inputs
from evdepth.bench.timing import TimingPolicy, summarize, time_phase
from evdepth.errors import EvdepthInputError


def test_synthetic_inputs_layout_padding_and_flows():
    inp = synthetic_cm_inputs(
        50, batch_size=2, num_bins=3, height=20, width=30, padding_fraction=0.1, max_flow=1.5, seed=3
    )
    e = inp.events
    assert len(e) == 2 * 3 * 50 and inp.num_padding_per_bin == 5 and inp.base == 3
    counts = torch.bincount(e.batch * 3 + e.bin, minlength=6)
    assert counts.tolist() == [50] * 6
    is_in = inside(e.xy[:, 0], e.xy[:, 1], 20, 30)
    # Exactly the last 5 slots of every bin are padding, placed outside the image.
    per_bin = is_in.reshape(6, 50)
    assert per_bin[:, :45].all() and not per_bin[:, 45:].any()
    assert (e.xy[~is_in] == PADDING_POSITION).all()
    assert ((e.z >= e.bin) & (e.z <= e.bin + 1)).all()
    assert set(e.p.unique().tolist()) == {-1.0, 1.0}
    assert inp.flows.shape == (2, 3, 2, 20, 30) and inp.flows.requires_grad
    assert inp.flows.abs().max() <= 1.5 + 1e-6 and inp.flows.abs().max() > 0.5
    again = synthetic_cm_inputs(50, batch_size=2, num_bins=3, height=20, width=30, max_flow=1.5, seed=3)
    assert torch.equal(again.events.xy, e.xy) and torch.equal(again.flows, inp.flows)


def test_padding_count_and_bad_arguments():
    assert num_padding(1, 0.1) == 0 and num_padding(10, 0.1) == 1 and num_padding(1_000_000, 0.1) == 100_000
    with pytest.raises(EvdepthInputError, match="padding_fraction"):
        synthetic_cm_inputs(10, padding_fraction=1.0)
    with pytest.raises(EvdepthInputError, match="events_per_bin"):
        synthetic_cm_inputs(0)


def test_summarize_median_and_iqr_match_numpy():
    samples = [5.0, 1.0, 100.0, 3.0, 2.0, 4.0]
    stats = summarize(samples, [1.0] * 5 + [9.0])
    q25, q75 = np.percentile(samples, [25, 75])
    assert stats.median_ms == pytest.approx(3.5) and stats.iqr_ms == pytest.approx(q75 - q25)
    assert stats.repeats == 6 and stats.cpu_median_ms == pytest.approx(1.0)
    with pytest.raises(EvdepthInputError, match="cpu_samples_ms"):
        summarize(samples, [1.0])


def test_time_phase_warmup_repeats_and_fresh_setup():
    calls = {"setup": 0, "run": 0}

    def setup():
        calls["setup"] += 1
        return calls["setup"]

    seen = []

    def run(state):
        calls["run"] += 1
        seen.append(state)

    stats = time_phase(
        run, setup, TimingPolicy(warmup=2, repeats=4, min_repeats=1, budget_s=100.0), lambda: None
    )
    assert stats.repeats == 4 and calls == {"setup": 6, "run": 6}
    assert seen == [1, 2, 3, 4, 5, 6]  # every call got its own fresh state
    # The budget stops the repeats early, but never below min_repeats.
    stats = time_phase(
        run, setup, TimingPolicy(warmup=0, repeats=50, min_repeats=3, budget_s=1e-9), lambda: None
    )
    assert stats.repeats == 3


def test_cpu_peak_memory_sees_a_known_allocation():
    if memory_method("cpu") != CPU_HWM_METHOD:
        pytest.skip("/proc/self/clear_refs is not writable here")
    size_mib = 64

    def allocate():
        t = torch.ones(size_mib * 2**20 // 4, dtype=torch.float32)  # touched: resident
        return t

    peak = peak_memory_increase_mb(allocate, "cpu")
    assert size_mib * 0.95 <= peak <= size_mib * 1.5
    assert peak_memory_increase_mb(lambda: None, "cpu") < 8


def test_cpu_time_counts_work_not_waiting():
    import time

    def busy(_):
        end = time.process_time() + 0.02
        while time.process_time() < end:
            pass

    policy = TimingPolicy(warmup=0, repeats=3, min_repeats=3, budget_s=100.0)
    working = time_phase(busy, lambda: None, policy, lambda: None)
    waiting = time_phase(lambda _: time.sleep(0.02), lambda: None, policy, lambda: None)
    assert working.cpu_median_ms >= 19.0
    assert waiting.median_ms >= 19.0 and waiting.cpu_median_ms < 5.0
