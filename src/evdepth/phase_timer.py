"""The optional phase timer of the learning step: anything with ``measure(phase)``, a context manager.

:class:`~evdepth.bench.timing.SplitTimer` is one (the benchmarks time the step's phases with it);
:data:`NO_TIMER` times nothing (the schedules).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Protocol


class PhaseTimer(Protocol):
    """Times the ``with`` block of one named phase."""

    def measure(self, part: str) -> contextlib.AbstractContextManager[None]: ...


class _NoTimer:
    """A :class:`PhaseTimer` that times nothing."""

    @contextlib.contextmanager
    def measure(self, part: str) -> Iterator[None]:
        yield


#: The phase timer of a step nobody times.
NO_TIMER: PhaseTimer = _NoTimer()
