"""A continuous event stream: the loss windows of a list of sequence files, in time order (docs/design.md §7).

The online schedule learns on it (:mod:`evdepth.train.online`). The stream has a fixed order — no
shuffling, no augmentation — so the number of windows delivered is its position (:meth:`EventStream.position`)
and a resumed stream built with ``start`` continues exactly at the next window.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import IterableDataset

from evdepth.checks import check_int
from evdepth.data.clips import read_clip
from evdepth.data.datamodule import ClipBatch, collate_clips
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN


@dataclass
class StreamWindow:
    """One loss window of the stream: ``batch`` (B = 1, L = T), its origin, whether a sequence starts."""

    batch: ClipBatch
    sequence: int
    index: int
    first: bool

    def to(self, device: torch.device | str) -> StreamWindow:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["batch"] = self.batch.to(device)
        return StreamWindow(**values)


@dataclass(frozen=True)
class StreamPosition:
    """Where window number ``window`` (0-based, in stream order) of an :class:`EventStream` lies:
    pass ``pass_index``, file ``sequence`` of the list, window ``index`` of that file (its bins
    ``index·T … (index + 1)·T − 1``)."""

    window: int
    pass_index: int
    sequence: int
    index: int


class EventStream(IterableDataset):
    """The windows of T bins of ``files``, file after file, in time order (``passes`` times over the list).

    The last ``n_bins % T`` bins of each file are not part of any window. ``max_windows`` (if given)
    ends the stream early (counted from the stream's beginning). ``start`` skips the stream's first
    ``start`` windows without reading them: a resumed stream continues at window ``start``.
    """

    def __init__(
        self,
        files: Sequence[str | os.PathLike],
        window: int,
        min_events: int = MIN_EVENTS_PER_BIN,
        passes: int = 1,
        max_windows: int | None = None,
        start: int = 0,
    ) -> None:
        if not files:
            raise input_error("schedule.stream", "files", "at least one sequence file", "none")
        passes = check_int("schedule.stream", "passes", passes, low=1)
        self.files = [str(f) for f in files]
        self.window, self.min_events, self.passes, self.max_windows = window, min_events, passes, max_windows
        self.n_bins = []
        for path in self.files:
            with SequenceFile(path) as sf:
                if sf.n_bins < window:
                    raise input_error(path, "bins", f"at least window={window} bins", sf.n_bins)
                self.n_bins.append(sf.n_bins)
        start = check_int(
            "schedule.stream", "start", start, low=0, high=self.total_windows
        )  # the windows of this stream (sequences, passes, max_windows)
        self.start = start

    @property
    def total_windows(self) -> int:
        """Windows of the whole stream (all passes, ``max_windows`` applied), with those before ``start``."""
        n = self.passes * sum(n // self.window for n in self.n_bins)
        return n if self.max_windows is None else min(n, self.max_windows)

    def __len__(self) -> int:
        return self.total_windows - self.start

    def position(self, window: int) -> StreamPosition:
        """The pass, file and window in the file of stream window ``window`` (0-based)."""
        per_file = [n // self.window for n in self.n_bins]
        pass_index, rest = divmod(window, sum(per_file))
        for sequence, count in enumerate(per_file):
            if rest < count:
                return StreamPosition(window, pass_index, sequence, rest)
            rest -= count
        raise AssertionError("unreachable: rest < sum(per_file)")

    def layout(self) -> dict[str, Any]:
        """What identifies the stream for a resume: file names, their bins, T and passes."""
        return {
            "files": [Path(f).name for f in self.files],
            "n_bins": list(self.n_bins),
            "window": self.window,
            "passes": self.passes,
        }

    def check_layout(self, layout: dict[str, Any], source: str) -> None:
        """A clear error (naming ``source``, the checkpoint) if ``layout`` is not this stream's."""
        mine = self.layout()
        for key, value in mine.items():
            if layout.get(key) != value:
                raise input_error(
                    source,
                    f"online.stream.{key}",
                    f"the configured stream's {key} {value!r} (resume with the stream the run started with)",
                    repr(layout.get(key)),
                )

    def __iter__(self) -> Iterator[StreamWindow]:
        T = self.window
        if self.start >= self.total_windows:
            return
        first = self.position(self.start)
        produced = self.start
        for pass_index in range(first.pass_index, self.passes):
            for s, path in enumerate(self.files):
                if (pass_index, s) < (first.pass_index, first.sequence):
                    continue
                begin = first.index if (pass_index, s) == (first.pass_index, first.sequence) else 0
                with SequenceFile(path) as sf:
                    for w in range(begin, sf.n_bins // T):
                        if produced == self.total_windows:
                            return
                        clip = read_clip(sf, w * T, (w + 1) * T, min_events=self.min_events)
                        yield StreamWindow(collate_clips([clip], T, self.min_events), s, w, w == 0)
                        produced += 1


def first_item(items: list[StreamWindow]) -> StreamWindow:
    """DataLoader collate for a stream (batch size 1): the window itself."""
    return items[0]
