"""Prophesee RAW reader (EVT 2.0, EVT 2.1, EVT 3.0; Metavision / OpenEB ``.raw`` files), decoded by registry
packages: ``evt3`` (Rust) for EVT 3.0, ``faery`` (neuromorphicsystems, Rust) for EVT 2.0 / 2.1 (the choice:
docs/design.md §9.5).

One ``.raw`` file (``dataset.path``) is one recording. Its ASCII header (lines ``% key value`` up to
``% end``) gives the format, ``% evt 2.0|2.1|3.0`` or ``% format EVT2|EVT21|EVT3;height=H;width=W``, and the
sensor size (the ``format`` line's ``width`` / ``height``, else ``% geometry WxH``). The data after it are
little-endian words (4 bytes in EVT 2.x, 2 in EVT 3.0), so a file whose data is not a whole number of words
is truncated (an error naming the byte offset; the decoders would drop the partial word silently). The
decoders unroll the formats' time wrap (EVT 3.0: 24 bits, every 16.8 s; EVT 2.0: 34 bits), and a timestamp
that goes backwards in the file comes out either as it is (``evt3``: an error naming the event) or as a wrap,
a forward jump of 16.8 s or 4.8 h: a step above ``dataset.max_time_gap_s`` is refused as such.

Events: ``t`` integer µs, ``x`` column, ``y`` row, polarity 1 = ON (positive). Times become seconds since
the first event, ``(t − t0) · 1e-6`` (t0 [µs] in the provenance). A first pass over the file counts the
events, finds the span and checks the times; the second streams :class:`EventChunk` values of about
``dataset.chunk_events`` events. The camera (``dataset.calibration``: the YAML or DV XML the AEDAT4 reader
takes, else an assumed pinhole), crop, subsample and output size follow :mod:`evdepth.data.sources.sensor`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import evt3
import numpy as np
from faery.extension import evt

from evdepth.checks import check_int, check_positive
from evdepth.data.sources.recording import (
    MICROSECONDS_PER_SECOND,
    EventChunk,
    Recording,
    check_event_times,
    chunk_from_batches,
)
from evdepth.data.sources.sensor import camera_model, sensor_camera, validate_sensor_config
from evdepth.errors import input_error

#: The formats read: the header's name -> (decoder version, bytes per word).
FORMATS = {
    "2.0": ("evt2", 4),
    "EVT2": ("evt2", 4),
    "2.1": ("evt2.1", 4),
    "EVT21": ("evt2.1", 4),
    "3.0": ("evt3", 2),
    "EVT3": ("evt3", 2),
}
#: The longest header read before a file is called headerless [bytes].
MAX_HEADER_BYTES = 1 << 20
#: Bytes handed to the EVT 3.0 decoder per batch, per event of ``dataset.chunk_events``.
EVT3_BYTES_PER_EVENT = 2


@dataclass(frozen=True)
class RawHeader:
    """The header of a RAW file: ``version`` (``evt2``, ``evt2.1`` or ``evt3``), sensor ``width`` × ``height``
    [px], the byte offset ``data_offset`` of the first word, ``word_bytes``, and the header ``fields``."""

    version: str
    width: int
    height: int
    data_offset: int
    word_bytes: int
    fields: dict[str, str]


def read_header(path: Path) -> RawHeader:
    """The header of the RAW file ``path`` (module docstring); errors name the file and what is missing."""
    source = str(path)
    if not path.is_file():
        raise input_error(source, "dataset.path", "an existing Prophesee RAW file", "no such file")
    with open(path, "rb") as f:
        head = f.read(MAX_HEADER_BYTES)
    if not head.startswith(b"%"):
        expected = "a Prophesee RAW file, starting with an ASCII '% ' header"
        raise input_error(source, "header", expected, f"first bytes {head[:16]!r}")
    fields: dict[str, str] = {}
    offset = 0
    while offset < len(head) and head[offset : offset + 1] == b"%":
        end = head.find(b"\n", offset)
        if end < 0:
            raise input_error(source, "header", "header lines ending with a newline", f"byte {offset}")
        line = head[offset:end].decode("ascii", errors="replace").rstrip("\r")
        offset = end + 1
        key, _, value = line[1:].strip().partition(" ")
        if key == "end":
            break
        fields.setdefault(key, value.strip())
    fmt = fields.get("format", "")
    name, _, options = fmt.partition(";")
    name = name.strip() or fields.get("evt", "")
    if not name:
        raise input_error(source, "header", "a '% evt' or '% format' line naming the EVT format", "none")
    if name not in FORMATS:
        expected = f"an EVT format this reader decodes ({', '.join(sorted(FORMATS))})"
        raise input_error(source, "header 'format'", expected, repr(name))
    size = dict(o.split("=", 1) for o in options.split(";") if "=" in o)
    width, height = size.get("width"), size.get("height")
    if (width is None or height is None) and "geometry" in fields:
        width, _, height = fields["geometry"].partition("x")
    try:
        width, height = int(width), int(height)
    except (TypeError, ValueError):
        expected = "the sensor size ('% format ...;height=H;width=W' or '% geometry WxH')"
        raise input_error(source, "header", expected, fields) from None
    version, word_bytes = FORMATS[name]
    return RawHeader(version, width, height, offset, word_bytes, fields)


def _check_words(path: Path, header: RawHeader) -> None:
    data = path.stat().st_size - header.data_offset
    if data % header.word_bytes:
        whole = header.data_offset + data // header.word_bytes * header.word_bytes
        expected = f"whole {header.word_bytes}-byte {header.version} words after the header"
        found = f"{data % header.word_bytes} trailing bytes at byte offset {whole} (a truncated file)"
        raise input_error(str(path), "data", expected, found)


def _batches(path: Path, header: RawHeader, chunk_events: int) -> Iterator[tuple[np.ndarray, ...]]:
    """(t [µs] uint64, x, y, on bool) arrays of the file's CD events, in decoder batches, in file order."""
    try:
        if header.version == "evt3":
            for batch in evt3.decode_file_batches(str(path), batch_bytes=chunk_events * EVT3_BYTES_PER_EVENT):
                yield batch.t, batch.x, batch.y, batch.p.astype(bool)
        else:
            with evt.Decoder(str(path), (header.width, header.height), header.version) as decoder:
                for packet in decoder:
                    if "events" in packet:
                        events = packet["events"]
                        yield events["t"], events["x"], events["y"], events["on"]
    except (OSError, RuntimeError, ValueError) as error:
        raise input_error(str(path), "data", f"complete {header.version} data", str(error)) from None


