"""Peak memory increase of one phase, on GPU from the CUDA caching allocator, on CPU from the process RSS.

Methods (the value of the CSV column ``memory_method``):

- ``cuda_max_memory_allocated``: ``torch.cuda.max_memory_allocated`` after ``reset_peak_memory_stats``,
  minus ``memory_allocated`` before the phase. Exact for tensors; excludes the allocator's cached-free
  blocks and memory that CUDA libraries allocate outside torch.
- ``cpu_vmhwm_reset``: Linux peak resident set size. Before the phase: garbage collection and
  ``malloc_trim(0)`` (glibc returns freed heap pages, so the baseline is what is really live), read
  ``VmRSS``, reset the high-water mark ``VmHWM`` to it by writing ``5`` to ``/proc/self/clear_refs``; after
  the phase: ``VmHWM`` minus the baseline. Counts everything the process touches (torch tensors, C++
  buffers, Python objects), page-granular. The study runs each CPU case in a fresh process, measuring
  memory before any timing, so earlier cases cannot pre-grow the heap.
- ``cpu_rss_polling``: fallback where ``clear_refs`` is not writable: ``VmRSS`` sampled by a background
  thread every ``poll_interval_s``; a lower bound of the true peak (short spikes can be missed).
- ``none``: neither is available (not Linux); the peak is not reported.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import re
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import torch

CUDA_METHOD = "cuda_max_memory_allocated"
CPU_HWM_METHOD = "cpu_vmhwm_reset"
CPU_POLL_METHOD = "cpu_rss_polling"
NO_METHOD = "none"
MEMORY_METHODS = (CUDA_METHOD, CPU_HWM_METHOD, CPU_POLL_METHOD, NO_METHOD)

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")
_MIB = 2.0**20


def _status_kib(field: str) -> int:
    match = re.search(rf"^{field}:\s+(\d+)\s+kB", _STATUS.read_text(), flags=re.MULTILINE)
    if match is None:
        raise OSError(f"{_STATUS} has no '{field}' line")
    return int(match.group(1))


def _malloc_trim() -> None:
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


def _can_reset_hwm() -> bool:
    try:
        _status_kib("VmHWM")
        _CLEAR_REFS.write_text("5")
    except OSError:
        return False
    return True


def cpu_memory_method() -> str:
    """The CPU method available in this process (see the module docstring)."""
    if _can_reset_hwm():
        return CPU_HWM_METHOD
    try:
        _status_kib("VmRSS")
    except OSError:
        return NO_METHOD
    return CPU_POLL_METHOD


def memory_method(device: torch.device | str) -> str:
    """The method :func:`peak_memory_increase_mb` uses for ``device``."""
    return CUDA_METHOD if torch.device(device).type == "cuda" else cpu_memory_method()


@dataclass
class PeakMemory:
    """The peak memory increase [MiB] of a block measured by :func:`peak_memory`; set when the block ends
    (None for method ``none``)."""

    mb: float | None = None


@contextlib.contextmanager
def peak_memory(device: torch.device | str, poll_interval_s: float = 1e-3) -> Iterator[PeakMemory]:
    """Measure the peak memory increase of the ``with`` block on ``device`` (module docstring).

    What the block creates and still holds at its end counts towards the peak (it is read before the
    block's names go out of scope).
    """
    device = torch.device(device)
    result = PeakMemory()
    gc.collect()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        before = torch.cuda.memory_allocated(device)
        torch.cuda.reset_peak_memory_stats(device)
        yield result
        torch.cuda.synchronize(device)
        result.mb = max(0.0, (torch.cuda.max_memory_allocated(device) - before) / _MIB)
        return
    method = cpu_memory_method()
    if method == NO_METHOD:
        yield result
        return
    _malloc_trim()
    before = _status_kib("VmRSS")
    if method == CPU_HWM_METHOD:
        _CLEAR_REFS.write_text("5")
        yield result
        peak = _status_kib("VmHWM")
    else:
        peak = before
        stop = threading.Event()

        def poll() -> None:
            nonlocal peak
            while not stop.is_set():
                peak = max(peak, _status_kib("VmRSS"))
                stop.wait(poll_interval_s)

        poller = threading.Thread(target=poll, daemon=True)
        poller.start()
        try:
            yield result
            peak = max(peak, _status_kib("VmRSS"))
        finally:
            stop.set()
            poller.join()
    result.mb = max(0, peak - before) / 1024.0


def peak_memory_increase_mb(
    run: Callable[[], object], device: torch.device | str, poll_interval_s: float = 1e-3
) -> float | None:
    """Run ``run()`` once and return its peak memory increase in MiB (None for method ``none``).

    The result of ``run`` is kept alive until the peak is read, so it counts towards the peak.
    """
    with peak_memory(device, poll_interval_s) as peak:
        result = run()
    del result
    return peak.mb


class MemoryPhases:
    """A phase timer (:mod:`evdepth.phase_timer`) that measures each phase's peak memory increase instead
    of its time: ``peaks[phase]`` [MiB] (the last block measured under that name)."""

    def __init__(self, device: torch.device | str) -> None:
        self.device = device
        self.peaks: dict[str, float | None] = {}

    @contextlib.contextmanager
    def measure(self, part: str) -> Iterator[None]:
        with peak_memory(self.device) as peak:
            yield
        self.peaks[part] = peak.mb
