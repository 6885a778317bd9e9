"""Reading a dataset's calibration text files (YAML camchains, calibrations) and the numbers in them, with
one-line errors naming the file, the line or key, and what was expected.

A binary or Latin-1 file where YAML is expected, a YAML syntax error, or a word where a number is expected
each end with one :class:`~evdepth.errors.EvdepthInputError`, never a ``UnicodeDecodeError`` or a
multi-line parser message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from evdepth.errors import input_error


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of the regular file ``path`` (``what`` it should be, for errors)."""
    path = Path(path)
    if not path.is_file():
        found = "not a regular file" if path.exists() else "no such file"
        raise input_error(str(path), "file", f"an existing {what}", found)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise input_error(
            str(path), "file", f"a UTF-8 text file ({what})", f"bytes that are not text at byte {e.start}"
        ) from None
    except OSError as e:
        raise input_error(str(path), "file", f"a readable {what}", f"unreadable ({e.strerror})") from None


def read_yaml(path: str | Path, what: str) -> Any:
    """The YAML document of ``path`` (:func:`read_text`); a syntax error names its line."""
    text = read_text(path, what)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = "file" if mark is None else f"line {mark.line + 1}"
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise input_error(str(path), where, f"valid YAML ({what})", problem) from None


def finite_numbers(
    source: str, field: str, value: object, shape: tuple[int, ...] | None = None
) -> np.ndarray:
    """``value`` as a float64 array of finite numbers (of ``shape`` if given); booleans, words are refused."""
    flat = np.asarray(value, dtype=object).ravel()
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in flat)
    array = np.asarray(value, dtype=np.float64) if numeric and flat.size else None
    expected = "finite numbers" if shape is None else f"finite numbers of shape {shape}"
    if array is None or not np.all(np.isfinite(array)) or (shape is not None and array.shape != shape):
        raise input_error(source, field, expected, repr(value))
    return array
