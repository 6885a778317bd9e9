"""Wall-clock timing: one block (:func:`stopwatch`), repeated calls (:func:`time_call`, :func:`time_phase`),
named parts of repeated multi-part calls (:class:`SplitTimer`); median, interquartile range, CPU time."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from evdepth.checks import check_int


@dataclass(frozen=True)
class TimingStats:
    """Summary of the timed calls of one phase, in milliseconds."""

    median_ms: float
    iqr_ms: float  # 75th minus 25th percentile (numpy's linear interpolation)
    repeats: int
    samples_ms: tuple[float, ...]
    # Median CPU time of the process per call, all threads (time.process_time): what the call consumed,
    # much less sensitive than wall time to other processes on a shared machine.
    cpu_median_ms: float

    @property
    def min_ms(self) -> float:
        """The fastest call."""
        return min(self.samples_ms)

    @property
    def total_ms(self) -> float:
        """The sum of all timed calls."""
        return math.fsum(self.samples_ms)

    def percentile_ms(self, q: float, method: str = "linear") -> float:
        """The ``q``-th percentile (0..100) of the calls; ``method`` as in ``numpy.percentile`` ("nearest":
        the sample of rank ``round(q / 100 * (repeats - 1))``)."""
        return float(np.percentile(np.asarray(self.samples_ms, dtype=np.float64), q, method=method))


@dataclass
class Stopwatch:
    """Wall-clock and process CPU time (all threads) of one timed block, seconds; set when the block ends."""

    wall_s: float = math.nan
    cpu_s: float = math.nan


def _no_sync() -> None:
    return None


@contextlib.contextmanager
def stopwatch(sync: Callable[[], None] = _no_sync) -> Iterator[Stopwatch]:
    """Time the ``with`` block (``time.perf_counter`` and ``time.process_time``).

    ``sync`` (e.g. :func:`synchronizer` of a CUDA device) runs before the clocks start and before they are
    read, so asynchronous work queued in the block is charged to it. Nothing is recorded if the block raises.
    """
    watch = Stopwatch()
    sync()
    start, cpu_start = time.perf_counter(), time.process_time()
    yield watch
    sync()
    watch.wall_s, watch.cpu_s = time.perf_counter() - start, time.process_time() - cpu_start


@dataclass(frozen=True)
class TimingPolicy:
    """How a phase is timed.

    ``warmup`` untimed calls first (caches, allocator, lazy initialisation); then up to ``repeats`` timed
    calls, stopping early once ``budget_s`` seconds of timed calls have elapsed and at least
    ``min_repeats`` were made (so the slowest cases, e.g. the naive backend, stay affordable; the number
    actually made is reported).
    """

    warmup: int = 1
    repeats: int = 10
    min_repeats: int = 3
    budget_s: float = 30.0

    def __post_init__(self) -> None:
        from evdepth.errors import input_error

        if self.warmup < 0:
            raise input_error("TimingPolicy", "warmup", "an integer >= 0", self.warmup)
        if not 1 <= self.min_repeats <= self.repeats:
            raise input_error(
                "TimingPolicy",
                "min_repeats",
                f"an integer in [1, repeats = {self.repeats}]",
                self.min_repeats,
            )
        if not self.budget_s > 0:
            raise input_error("TimingPolicy", "budget_s", "a positive number of seconds", self.budget_s)


def synchronizer(device: torch.device | str) -> Callable[[], None]:
    """A function that waits for all queued work on ``device`` (a no-op on CPU)."""
    device = torch.device(device)
    if device.type == "cuda":
        return lambda: torch.cuda.synchronize(device)
    return _no_sync


def time_phase(
    run: Callable[[Any], object],
    setup: Callable[[], Any],
    policy: TimingPolicy,
    sync: Callable[[], None],
) -> TimingStats:
    """Time ``run(setup())``; ``setup`` (untimed) prepares a fresh state for every call.

    The device is synchronised after ``setup`` and after ``run``, so asynchronous GPU work is charged to
    the phase that queued it. Results of ``run`` are dropped before the next call.
    """
    for _ in range(policy.warmup):
        state = setup()
        sync()
        run(state)
        sync()
        del state
    samples: list[float] = []
    cpu_samples: list[float] = []
    spent = 0.0
    while len(samples) < policy.repeats and (len(samples) < policy.min_repeats or spent < policy.budget_s):
        state = setup()
        with stopwatch(sync) as watch:
            run(state)
        del state
        samples.append(watch.wall_s * 1e3)
        cpu_samples.append(watch.cpu_s * 1e3)
        spent += watch.wall_s
    return summarize(samples, cpu_samples)


def time_call(
    fn: Callable[[], object], repeats: int, warmup: int = 0, device: torch.device | str = "cpu"
) -> TimingStats:
    """Time ``repeats`` calls of ``fn()`` (at least one) after ``warmup`` untimed ones.

    On a CUDA ``device`` the wall time of a call is the GPU time between two CUDA events recorded before and
    after it (on the current stream; the device is synchronised before reading them), elsewhere
    ``time.perf_counter``; the CPU time is the process's (``time.process_time``) in both cases.
    """
    check_int("time_call", "repeats", repeats, low=1)
    device = torch.device(device)
    for _ in range(warmup):
        fn()
    samples: list[float] = []
    cpu_samples: list[float] = []
    for _ in range(repeats):
        if device.type == "cuda":
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            cpu_start = time.process_time()
            start.record()
            fn()
            end.record()
            torch.cuda.synchronize(device)
            samples.append(start.elapsed_time(end))
            cpu_samples.append((time.process_time() - cpu_start) * 1e3)
        else:
            with stopwatch() as watch:
                fn()
            samples.append(watch.wall_s * 1e3)
            cpu_samples.append(watch.cpu_s * 1e3)
    return summarize(samples, cpu_samples)


class SplitTimer:
    """Wall and CPU samples (ms) of the named parts of repeated multi-part calls, one sample per ``with``.

    For calls whose parts depend on each other or whose inputs change from call to call (a window read,
    then its frames; one batch after another): ``with timer.measure("read"): ...`` inside the caller's own
    loop, then :meth:`stats` per part and :meth:`total` per call. ``sync`` is :func:`stopwatch`'s. It is a
    phase timer of the learning step (:mod:`evdepth.phase_timer`).

    ``parts`` groups a caller's phases into coarser parts: ``{phase: part}`` (a phase not named is its own
    part); consecutive phases of the same part are timed as one sample of it (e.g. ``{"flow": "cm_loss"}``:
    the step's flow maps and CM loss as one ``cm_loss`` sample per step).
    """

    def __init__(self, sync: Callable[[], None] = _no_sync, parts: Mapping[str, str] | None = None) -> None:
        self._sync = sync
        self._parts = dict(parts or {})
        self._last: str | None = None  # the part measured last (grouped phases extend its sample)
        self._wall_ms: dict[str, list[float]] = {}
        self._cpu_ms: dict[str, list[float]] = {}

    @contextlib.contextmanager
    def measure(self, part: str) -> Iterator[None]:
        """Time the ``with`` block as one sample of ``part`` (or of its group, see the class docstring)."""
        grouped = part in self._parts or self._last in self._parts.values()
        part = self._parts.get(part, part)
        with stopwatch(self._sync) as watch:
            yield
        wall, cpu = self._wall_ms.setdefault(part, []), self._cpu_ms.setdefault(part, [])
        if grouped and self._last == part:
            wall[-1] += watch.wall_s * 1e3
            cpu[-1] += watch.cpu_s * 1e3
        else:
            wall.append(watch.wall_s * 1e3)
            cpu.append(watch.cpu_s * 1e3)
        self._last = part

    def stats(self, skip: int = 0) -> dict[str, TimingStats]:
        """Statistics of every part (in the order first measured), without each part's first ``skip``
        samples (warm-up calls)."""
        return {p: summarize(s[skip:], self._cpu_ms[p][skip:]) for p, s in self._wall_ms.items()}

    def total(self, skip: int = 0) -> TimingStats:
        """Statistics of the calls' totals: sample k is the sum of every part's sample k (so every part
        must have been measured equally often), without the first ``skip`` calls."""
        counts = {len(s) for s in self._wall_ms.values()}
        if len(counts) > 1:
            from evdepth.errors import input_error

            raise input_error("SplitTimer.total", "parts", "the same number of samples each", sorted(counts))
        wall = [math.fsum(call) for call in zip(*self._wall_ms.values(), strict=True)]
        cpu = [math.fsum(call) for call in zip(*self._cpu_ms.values(), strict=True)]
        return summarize(wall[skip:], cpu[skip:])


def summarize(samples_ms: list[float], cpu_samples_ms: list[float]) -> TimingStats:
    """Median and interquartile range of ``samples_ms`` (at least one), median of ``cpu_samples_ms``."""
    if not samples_ms:
        from evdepth.errors import input_error

        raise input_error("summarize", "samples_ms", "at least one timing sample", "none")
    a = np.asarray(samples_ms, dtype=np.float64)
    q25, q50, q75 = np.percentile(a, [25, 50, 75])
    if len(cpu_samples_ms) != len(a):
        from evdepth.errors import input_error

        raise input_error(
            "summarize", "cpu_samples_ms", f"{len(a)} samples like samples_ms", len(cpu_samples_ms)
        )
    return TimingStats(
        median_ms=float(q50),
        iqr_ms=float(q75 - q25),
        repeats=len(a),
        samples_ms=tuple(float(s) for s in a),
        cpu_median_ms=float(np.median(np.asarray(cpu_samples_ms, dtype=np.float64))),
    )
