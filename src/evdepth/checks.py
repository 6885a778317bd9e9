"""The validation vocabulary: one way to check a user-given value and to name it when it is wrong.

Every check takes ``source`` (the file, config group or function the value came from) and ``name`` (the
field), returns the value in its canonical type and raises :class:`~evdepth.errors.EvdepthInputError` with
the project's message layout (``<source>: field '<name>': expected ..., found ...``) otherwise. Booleans are
never accepted as numbers (``True`` is an ``int`` in Python, never what a user meant by a count).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TypeVar

import numpy as np

from evdepth.errors import input_error

T = TypeVar("T")


def _bounds_text(low: float | None, high: float | None, low_open: bool = False) -> str:
    parts = []
    if low is not None:
        parts.append(f"> {low}" if low_open else f">= {low}")
    if high is not None:
        parts.append(f"<= {high}")
    return " and ".join(parts)


def check_int(
    source: str,
    name: str,
    value: object,
    *,
    low: int | None = None,
    high: int | None = None,
    allow_none: bool = False,
    expected: str | None = None,
) -> int | None:
    """``value`` as an ``int`` (numpy integers too) within ``[low, high]``; None only if ``allow_none``.

    ``expected`` replaces the generated description of what was expected (e.g. "a number of pixels >= 1").
    """
    if value is None and allow_none:
        return None
    ok = not isinstance(value, bool) and isinstance(value, int | np.integer)
    if ok and (low is None or value >= low) and (high is None or value <= high):
        return int(value)
    if expected is None:
        bounds = _bounds_text(low, high)
        expected = "an integer" + (f" {bounds}" if bounds else "") + (" or null" if allow_none else "")
    raise input_error(source, name, expected, repr(value))


def check_number(
    source: str,
    name: str,
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    allow_none: bool = False,
) -> float | None:
    """``value`` as a finite ``float`` within the bounds (``low_open``: strictly above ``low``)."""
    if value is None and allow_none:
        return None
    ok = not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)
    if ok and math.isfinite(value):
        above = low is None or (value > low if low_open else value >= low)
        if above and (high is None or value <= high):
            return float(value)
    if low == 0 and low_open and high is None:
        expected = "a positive finite number"
    else:
        bounds = _bounds_text(low, high, low_open)
        expected = "a finite number" + (f" {bounds}" if bounds else "")
    raise input_error(source, name, expected + (" or null" if allow_none else ""), repr(value))


def check_positive(source: str, name: str, value: object, *, allow_none: bool = False) -> float | None:
    """``value`` as a finite ``float`` > 0."""
    return check_number(source, name, value, low=0, low_open=True, allow_none=allow_none)


def check_choice(source: str, name: str, value: T, choices: Iterable[T]) -> T:
    """``value`` if it is one of ``choices``."""
    choices = list(choices)
    if value not in choices:
        raise input_error(source, name, f"one of {choices}", repr(value))
    return value


def check_shape(
    source: str, name: str, array: np.ndarray, shape: Sequence[int | None], what: str = ""
) -> np.ndarray:
    """``array`` if its shape matches ``shape`` (None matches any size on that axis).

    ``what`` names the shape in the message, e.g. ``"(B, T, 2, H, W)"``; the default is ``shape`` itself.
    """
    found = tuple(array.shape)
    if len(found) != len(shape) or any(s is not None and s != f for s, f in zip(shape, found, strict=False)):
        raise input_error(source, name, f"shape {what or tuple(shape)}", found)
    return array


def check_array(
    source: str, name: str, value: object, shape: Sequence[int | None], dtype: type | np.dtype
) -> np.ndarray:
    """``value`` as a numpy array of ``dtype`` with ``shape`` (see :func:`check_shape`)."""
    return check_shape(source, name, np.asarray(value, dtype=dtype), shape)
