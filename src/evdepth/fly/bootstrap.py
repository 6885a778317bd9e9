"""Paired bootstrap intervals of the ratio of two flight modes' intervention statistics.

Flight i of a study flies the arena of seed ``seed + i`` in every mode, so two modes' flights come in pairs
(matched by seed). One resample draws n flight seeds with replacement (n: the paired flights) and computes the
statistic of each mode over the same drawn flights, then their ratio ``numerator / denominator``; the
interval is the percentile interval of the resampled ratios (``inverted_cdf``: an order statistic, no
interpolation, so that an infinite ratio stays infinite). Statistics (per mode, over the drawn flights):

- ``median_m``: the median distance between interventions [m] of all their interventions (undefined
  without any intervention);
- ``per_intervention_m``: autonomous distance [m] flown per intervention (``inf`` without any).

A resample in which either mode's statistic is undefined (or both are 0 or both infinite) gives no ratio:
it is left out and counted in ``undefined``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from evdepth.checks import check_int, check_number
from evdepth.errors import input_error
from evdepth.fly.flight import FlightRecord

STATISTICS = ("median_m", "per_intervention_m")


@dataclass(frozen=True)
class BootstrapConfig:
    """``report.bootstrap`` of ``conf/fly.yaml``: ``resamples``, ``confidence`` (e.g. 0.95), ``seed``."""

    resamples: int = 2000
    confidence: float = 0.95
    seed: int = 0

    def __post_init__(self) -> None:
        check_int("report.bootstrap.resamples", "resamples", self.resamples, low=1)
        check_number("report.bootstrap.confidence", "confidence", self.confidence, low=0, high=1)
        check_int("report.bootstrap.seed", "seed", self.seed, low=0)


@dataclass(frozen=True)
class FlightStats:
    """What one flight contributes: its ``distances`` between interventions [m] and ``autonomous`` [m]."""

    seed: int
    distances: tuple[float, ...]
    autonomous: float

    @classmethod
    def of(cls, record: FlightRecord) -> FlightStats:
        return cls(
            int(record.seed), tuple(s.distance for s in record.interventions), record.autonomous_distance
        )


@dataclass(frozen=True)
class RatioInterval:
    """``ratio``: the statistic's ratio on all paired flights (None if undefined); ``low``, ``high``: its
    bootstrap interval at ``confidence`` (None if no resample gave a ratio); ``flights``: pairs used;
    ``undefined``: resamples without a ratio."""

    statistic: str
    ratio: float | None
    low: float | None
    high: float | None
    confidence: float
    flights: int
    resamples: int
    undefined: int

    def as_dict(self) -> dict:
        return asdict(self)

    def above_one(self) -> bool:
        """Whether the whole interval lies above 1."""
        return self.low is not None and self.low > 1


def statistic(flights: Sequence[FlightStats], name: str) -> float | None:
    """The statistic ``name`` (:data:`STATISTICS`) over ``flights`` (module docstring)."""
    distances = [d for f in flights for d in f.distances]
    if name == "median_m":
        return float(np.median(distances)) if distances else None
    if name == "per_intervention_m":
        autonomous = float(sum(f.autonomous for f in flights))
        return autonomous / len(distances) if distances else math.inf
    raise input_error("bootstrap", "statistic", f"one of {STATISTICS}", name)


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or (a == 0 and b == 0) or (math.isinf(a) and math.isinf(b)):
        return None
    if b == 0:
        return math.inf
    return a / b


def paired(numerator: Sequence[FlightRecord], denominator: Sequence[FlightRecord]) -> list[tuple]:
    """The (numerator, denominator) :class:`FlightStats` pairs of the flights both modes flew (by seed),
    in seed order."""
    by_seed = {int(r.seed): FlightStats.of(r) for r in denominator}
    return [
        (FlightStats.of(r), by_seed[int(r.seed)])
        for r in sorted(numerator, key=lambda r: r.seed)
        if int(r.seed) in by_seed
    ]


def ratio_interval(
    pairs: Sequence[tuple[FlightStats, FlightStats]], name: str, cfg: BootstrapConfig
) -> RatioInterval:
    """The paired bootstrap interval of ``statistic(numerator) / statistic(denominator)`` (module
    docstring) over ``pairs``; resample k draws ``rng.integers(0, n, n)`` of ``default_rng(cfg.seed)``."""
    n = len(pairs)
    if n == 0:
        raise input_error("bootstrap", "flights", "at least one flight flown by both modes", "none")
    top, bottom = [p[0] for p in pairs], [p[1] for p in pairs]
    point = _ratio(statistic(top, name), statistic(bottom, name))
    rng = np.random.default_rng(cfg.seed)
    ratios = []
    for _ in range(cfg.resamples):
        drawn = rng.integers(0, n, n)
        value = _ratio(statistic([top[i] for i in drawn], name), statistic([bottom[i] for i in drawn], name))
        if value is not None:
            ratios.append(value)
    low = high = None
    if ratios:
        tail = (1 - cfg.confidence) / 2
        low, high = (float(v) for v in np.quantile(ratios, [tail, 1 - tail], method="inverted_cdf"))
    return RatioInterval(
        name, point, low, high, cfg.confidence, n, cfg.resamples, cfg.resamples - len(ratios)
    )


def mode_ratios(
    records_by_mode: dict[str, Sequence[FlightRecord]],
    comparisons: Sequence[tuple[str, str]],
    cfg: BootstrapConfig,
) -> dict[str, dict[str, RatioInterval]]:
    """``{"a/b": {statistic: RatioInterval}}`` for each (a, b) of ``comparisons`` whose modes both flew."""
    out = {}
    for a, b in comparisons:
        if a in records_by_mode and b in records_by_mode:
            pairs = paired(records_by_mode[a], records_by_mode[b])
            if pairs:
                out[f"{a}/{b}"] = {name: ratio_interval(pairs, name, cfg) for name in STATISTICS}
    return out
