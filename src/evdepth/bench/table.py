"""CSV tables of the benchmark scripts (``jobs/bench_*.py``, ``jobs/gpu_check.py``): one row per dataclass
instance or mapping, one column per field, written atomically (:func:`evdepth.atomic.write_csv_rows`).

The speed study's own table, with its typed reader, is :mod:`evdepth.bench.records`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from evdepth.atomic import write_csv_rows
from evdepth.errors import input_error


def _as_mapping(row: Any) -> Mapping[str, Any]:
    if dataclasses.is_dataclass(row) and not isinstance(row, type):
        return {f.name: getattr(row, f.name) for f in dataclasses.fields(row)}
    if isinstance(row, Mapping):
        return row
    raise input_error("write_table", "rows", "dataclass instances or mappings", type(row).__name__)


def write_table(rows: Sequence[Any], path: str | os.PathLike, columns: Sequence[str] | None = None) -> Path:
    """Write ``rows`` (dataclass instances or mappings) to ``path`` as a CSV with a header row, atomically.

    ``columns`` None means the fields (or keys) of the first row, in order. A cell is ``str`` of its value
    (``repr`` for floats, empty for None), as ``csv.DictWriter`` writes it.
    """
    cells = [_as_mapping(row) for row in rows]
    if columns is None:
        if not cells:
            raise input_error("write_table", "columns", "column names when there are no rows", "none")
        columns = list(cells[0])
    return write_csv_rows(path, columns, cells)
