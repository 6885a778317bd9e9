"""The Prophesee RAW decoders on PyPI compared: correctness against the events written and decode speed.

Writes an EVT 2.0 and an EVT 3.0 file of ``--events`` random events on a 1280 x 720 sensor (times sorted over
``--span-us``, crossing EVT 3.0's 24-bit wrap), word by word per the formats' public specification
(vectorised here: EVT 2.0 ``EVT_TIME_HIGH`` + CD words; EVT 3.0 ``EVT_TIME_HIGH`` / ``EVT_TIME_LOW`` /
``EVT_ADDR_Y`` on change and one ``EVT_ADDR_X`` per event), then decodes each file with every candidate
importable in this interpreter (``faery``, ``evt3``, ``expelliarmus``, ``evlib``), best of ``--repeats``, and
checks every event (t, x, y, polarity) against the events written.

Usage::

    python jobs/bench_raw_decoders.py --out outputs/bench_raw_decoders.csv
    # evlib needs polars / pyarrow / pandera: run it from a venv of its own, appending rows
    /tmp/evlib_venv/bin/python jobs/bench_raw_decoders.py --candidates evlib --out outputs/bench_evlib.csv

Writes a CSV: decoder, version, format, events, seconds, events_per_s, correct, streams (the API decodes
in bounded batches rather than the whole file at once).
"""

from __future__ import annotations

import argparse
import csv
import importlib.metadata
import tempfile
import time
from pathlib import Path

import numpy as np

COLUMNS = ("decoder", "version", "format", "events", "seconds", "events_per_s", "correct", "streams")
WIDTH, HEIGHT = 1280, 720
EVT3_WRAP = 1 << 24


def header(fmt: str) -> bytes:
    evt = {"EVT2": "2.0", "EVT3": "3.0"}[fmt]
    lines = [
        f"% evt {evt}",
        f"% format {fmt};height={HEIGHT};width={WIDTH}",
        f"% geometry {WIDTH}x{HEIGHT}",
        "% end",
    ]
    return ("\n".join(lines) + "\n").encode()


def interleave(words_per_event: list[tuple[np.ndarray, np.ndarray]], n: int, dtype: str) -> np.ndarray:
    """Words in order: for each event, the (mask, word) pairs in the order given (mask: emitted or not)."""
    counts = sum(mask.astype(np.int64) for mask, _ in words_per_event)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.empty(int(counts.sum()), dtype=dtype)
    offset = np.zeros(n, dtype=np.int64)
    for mask, word in words_per_event:
        out[(start + offset)[mask]] = word[mask]
        offset += mask
    return out


def encode_evt2(t, x, y, p) -> bytes:
    high = t >> 6
    change = np.concatenate([[True], high[1:] != high[:-1]])
    time_high = (0x8 << 28) | (high & 0x0FFFFFFF)
    cd = (p << 28) | ((t & 0x3F) << 22) | (x << 11) | y
    always = np.ones(len(t), dtype=bool)
    return interleave([(change, time_high), (always, cd)], len(t), "<u4").tobytes()


def encode_evt3(t, x, y, p) -> bytes:
    wrapped = t % EVT3_WRAP
    high, low = wrapped >> 12, wrapped & 0xFFF
    first = np.zeros(len(t), dtype=bool)
    first[0] = True
    high_change = first | np.concatenate([[False], high[1:] != high[:-1]])
    low_change = high_change | np.concatenate([[False], low[1:] != low[:-1]])
    y_change = first | np.concatenate([[False], y[1:] != y[:-1]])
    always = np.ones(len(t), dtype=bool)
    words = [
        (high_change, (0x8 << 12) | high),
        (low_change, (0x6 << 12) | low),
        (y_change, y),
        (always, (0x2 << 12) | (p << 11) | x),
    ]
    return interleave(words, len(t), "<u2").tobytes()


def decode_faery(path: Path, fmt: str):
    from faery.extension import evt

    version = {"EVT2": "evt2", "EVT3": "evt3"}[fmt]
    parts = []
    with evt.Decoder(str(path), (WIDTH, HEIGHT), version) as decoder:
        for packet in decoder:
            if "events" in packet:
                e = packet["events"]
                parts.append((e["t"], e["x"], e["y"], e["on"]))
    return [np.concatenate(c) for c in zip(*parts, strict=True)]


def decode_evt3(path: Path, fmt: str):
    import evt3

    if fmt != "EVT3":
        return None
    parts = [(b.t, b.x, b.y, b.p) for b in evt3.decode_file_batches(str(path))]
    return [np.concatenate(c) for c in zip(*parts, strict=True)]


def decode_expelliarmus(path: Path, fmt: str):
    import expelliarmus

    events = expelliarmus.Wizard(encoding=fmt.lower(), fpath=str(path)).read()
    return [events["t"], events["x"], events["y"], events["p"]]


def decode_evlib(path: Path, fmt: str):
    import evlib

    df = evlib.load_events(str(path), sort=False).collect()
    return [
        df["t"].dt.total_microseconds().to_numpy(),
        df["x"].to_numpy(),
        df["y"].to_numpy(),
        df["polarity"].to_numpy() > 0,
    ]


CANDIDATES = {
    "faery": (decode_faery, True),
    "evt3": (decode_evt3, True),
    "expelliarmus": (decode_expelliarmus, True),
    "evlib": (decode_evlib, False),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--events", type=int, default=5_000_000)
    ap.add_argument("--span-us", type=int, default=20_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--candidates", nargs="+", default=list(CANDIDATES))
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_raw_decoders.csv"))
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(EVT3_WRAP - args.span_us // 2, EVT3_WRAP + args.span_us // 2, args.events))
    x, y, p = (
        rng.integers(0, WIDTH, args.events),
        rng.integers(0, HEIGHT, args.events),
        rng.integers(0, 2, args.events),
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for fmt, encode in (("EVT2", encode_evt2), ("EVT3", encode_evt3)):
            files[fmt] = Path(tmp) / f"bench_{fmt}.raw"
            files[fmt].write_bytes(header(fmt) + encode(t, x, y, p))
        for name in args.candidates:
            decode, streams = CANDIDATES[name]
            try:
                version = importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                print(f"{name}: not installed here, skipped")
                continue
            for fmt, path in files.items():
                best, out = np.inf, None
                for _ in range(args.repeats):
                    started = time.perf_counter()
                    out = decode(path, fmt)
                    best = min(best, time.perf_counter() - started)
                if out is None:
                    continue
                correct = len(out[0]) == len(t) and all(
                    np.array_equal(np.asarray(a).astype(np.int64), b)
                    for a, b in zip(out, (t, x, y, p), strict=True)
                )
                row = {
                    "decoder": name,
                    "version": version,
                    "format": fmt,
                    "events": args.events,
                    "seconds": round(best, 4),
                    "events_per_s": round(args.events / best),
                    "correct": correct,
                    "streams": streams,
                }
                print(row)
                rows.append(row)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
