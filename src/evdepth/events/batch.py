"""Collate loss windows of binned events into the flat ragged layout of the CM op (docs/design.md §3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN, is_empty_bin, normalised_time
from evdepth.events.types import Events


@dataclass
class EventBatch:
    """The events of B loss windows of T bins each, flat and unpadded (docs/design.md §3).

    N is the total number of kept events (events of empty bins are excluded):

    - ``xy`` (N, 2) float: pixel coordinates (x = column, y = row);
    - ``z`` (N,) float: bin time ``z = i + tau`` in [i, i+1] (bin units);
    - ``bin`` (N,) int64: the event's bin index i in [0, T);
    - ``p`` (N,) float: polarity -1 or +1;
    - ``batch`` (N,) int64: the event's window index in [0, B).

    Events are ordered by window, then bin, then time.
    """

    xy: torch.Tensor
    z: torch.Tensor
    bin: torch.Tensor
    p: torch.Tensor
    batch: torch.Tensor
    B: int
    T: int

    def __post_init__(self) -> None:
        n = int(self.z.shape[0])
        expected = {"xy": (n, 2), "z": (n,), "bin": (n,), "p": (n,), "batch": (n,)}
        for name, shape in expected.items():
            found = tuple(getattr(self, name).shape)
            if found != shape:
                raise input_error("EventBatch", name, f"shape {shape}", found)
        for name in ("bin", "batch"):
            if getattr(self, name).dtype != torch.int64:
                raise input_error("EventBatch", name, "dtype torch.int64", getattr(self, name).dtype)

    def __len__(self) -> int:
        return int(self.z.shape[0])

    def to(self, device: torch.device | str) -> EventBatch:
        """A copy with every tensor on ``device``."""
        return EventBatch(
            xy=self.xy.to(device),
            z=self.z.to(device),
            bin=self.bin.to(device),
            p=self.p.to(device),
            batch=self.batch.to(device),
            B=self.B,
            T=self.T,
        )

    def cm_args(self, dtype: torch.dtype | None = None) -> tuple[torch.Tensor, ...]:
        """``(xy, z, bin, p, batch)``, the event arguments of ``warp_splat`` / ``rsat`` (docs/design.md §3),
        with float tensors cast to ``dtype`` (that of the flows) when given."""
        if dtype is None:
            return self.xy, self.z, self.bin, self.p, self.batch
        return self.xy.to(dtype), self.z.to(dtype), self.bin, self.p.to(dtype), self.batch

    def counts(self) -> torch.Tensor:
        """(B, T) int64 number of events per window and bin."""
        flat = self.batch * self.T + self.bin
        return torch.bincount(flat, minlength=self.B * self.T).reshape(self.B, self.T)


def collate_events(
    windows: Sequence[Sequence[Events]],
    min_events: int = MIN_EVENTS_PER_BIN,
    dtype: torch.dtype = torch.float32,
) -> EventBatch:
    """Flatten B windows of T bins into one :class:`EventBatch`.

    Args:
        windows: ``windows[b][i]`` is the raw events of bin i of window b (t in seconds, sorted);
            every window has the same number of bins T >= 1.
        min_events: empty-bin threshold; the events of empty bins (:func:`is_empty_bin`) are
            excluded (docs/design.md §2). Every event of every other bin is kept, with no padding.
        dtype: floating dtype of ``xy``, ``z`` and ``p``. ``z`` is computed in float64 first.

    Raises:
        EvdepthInputError: no windows, windows of different T, a bin that is not an Events value,
            mismatched event array lengths, unsorted times, polarity other than +-1.
    """
    if not dtype.is_floating_point:
        raise input_error("collate_events", "dtype", "a floating torch dtype", dtype)
    windows = [list(w) for w in windows]
    if not windows:
        raise input_error("collate_events", "windows", "at least one window", "none")
    T = len(windows[0])
    if T < 1:
        raise input_error("collate_events", "windows[0]", "at least one bin", "0 bins")
    xy, z, bins, p, batch = [], [], [], [], []
    for b, window in enumerate(windows):
        if len(window) != T:
            raise input_error(
                "collate_events", f"windows[{b}]", f"{T} bins like windows[0]", f"{len(window)} bins"
            )
        for i, ev in enumerate(window):
            field = f"windows[{b}][{i}]"
            if not isinstance(ev, Events):
                raise input_error("collate_events", field, "an Events value", type(ev).__name__)
            n = len(ev)
            for name in ("x", "y", "p"):
                if getattr(ev, name).shape != (n,):
                    raise input_error(
                        "collate_events", f"{field}.{name}", f"shape ({n},) like 't'", getattr(ev, name).shape
                    )
            if is_empty_bin(ev.t, min_events):
                continue
            if not np.all(np.abs(ev.p) == 1):
                raise input_error(
                    "collate_events",
                    f"{field}.p",
                    "polarity -1 or +1",
                    f"value {int(ev.p[np.abs(ev.p) != 1][0])}",
                )
            xy.append(np.stack([ev.x, ev.y], axis=1))
            z.append(i + normalised_time(ev.t))
            p.append(ev.p)
            bins.append(np.full(n, i, dtype=np.int64))
            batch.append(np.full(n, b, dtype=np.int64))
    if not z:
        return EventBatch(
            xy=torch.zeros(0, 2, dtype=dtype),
            z=torch.zeros(0, dtype=dtype),
            bin=torch.zeros(0, dtype=torch.int64),
            p=torch.zeros(0, dtype=dtype),
            batch=torch.zeros(0, dtype=torch.int64),
            B=len(windows),
            T=T,
        )
    return EventBatch(
        xy=_as_tensor(np.concatenate(xy), dtype),
        z=_as_tensor(np.concatenate(z), dtype),
        bin=torch.from_numpy(np.concatenate(bins)),
        p=_as_tensor(np.concatenate(p), dtype),
        batch=torch.from_numpy(np.concatenate(batch)),
        B=len(windows),
        T=T,
    )


_NUMPY_DTYPES = {torch.float16: np.float16, torch.float32: np.float32, torch.float64: np.float64}


def _as_tensor(a: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    # Casting in numpy, then sharing the memory, avoids a torch cast of a fresh tensor, which on a
    # busy multi-threaded CPU costs more than the whole collation (docs/benchmarks.md).
    if dtype in _NUMPY_DTYPES:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=_NUMPY_DTYPES[dtype]))
    return torch.from_numpy(a).to(dtype)
