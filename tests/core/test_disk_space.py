"""A full disk is one clear line naming the folder and the free space, and nothing half-written is kept.

The disk is a real one: a small tmpfs mounted for the test (root only, as in CI; skipped where mounting is
not permitted). Before the free-space checks, a conversion into a full cache folder ended in a segmentation
fault after hundreds of HDF5 error lines, and a checkpoint said ``enforce fail ... unexpected pos``.
"""

from __future__ import annotations

import contextlib
import errno
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from evdepth.apps.cli import DISK_FULL_STATUS, cli_errors
from evdepth.atomic import atomic_path
from evdepth.data.format import SequenceWriter, write_sequence
from evdepth.disk_space import SPACE_MARGIN, disk_full_error, free_bytes
from evdepth.errors import EvdepthInputError
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events
from evdepth.train.checkpoints import AtomicCheckpointIO


@contextlib.contextmanager
def small_disk(folder: Path, size: str) -> Path:
    folder.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.decode().strip()})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture
def full_disk(tmp_path):
    """A 2 MiB file system: less than the space the writers keep free."""
    with small_disk(tmp_path / "disk", "2m") as folder:
        yield folder


def _sequence(n: int = 1000) -> Sequence:
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 0.1, n))
    ev = Events(t, rng.uniform(0, 47, n), rng.uniform(0, 39, n), rng.choice([-1, 1], n))
    K = np.array([[40.0, 0, 24], [0, 40.0, 20], [0, 0, 1]])
    return Sequence(events=ev, bins=bin_events(t, 0.01, t_start=0.0, t_end=0.1), K=K, height=40, width=48)


def test_a_sequence_file_into_a_full_disk_is_refused_naming_the_folder(full_disk):
    with pytest.raises(
        EvdepthInputError, match=r"disk.*free space.*MiB free for the sequence file seq\.h5.*MiB free"
    ):
        write_sequence(full_disk / "seq.h5", _sequence())
    assert list(full_disk.iterdir()) == []


def test_a_streamed_conversion_into_a_full_disk_is_refused_and_leaves_nothing(full_disk):
    K = np.eye(3)
    with pytest.raises(EvdepthInputError, match=r"free space.*the events of seq\.h5"):
        with SequenceWriter(full_disk / "seq.h5", 40, 48, K) as writer:
            n = 1000
            writer.append_events(np.linspace(0, 1, n), np.zeros(n), np.zeros(n), np.ones(n, dtype=np.int8))
    assert list(full_disk.iterdir()) == []


def test_a_checkpoint_into_a_full_disk_is_a_disk_full_error_not_torchs_internal_one(tmp_path):
    with small_disk(tmp_path / "disk", "1m") as disk:
        checkpoint = {"state_dict": {"net.w": torch.zeros(2**20)}}  # 4 MiB
        with pytest.raises(OSError) as err:
            AtomicCheckpointIO().save_checkpoint(checkpoint, disk / "last.ckpt")
        assert disk_full_error(err.value) is not None
        assert list(disk.iterdir()) == []


def test_the_apps_report_a_full_disk_as_one_line(full_disk, capsys):
    """Any writer's ENOSPC (a CSV, a PNG, a JSON of eval, fly or train) ends the app with one line."""
    with (
        pytest.raises(SystemExit) as stop,
        cli_errors("evdepth-eval"),
        atomic_path(full_disk / "eval.json") as tmp,
    ):
        tmp.write_bytes(b"x" * 4 * 2**20)
    assert stop.value.code == DISK_FULL_STATUS
    assert list(full_disk.iterdir()) == []
    [line] = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("evdepth-eval: error: no space left on device writing")
    assert "eval.json" in line and "MiB free in" in line


def test_free_space_margin_and_disk_full_chain(tmp_path):
    assert free_bytes(tmp_path / "not" / "yet") == free_bytes(tmp_path) > SPACE_MARGIN
    inner = OSError(errno.ENOSPC, "No space left on device", "x.h5")
    try:
        try:
            raise inner
        except OSError as e:
            raise RuntimeError("h5py: write failed") from e
    except RuntimeError as outer:
        assert disk_full_error(outer) is inner
    assert disk_full_error(ValueError("x")) is None


def test_evdepth_data_into_a_full_cache_is_one_line(full_disk, tmp_path):
    """The issue's case as a user meets it: the dataset cache on a 2 MiB disk (4 of 4 tries segfaulted)."""
    import sys

    args = [
        "dataset=synthetic",
        "dataset.name=tiny",
        "dataset.height=40",
        "dataset.width=48",
        "dataset.splits.train=1",
        "dataset.splits.val=0",
        "dataset.splits.test=0",
        "dataset.sequence_duration=0.2",
        f"cache_root={full_disk}",
        f"hydra.run.dir={tmp_path / 'run'}",
        "num_workers=0",
    ]
    done = subprocess.run(
        [str(Path(sys.executable).parent / "evdepth-data"), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr[-2000:]
    [line] = [ln for ln in done.stderr.splitlines() if ln.startswith("evdepth-data:")]
    assert str(full_disk) in line and "MiB free on its disk" in line
    assert not [p for p in full_disk.rglob("*") if p.is_file()]
