"""Prophesee EVT 2.0 / EVT 3.0 words written and read per the formats' public specification, independently of
any decoder package: the tests' files and their reference decode.

EVT 2.0: little-endian 32-bit words, the type in bits 31..28. ``CD_OFF`` (0x0) / ``CD_ON`` (0x1): bits 27..22
the 6 low bits of the time [µs], 21..11 x, 10..0 y. ``EVT_TIME_HIGH`` (0x8): bits 27..0 the time's bits 33..6.
``EXT_TRIGGER`` (0xA) and ``OTHERS`` (0xE) carry no CD event.

EVT 3.0: little-endian 16-bit words, the type in bits 15..12. ``EVT_ADDR_Y`` (0x0): y in 10..0.
``EVT_ADDR_X`` (0x2): polarity bit 11, x in 10..0, one event. ``VECT_BASE_X`` (0x3): polarity bit 11, the base
x in 10..0. ``VECT_12`` (0x4) / ``VECT_8`` (0x5): a 12 / 8 bit mask of events at base x + i, then base x
advances by 12 / 8. ``EVT_TIME_LOW`` (0x6) / ``EVT_TIME_HIGH`` (0x8): bits 11..0 / 23..12 of the 24-bit time
[µs], which wraps every 2**24 µs (a decoder adds 2**24 when the high part goes back). ``EXT_TRIGGER`` (0xA),
``OTHERS`` (0xE), ``CONTINUED_4`` (0x7) and ``CONTINUED_12`` (0xF) carry no CD event.

The header: ASCII lines ``% key value`` ending with ``% end``.
"""

from __future__ import annotations

import numpy as np

EVT3_WRAP = 1 << 24
EVT2_TIME_LOW_BITS = 6


def header(version: str, width: int, height: int) -> bytes:
    """A Metavision 4 style header: ``% evt``, ``% format`` with the size, ``% geometry``, ``% end``."""
    fmt = {"2.0": "EVT2", "3.0": "EVT3"}[version]
    lines = [
        "% camera_integrator_name Prophesee",
        "% date 2024-05-01 10:00:00",
        f"% evt {version}",
        f"% format {fmt};height={height};width={width}",
        f"% geometry {width}x{height}",
        "% end",
    ]
    return ("\n".join(lines) + "\n").encode("ascii")


def random_events(rng: np.random.Generator, n: int, width: int, height: int, t0: int = 0, span: int = 50_000):
    """``n`` events (t [µs] sorted from ``t0``, x, y, p in {0, 1}) with runs of same-time same-row events."""
    t = np.sort(rng.integers(t0, t0 + span, n)).astype(np.int64)
    x = rng.integers(0, width, n).astype(np.int64)
    y = rng.integers(0, height, n).astype(np.int64)
    p = rng.integers(0, 2, n).astype(np.int64)
    # Make runs: some events repeat the previous time and row at x + 1 (VECT words in EVT 3.0).
    for i in range(1, n):
        if rng.random() < 0.4 and x[i - 1] + 1 < width:
            t[i], y[i], x[i], p[i] = t[i - 1], y[i - 1], x[i - 1] + 1, p[i - 1]
    return t, x, y, p


def encode_evt2(t, x, y, p) -> bytes:
    """EVT 2.0 words of events sorted by t (a TIME_HIGH word whenever the high bits change)."""
    words, high = [], None
    for ti, xi, yi, pi in zip(t, x, y, p, strict=True):
        if ti >> EVT2_TIME_LOW_BITS != high:
            high = int(ti) >> EVT2_TIME_LOW_BITS
            words.append((0x8 << 28) | (high & 0x0FFFFFFF))
        low = int(ti) & 0x3F
        words.append((int(pi) << 28) | (low << 22) | (int(xi) << 11) | int(yi))
        if len(words) % 97 == 0:  # an EXT_TRIGGER word now and then: no CD event
            words.append((0xA << 28) | (1 << 8))
    return np.asarray(words, dtype="<u4").tobytes()


def encode_evt3(t, x, y, p) -> bytes:
    """EVT 3.0 words of events sorted by t: TIME_HIGH / TIME_LOW on change, ADDR_Y on a new row, and runs of
    consecutive x of one polarity as VECT_BASE_X + VECT_12 / VECT_8 (others as ADDR_X)."""
    words: list[int] = []
    high = low = row = None
    i, n = 0, len(t)
    while i < n:
        ti, yi = int(t[i]), int(y[i])
        wrapped = ti % EVT3_WRAP
        if wrapped >> 12 != high:
            high = wrapped >> 12
            words.append((0x8 << 12) | high)
            low = None
        if wrapped & 0xFFF != low:
            low = wrapped & 0xFFF
            words.append((0x6 << 12) | low)
        if yi != row:
            row = yi
            words.append((0x0 << 12) | yi)
        j = i + 1
        while (
            j < n and j - i < 12 and t[j] == t[i] and y[j] == y[i] and p[j] == p[i] and x[j] == x[j - 1] + 1
        ):
            j += 1
        run = j - i
        if run >= 2:
            words.append((0x3 << 12) | (int(p[i]) << 11) | int(x[i]))
            mask = (1 << run) - 1
            if run <= 8:
                words.append((0x5 << 12) | mask)
            else:
                words.append((0x4 << 12) | mask)
        else:
            words.append((0x2 << 12) | (int(p[i]) << 11) | int(x[i]))
        i = j
        if len(words) % 89 == 0:  # an OTHERS word now and then: no CD event
            words.append(0xE << 12)
    return np.asarray(words, dtype="<u2").tobytes()


def decode_evt2(payload: bytes):
    """Reference decode of EVT 2.0 words: (t [µs], x, y, p) int64 arrays."""
    out = []
    high = 0
    for w in np.frombuffer(payload, dtype="<u4").tolist():
        kind = w >> 28
        if kind == 0x8:
            high = w & 0x0FFFFFFF
        elif kind in (0x0, 0x1):
            t = (high << EVT2_TIME_LOW_BITS) | ((w >> 22) & 0x3F)
            out.append((t, (w >> 11) & 0x7FF, w & 0x7FF, kind))
    return tuple(np.asarray(c, dtype=np.int64) for c in zip(*out, strict=True))


def decode_evt3(payload: bytes):
    """Reference decode of EVT 3.0 words: (t [µs], x, y, p) int64 arrays, the 24-bit time unwrapped."""
    out = []
    high = low = y = base = pol = 0
    loops = 0
    last_high = None
    for w in np.frombuffer(payload, dtype="<u2").tolist():
        kind, value = w >> 12, w & 0xFFF
        if kind == 0x8:
            if last_high is not None and value < last_high:
                loops += 1
            high = last_high = value
        elif kind == 0x6:
            low = value
        elif kind == 0x0:
            y = value & 0x7FF
        elif kind == 0x2:
            out.append((loops * EVT3_WRAP + (high << 12) + low, value & 0x7FF, y, value >> 11))
        elif kind == 0x3:
            base, pol = value & 0x7FF, value >> 11
        elif kind in (0x4, 0x5):
            bits = 12 if kind == 0x4 else 8
            t = loops * EVT3_WRAP + (high << 12) + low
            out.extend((t, base + k, y, pol) for k in range(bits) if value >> k & 1)
            base += bits
    return tuple(np.asarray(c, dtype=np.int64) for c in zip(*out, strict=True))
