"""The per-split sequence lists of a real-data ``dataset`` config (``root`` + ``sequences``).

Readers of multi-sequence datasets (DSEC, UZH-FPV) take ``dataset.root`` (an existing folder) and
``dataset.sequences`` = ``{train: [...], val: [...], test: [...]}`` (folder names; missing or null
splits are empty, at least one sequence overall).
"""

from __future__ import annotations

from pathlib import Path

from evdepth.errors import input_error

SPLITS = ("train", "val", "test")


def dataset_root(cfg: dict, what: str) -> Path:
    """``dataset.root`` as an existing folder; ``what`` names its content in the error."""
    root = cfg.get("root")
    if not isinstance(root, str) or not Path(root).is_dir():
        raise input_error("dataset.root", "root", f"an existing folder holding {what}", repr(root))
    return Path(root)


def sequence_lists(cfg: dict) -> dict[str, list[str]]:
    """``dataset.sequences`` as {split: [folder names]} for every split of :data:`SPLITS`."""
    sequences = cfg.get("sequences")
    if not isinstance(sequences, dict) or set(sequences) - set(SPLITS):
        expected = f"a mapping with keys among {list(SPLITS)}"
        raise input_error("dataset.sequences", "sequences", expected, repr(sequences))
    lists = {split: sequences.get(split) or [] for split in SPLITS}
    for split, names in lists.items():
        if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
            raise input_error(
                f"dataset.sequences.{split}", split, "a list of sequence folder names", repr(names)
            )
    if not any(lists.values()):
        raise input_error(
            "dataset.sequences", "sequences", "at least one sequence in some split", repr(sequences)
        )
    return lists


def present_sequences(folder: Path, pattern: str = "*", suffix: str = "") -> list[str]:
    """Sorted names of the entries of ``folder`` matching ``pattern`` (``suffix`` cut off); [] if no folder.

    Folders for ``pattern="*"`` (sequence folders), files otherwise (e.g. ``*_data.hdf5``)."""
    if not folder.is_dir():
        return []
    found = []
    for entry in folder.glob(pattern):
        if (entry.is_dir() if pattern == "*" else entry.is_file()) and not entry.name.startswith("."):
            found.append(entry.name[: len(entry.name) - len(suffix)] if suffix else entry.name)
    return sorted(found)


def missing_sequence_error(split: str, name: str, folder: Path, present: list[str]) -> Exception:
    """The one-line error for a sequence of ``dataset.sequences.<split>`` that is not in ``folder``:
    it names the sequence, the folder and the sequences that are there."""
    there = ", ".join(present) if present else "none"
    return input_error(
        f"dataset.sequences.{split}",
        name,
        f"a sequence in {folder}",
        f"no sequence '{name}' there (sequences in {folder}: {there})",
    )


def check_folder(path: Path, split: str, name: str) -> None:
    """The :func:`missing_sequence_error` for ``dataset.sequences.<split>`` unless ``path`` is a folder."""
    if not path.is_dir():
        raise missing_sequence_error(split, name, path.parent, present_sequences(path.parent))
