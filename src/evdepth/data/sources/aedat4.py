"""iniVation AEDAT 4.0 reader (DVXplorer, DAVIS; the paper's drone camera), decoded by the registry
package ``aedat`` (neuromorphicsystems: LZ4/zstd packets and flatbuffers, in Rust).

One ``.aedat4`` file (``dataset.path``) is one recording. Its event stream (the only one, or
``dataset.stream_id``) gives the sensor size; each packet is a structured array ``t`` (uint64 µs),
``x``, ``y`` (uint16 column, row), ``on`` (bool: True = positive). Times become seconds since the
first event, ``(t − t0) · 1e-6`` (t0 [µs] in the provenance), so float64 keeps sub-µs precision.

The camera (calibration YAML or DV XML, else an assumed ideal pinhole with a warning), the crop, the
subsampling and the output size follow :mod:`evdepth.data.sources.sensor` (the size comes from the file's
event stream). Events are read in chunks of ``dataset.chunk_events``; a first pass over the file finds the
time span and checks the timestamps.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import aedat
import numpy as np

from evdepth.checks import check_int
from evdepth.data.sources.recording import MICROSECONDS_PER_SECOND, EventChunk, Recording, check_event_times
from evdepth.data.sources.sensor import camera_model, sensor_camera, validate_sensor_config
from evdepth.errors import input_error


@dataclass(frozen=True)
class EventStreamInfo:
    """The event stream of a file: ``stream_id``, sensor ``width`` × ``height`` [px], ``n_events``, first and
    last timestamps [µs]."""

    stream_id: int
    width: int
    height: int
    n_events: int
    t_first_us: int
    t_last_us: int


def _decoder(path: Path) -> aedat.Decoder:
    if not path.is_file():
        raise input_error(str(path), "dataset.path", "an existing AEDAT 4.0 recording", "no such file")
    try:
        return aedat.Decoder(str(path))
    except (OSError, RuntimeError, ValueError) as error:
        raise input_error(str(path), "file", "a readable AEDAT 4.0 file", str(error)) from None


def _event_stream(path: Path, decoder: aedat.Decoder, stream_id: int | None) -> tuple[int, int, int]:
    streams = {i: s for i, s in decoder.id_to_stream().items() if s.get("type") == "events"}
    if stream_id is None and len(streams) == 1:
        stream_id = next(iter(streams))
    if stream_id not in streams:
        expected = f"an event stream id among {sorted(streams)} (dataset.stream_id)"
        raise input_error(str(path), "stream_id", expected, stream_id)
    return stream_id, int(streams[stream_id]["width"]), int(streams[stream_id]["height"])


def _packets(path: Path, stream_id: int | None) -> Iterator[tuple[int, int, int, np.ndarray]]:
    """(stream_id, width, height, events) of each event packet of the chosen stream, in file order."""
    decoder = _decoder(path)
    stream, width, height = _event_stream(path, decoder, stream_id)
    try:
        for packet in decoder:
            if packet["stream_id"] == stream and "events" in packet:
                yield stream, width, height, packet["events"]
    except (OSError, RuntimeError, ValueError) as error:
        raise input_error(str(path), "packets", "complete AEDAT 4.0 packets", str(error)) from None


def scan_events(path: Path, stream_id: int | None) -> EventStreamInfo:
    """One pass over the event packets: count, time span, and a clear error where time goes backwards."""
    path = Path(path)
    n, first, last, chosen, size = 0, None, None, None, (0, 0)
    for stream, width, height, events in _packets(path, stream_id):
        chosen, size = stream, (width, height)
        if not len(events):
            continue
        t = events["t"].astype(np.int64)
        check_event_times(str(path), t, last, n)
        first = int(t[0]) if first is None else first
        last, n = int(t[-1]), n + len(t)
    if n == 0:
        raise input_error(str(path), "events", "at least one event in the event stream", "none")
    return EventStreamInfo(chosen, size[0], size[1], n, first, last)


def iter_events(path: Path, stream_id: int, chunk_events: int, t0_us: int) -> Iterator[EventChunk]:
    """The events of the stream as :class:`EventChunk` values of about ``chunk_events`` events (whole
    packets; a chunk is yielded once it holds at least that many), t = (t − ``t0_us``) · 1e-6 s."""
    pending: list[np.ndarray] = []
    held = 0
    for _, _, _, events in _packets(Path(path), stream_id):
        if len(events):
            pending.append(events)
            held += len(events)
        if held >= chunk_events:
            yield _chunk(pending, t0_us)
            pending, held = [], 0
    if pending:
        yield _chunk(pending, t0_us)


def _chunk(packets: list[np.ndarray], t0_us: int) -> EventChunk:
    events = np.concatenate(packets)
    return EventChunk(
        t=(events["t"].astype(np.int64) - t0_us).astype(np.float64) / MICROSECONDS_PER_SECOND,
        x=events["x"].astype(np.int64),
        y=events["y"].astype(np.int64),
        p=np.where(events["on"], 1, -1).astype(np.int8),
    )


def validate(cfg: dict) -> None:
    """Check a ``dataset=aedat4`` config before decoding: the single-sensor keys
    (:func:`~evdepth.data.sources.sensor.validate_sensor_config`), ``chunk_events`` >= 1, ``stream_id``."""
    validate_sensor_config(cfg, "an .aedat4 recording")
    check_int("dataset.chunk_events", "chunk_events", cfg.get("chunk_events"), low=1)
    check_int("dataset.stream_id", "stream_id", cfg.get("stream_id"), low=0, allow_none=True)


def recording(cfg: dict) -> Recording:
    """The :class:`Recording` of the ``.aedat4`` file ``dataset.path``, from its first to its last event, its
    output size from the sensor, crop and subsample (:func:`~evdepth.data.sources.sensor.sensor_camera`)."""
    validate(cfg)
    path = Path(cfg["path"])
    info = scan_events(path, cfg.get("stream_id"))
    sensor = sensor_camera(cfg, camera_model(cfg, info.width, info.height))
    chunk_events = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return iter_events(path, info.stream_id, chunk_events, info.t_first_us)

    return Recording(
        name=path.stem,
        camera=sensor.camera,
        t_start=0.0,
        t_end=(info.t_last_us - info.t_first_us + 1) / MICROSECONDS_PER_SECOND,
        events=events,
        events_source=str(path),
        provenance={
            "source": "aedat4",
            "file": str(path),
            "stream_id": info.stream_id,
            "n_events": info.n_events,
            "t0_us": info.t_first_us,
            **sensor.provenance(cfg),
        },
    )


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """The one (``dataset.split``, :class:`Recording`) pair of the recording ``dataset.path``."""
    return [(cfg["split"], recording(cfg))]
