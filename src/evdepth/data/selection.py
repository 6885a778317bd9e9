"""Which sequence files an app runs on: a file or folder the user names, else a split of a cached dataset.

``evdepth-eval`` (its held-out files) and ``evdepth-infer`` select their input the same way, with the same
errors naming ``data_path``, ``split`` or the dataset key that lists the split's sequences.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from evdepth.data.cache import ensure_dataset
from evdepth.data.sources import reader_module
from evdepth.data.store import plain_config
from evdepth.errors import EvdepthInputError, input_error

log = logging.getLogger(__name__)


def dataset_for_split(dataset: Mapping[str, Any], split: str) -> Mapping[str, Any]:
    """``dataset``, or, for a recorded dataset whose other splits' folders are not all there (e.g. only
    DSEC's test sequences, for a benchmark submission), the same config listing the sequences of ``split``
    only: converted into a cache of its own, it needs no training folder. A dataset whose folders are all
    there stays whole, so the conversion its training made is reused."""
    plain = plain_config(dataset)
    lists = plain.get("sequences") if isinstance(plain, dict) else None
    if not isinstance(lists, dict) or split not in lists:
        return dataset  # a synthetic dataset (counted splits), or a split the dataset does not list
    validate = getattr(reader_module(str(plain["kind"])), "validate", None)
    if validate is None:
        return dataset
    try:
        validate(plain)
        return dataset
    except EvdepthInputError:
        only = {**plain, "sequences": {name: (v if name == split else []) for name, v in lists.items()}}
        validate(only)  # the split's own folders must be there: this error names a missing one
        log.warning(
            "only the %s split of %s is converted: the other splits' folders are missing",
            split,
            plain["name"],
        )
        return only


def select_sequence_files(
    data_path: str | os.PathLike | None,
    split: str,
    dataset: Mapping[str, Any] | None,
    cache_root: str | os.PathLike,
    *,
    num_workers: int,
    progress: bool,
) -> tuple[list[Path], str]:
    """The sequence files to run on and a description of where they come from.

    Args:
        data_path: a sequence file, or a folder of ``*.h5`` files (or of a ``<split>/`` subfolder of them);
            None: the ``split`` of ``dataset``.
        split: the split of ``dataset`` (or the subfolder of ``data_path``).
        dataset: the dataset config (generated or converted into ``cache_root`` on first use; a recorded
            dataset without its other splits' folders is converted for ``split`` alone,
            :func:`dataset_for_split`).

    Raises:
        EvdepthInputError: a missing path or an empty folder (``data_path``), an unknown ``split``, a split
            without sequences (naming ``dataset.sequences.<split>`` of a real dataset, ``dataset.splits`` of
            a synthetic one).
    """
    if data_path is not None:
        path = Path(str(data_path)).expanduser()
        if path.is_file():
            return [path], str(path)
        if not path.is_dir():
            raise input_error(
                "data_path", "data_path", "an existing sequence file or folder", f"'{path}' does not exist"
            )
        files = sorted(path.glob("*.h5")) or sorted((path / split).glob("*.h5"))
        if not files:
            expected = f"a folder with *.h5 sequence files (or a {split}/ subfolder)"
            raise input_error("data_path", "data_path", expected, f"no sequence file in '{path}'")
        return files, str(path)
    dataset = dataset_for_split(dataset, split)
    cached = ensure_dataset(dataset, cache_root, num_workers=num_workers, progress=progress)
    if split not in cached.files:
        raise input_error("split", "split", f"one of {sorted(cached.files)}", repr(split))
    files = cached.files[split]
    if not files:
        # Real datasets list their sequences by name (dataset.sequences), the synthetic ones count them.
        lists = "sequences" if "sequences" in dataset else "splits"
        raise input_error(f"dataset.{lists}.{split}", split, "at least one sequence", 0)
    return files, f"{cached.root} ({split})"
