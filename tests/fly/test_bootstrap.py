"""Paired bootstrap intervals of mode ratios on known data (no flight is flown)."""

import math

import numpy as np
import pytest

from evdepth.fly.bootstrap import BootstrapConfig, FlightStats, mode_ratios, ratio_interval
from evdepth.fly.flight import ENDED_BY_END, ENDED_BY_INTERVENTION, FlightRecord, Segment


def record(mode, seed, distances, tail=0.0):
    """A flight whose segments are interventions after ``distances`` [m], then ``tail`` m to the end."""
    segments = [Segment(d, 0.0, 1.0, ENDED_BY_INTERVENTION, (0.0, 0.0), "wall") for d in distances]
    segments.append(Segment(tail, 1.0, 2.0, ENDED_BY_END, (0.0, 0.0)))
    n = np.zeros(1)
    return FlightRecord(mode, seed, n, n, n, n.astype(bool), n, segments, 0, 1.0)


def test_constant_per_flight_ratio_has_a_degenerate_interval():
    """A's distances are 2x B's in every flight: every paired resample's ratio is exactly 2, while the
    flights themselves differ by 10x (an unpaired bootstrap would be wide)."""
    rng = np.random.default_rng(1)
    b = [record("b", s, rng.uniform(0.1, 1.0, 3) * 10.0 ** (s % 2), tail=0.3 * s) for s in range(8)]
    a = [record("a", r.seed, [2 * s.distance for s in r.interventions], tail=0.6 * r.seed) for r in b]
    ratios = mode_ratios({"a": a, "b": b}, [("a", "b")], BootstrapConfig(resamples=300))["a/b"]
    for interval in ratios.values():
        assert interval.ratio == pytest.approx(2.0)
        assert interval.low == pytest.approx(2.0) and interval.high == pytest.approx(2.0)
        assert interval.flights == 8 and interval.undefined == 0 and interval.above_one()


def test_matches_an_independent_percentile_bootstrap():
    rng = np.random.default_rng(7)
    n = 12
    a_d = [rng.exponential(2.0, rng.integers(1, 5)) for _ in range(n)]
    b_d = [rng.exponential(1.0, rng.integers(1, 5)) for _ in range(n)]
    a_auto, b_auto = rng.uniform(5, 10, n), rng.uniform(5, 10, n)
    pairs = [
        (FlightStats(i, tuple(a_d[i]), a_auto[i]), FlightStats(i, tuple(b_d[i]), b_auto[i])) for i in range(n)
    ]
    cfg = BootstrapConfig(resamples=500, confidence=0.9, seed=3)
    # Independently: resample flight indices (the same draws for both modes), pool, ratio, percentiles.
    draws = np.random.default_rng(3).integers(0, n, size=(500, n))
    med = [
        np.median(np.concatenate([a_d[i] for i in k])) / np.median(np.concatenate([b_d[i] for i in k]))
        for k in draws
    ]
    per = [
        (a_auto[k].sum() / sum(len(a_d[i]) for i in k)) / (b_auto[k].sum() / sum(len(b_d[i]) for i in k))
        for k in draws
    ]
    for name, values in (("median_m", med), ("per_intervention_m", per)):
        got = ratio_interval(pairs, name, cfg)
        values = np.sort(values)
        # inverted_cdf: the order statistics ceil(0.05 * 500) = 25th and ceil(0.95 * 500) = 475th.
        assert got.low == pytest.approx(values[24]) and got.high == pytest.approx(values[474])
        assert got.low < got.ratio < got.high


def test_flights_without_interventions():
    """No intervention in the denominator's flights: per intervention infinite (ratio 0), median undefined."""
    a = [record("a", s, [1.0, 2.0], tail=1.0) for s in range(4)]
    b = [record("b", s, [], tail=5.0) for s in range(4)]
    cfg = BootstrapConfig(resamples=50)
    per = ratio_interval(
        [(FlightStats.of(x), FlightStats.of(y)) for x, y in zip(a, b, strict=True)], "per_intervention_m", cfg
    )
    assert per.ratio == 0.0 and per.low == 0.0 and per.high == 0.0
    med = ratio_interval(
        [(FlightStats.of(x), FlightStats.of(y)) for x, y in zip(a, b, strict=True)], "median_m", cfg
    )
    assert med.ratio is None and med.low is None and med.undefined == 50
    inverse = ratio_interval(
        [(FlightStats.of(y), FlightStats.of(x)) for x, y in zip(a, b, strict=True)], "per_intervention_m", cfg
    )
    assert math.isinf(inverse.ratio) and inverse.above_one()


def test_only_flights_both_modes_flew_are_paired():
    a = [record("a", s, [1.0]) for s in (0, 1, 2)]
    b = [record("b", s, [0.5]) for s in (1, 2, 3)]
    ratios = mode_ratios({"a": a, "b": b}, [("a", "b"), ("a", "c")], BootstrapConfig(resamples=20))
    assert list(ratios) == ["a/b"] and ratios["a/b"]["median_m"].flights == 2