@dataclass(frozen=True)
class RawScan:
    """What one pass over a RAW file found: ``n_events``, the first and last timestamps [µs]."""

    n_events: int
    t_first_us: int
    t_last_us: int


def scan_events(path: Path, header: RawHeader, chunk_events: int, max_gap_us: int) -> RawScan:
    """One pass over the events: count, time span, and a clear error where time goes backwards, jumps or
    an event lies off the sensor."""
    n, first, last = 0, None, None
    source = str(path)
    for t, x, y, _ in _batches(path, header, chunk_events):
        if not len(t):
            continue
        t = t.astype(np.int64)
        check_event_times(source, t, last, n, max_gap_us)
        for name, values, size in (("x", x, header.width), ("y", y, header.height)):
            bad = values >= size
            if np.any(bad):
                i = int(np.argmax(bad))
                expected = f"pixels on the {header.width} x {header.height} sensor of the header"
                raise input_error(source, f"events.{name}", expected, f"{int(values[i])} at event {n + i}")
        first = int(t[0]) if first is None else first
        last, n = int(t[-1]), n + len(t)
    if n == 0:
        raise input_error(source, "events", "at least one CD event", "none")
    return RawScan(n, first, last)


def iter_events(path: Path, header: RawHeader, chunk_events: int, t0_us: int) -> Iterator[EventChunk]:
    """The events as :class:`EventChunk` values of ``chunk_events`` to 2 ``chunk_events`` events (the last one
    smaller), t = (t − ``t0_us``) · 1e-6 s, p = ±1."""
    pending: list[tuple[np.ndarray, ...]] = []
    held = 0
    for batch in _batches(path, header, chunk_events):
        for start in range(0, len(batch[0]), chunk_events):  # a decoder batch larger than a chunk is split
            pending.append(tuple(column[start : start + chunk_events] for column in batch))
            held += len(pending[-1][0])
            if held >= chunk_events:
                yield chunk_from_batches(pending, t0_us)
                pending, held = [], 0
    if pending:
        yield chunk_from_batches(pending, t0_us)


def validate(cfg: dict) -> None:
    """Check a ``dataset=prophesee`` config before decoding: the single-sensor keys
    (:func:`~evdepth.data.sources.sensor.validate_sensor_config`), ``chunk_events`` >= 1,
    ``max_time_gap_s`` > 0."""
    validate_sensor_config(cfg, "a Prophesee .raw recording")
    check_int("dataset.chunk_events", "chunk_events", cfg.get("chunk_events"), low=1)
    check_positive("dataset.max_time_gap_s", "max_time_gap_s", cfg.get("max_time_gap_s"))


def recording(cfg: dict) -> Recording:
    """The :class:`Recording` of the RAW file ``dataset.path``, from its first to its last event."""
    validate(cfg)
    path = Path(cfg["path"])
    header = read_header(path)
    _check_words(path, header)
    max_gap_us = round(cfg["max_time_gap_s"] * MICROSECONDS_PER_SECOND)
    scan = scan_events(path, header, cfg["chunk_events"], max_gap_us)
    sensor = sensor_camera(cfg, camera_model(cfg, header.width, header.height))
    chunk_events = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return iter_events(path, header, chunk_events, scan.t_first_us)

    return Recording(
        name=path.stem,
        camera=sensor.camera,
        t_start=0.0,
        t_end=(scan.t_last_us - scan.t_first_us + 1) / MICROSECONDS_PER_SECOND,
        events=events,
        events_source=str(path),
        provenance={
            "source": "prophesee",
            "file": str(path),
            "format": header.version,
            "header": header.fields,
            "n_events": scan.n_events,
            "t0_us": scan.t_first_us,
            **sensor.provenance(cfg),
        },
    )


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """The one (``dataset.split``, :class:`Recording`) pair of the recording ``dataset.path``."""
    return [(cfg["split"], recording(cfg))]
