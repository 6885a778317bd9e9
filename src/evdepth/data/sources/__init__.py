"""Real-data sources: readers of recorded datasets and their conversion into the sequence format.

Each reader module of :data:`SOURCES` (imported lazily, so a missing optional decoder only matters for its
own kind) defines ``recordings(cfg: dict) -> list[tuple[str, Recording]]``: the (split, recording) pairs of
a resolved ``dataset`` config given as a plain dict, and optionally ``validate(cfg: dict) -> None`` (a clear
error for a bad config before any file is read). :func:`~evdepth.data.sources.convert.convert_recording`
streams a :class:`~evdepth.data.sources.recording.Recording` into one sequence file; the dataset store's
converter (:mod:`evdepth.data.converted`) does that once per recording (docs/design.md §9.4).
"""

from __future__ import annotations

import importlib
from types import ModuleType

from evdepth.errors import input_error

#: Dataset kind -> reader module.
SOURCES: dict[str, str] = {
    "mvsec": "evdepth.data.sources.mvsec",
    "dsec": "evdepth.data.sources.dsec",
    "uzh_fpv": "evdepth.data.sources.uzh_fpv",
    "aedat4": "evdepth.data.sources.aedat4",
    "prophesee": "evdepth.data.sources.prophesee",
    "rosbag": "evdepth.data.sources.rosbag",
}


def reader_module(kind: str) -> ModuleType:
    """The reader module of dataset ``kind`` (a clear error for an unknown kind)."""
    if kind not in SOURCES:
        raise input_error("dataset.kind", "kind", f"one of {sorted(SOURCES)} (real-data sources)", repr(kind))
    return importlib.import_module(SOURCES[kind])
