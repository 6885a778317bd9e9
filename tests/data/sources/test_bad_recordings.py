"""Bad recordings through ``evdepth-data``, as a user meets them: one row per case, every reader alike.

Each row names the dataset, writes its bad input (small files in the reader's layout, or a change of a real
file), and gives the exit status and the words the one error line must hold. The app runs in this process
through its Hydra ``main``; the test checks the status, that stderr holds exactly one ``evdepth-data:`` line
and no traceback, and that nothing was left in the cache (no sequence file, no temporary file). A new
reader gets the same treatment by adding its rows.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_writer import T0_NS, BagWriter
from evt_words import encode_evt3, header
from source_helpers import (
    DAVIS346_H,
    DAVIS346_K,
    DAVIS346_W,
    RAW_H,
    RAW_W,
    mvsec_config,
    shared_data_file,
    write_mvsec,
    write_uzh_camchain,
)

from evdepth.apps import data as data_app
from evdepth.apps.cli import INPUT_ERROR_STATUS


@dataclass(frozen=True)
class BadRecording:
    """One case: ``write(folder)`` writes the input under ``folder``, returns the command-line overrides."""

    name: str
    write: Callable[[Path], list[str]]
    words: str
    status: int = INPUT_ERROR_STATUS


def _file(folder: Path, name: str, data: bytes) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


def _aedat4(folder: Path, data: bytes, *extra: str) -> list[str]:
    return ["dataset=aedat4", f"dataset.path={_file(folder, 'rec.aedat4', data)}", *extra]


def _real_aedat4() -> bytes:
    return shared_data_file("dvxplorer_sample.aedat4").read_bytes()


def _calibration(folder: Path, doc: dict) -> str:
    return f"dataset.calibration={_file(folder, 'calib.yaml', yaml.safe_dump(doc).encode())}"


def _raw(folder: Path, version_header: bytes, payload: bytes) -> list[str]:
    return ["dataset=prophesee", f"dataset.path={_file(folder, 'rec.raw', version_header + payload)}"]


def _evt3_payload(n: int = 2000) -> bytes:
    t = np.sort(np.random.default_rng(0).integers(0, 50_000, n))
    x, y = np.full(n, 10), np.arange(n) % 100
    return encode_evt3(t, x, y, np.arange(n) % 2)


def _mvsec(folder: Path, events: np.ndarray) -> list[str]:
    """A tiny MVSEC layout (source_helpers' 10 x 12 sensor) as the test sequence ``outdoor_day1``."""
    write_mvsec(folder, "outdoor_day1", events)
    tiny = mvsec_config(folder)
    sizes = [f"dataset.{k}={tiny[k]}" for k in ("raw_height", "raw_width", "height", "width", "bin_duration")]
    return [
        "dataset=mvsec",
        f"dataset.root={folder}",
        "dataset.require_gt=false",
        f"dataset.crop={tiny['crop']}",
        *sizes,
        "dataset.sequences.train=[]",
        "dataset.sequences.test=[outdoor_day1]",
    ]


def _events_bag(path: Path, topic: str, width: int, height: int) -> None:
    """A bag of one EventArray message of 3 events on ``topic`` (a ``width`` x ``height`` sensor)."""
    with BagWriter(path, width=width, height=height) as bag:
        bag.event_array(topic, T0_NS + np.arange(3) * 1000, [1, 2, 3], [1, 1, 2], [1, 0, 1])


def _mvsec_bags(folder: Path, with_hdf5: bool = False) -> list[str]:
    """The tiny MVSEC layout of :func:`_mvsec` with the sequence as bags whose gt bag has poses only."""
    overrides = _mvsec(folder, np.array([[3, 2, 100.0, 1], [5, 5, 100.5, -1]]))
    scene = folder / "outdoor_day"
    if not with_hdf5:
        (scene / "outdoor_day1_data.hdf5").unlink()
    _events_bag(scene / "outdoor_day1_data.bag", "/davis/left/events", RAW_W, RAW_H)
    with BagWriter(scene / "outdoor_day1_gt.bag", width=RAW_W, height=RAW_H) as bag:
        bag.pose("/davis/left/pose", T0_NS, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    return [o for o in overrides if o != "dataset.require_gt=false"]


def _uzh_fpv_bag(folder: Path) -> list[str]:
    """A UZH-FPV root with the calibration and a validation flight's bag of events only (no GT topic)."""
    K = DAVIS346_K
    write_uzh_camchain(
        folder / "calib" / "camchain-imucam-indoor_forward_calib_davis.yaml",
        (K[0, 0], K[1, 1], K[0, 2], K[1, 2]),
        (DAVIS346_W, DAVIS346_H),
        np.eye(4),
    )
    _events_bag(folder / "indoor_forward_10_davis_with_gt.bag", "/dvs/events", DAVIS346_W, DAVIS346_H)
    return [
        "dataset=uzh_fpv",
        f"dataset.root={folder}",
        "dataset.calibration=calib",
        "dataset.sequences={train: [], val: [indoor_forward_10_davis_with_gt], test: []}",
    ]


CALIBRATION = {
    "K": [[200.0, 0, 160], [0, 200.0, 120], [0, 0, 1]],
    "distortion_model": "none",
    "resolution": [320, 240],
}

CASES = [
    BadRecording(
        "aedat4: a PNG under the recording's name",
        lambda d: _aedat4(d, b"\x89PNG\r\n\x1a\n" + bytes(200)),
        r"rec\.aedat4",
    ),
    BadRecording(
        "aedat4: a truncated recording",
        lambda d: _aedat4(d, _real_aedat4()[: len(_real_aedat4()) // 2]),
        r"rec\.aedat4",
    ),
    BadRecording(
        "aedat4: a calibration with fx = 0",
        lambda d: _aedat4(
            d, _real_aedat4(), _calibration(d, {**CALIBRATION, "K": [[0, 0, 160], [0, 200, 120], [0, 0, 1]]})
        ),
        r"calib\.yaml.*fx, fy > 0",
    ),
    BadRecording(
        "aedat4: a Latin-1 calibration",
        lambda d: _aedat4(
            d,
            _real_aedat4(),
            "dataset.calibration=" + str(_file(d, "calib.yaml", "K: caf\u00e9".encode("latin-1"))),
        ),
        r"calib\.yaml.*UTF-8 text",
    ),
    BadRecording(
        "prophesee: a truncated EVT 3.0 file",
        lambda d: _raw(d, header("3.0", 320, 240), _evt3_payload()[:-1]),
        r"rec\.raw.*byte",
    ),
    BadRecording(
        "prophesee: an EVT format the decoder does not know",
        lambda d: _raw(
            d, header("3.0", 320, 240).replace(b"EVT3", b"EVT9").replace(b"3.0", b"9.0"), _evt3_payload()
        ),
        r"rec\.raw.*(EVT|format|evt)",
    ),
    BadRecording(
        "rosbag: a text file under a bag's name",
        lambda d: [
            "dataset=rosbag",
            f"dataset.path={_file(d, 'rec.bag', b'not a bag at all')}",
            "dataset.events_topic=/dvs/events",
        ],
        r"rec\.bag",
    ),
    BadRecording(
        "mvsec: events all at one time",
        lambda d: _mvsec(d, np.array([[3, 2, 100.0, 1], [5, 5, 100.0, -1], [4, 1, 100.0, 1]])),
        r"outdoor_day1_data\.hdf5.*spanning at least a bin",
    ),
    BadRecording(
        "mvsec: a sequence missing from the root",
        lambda d: [
            "dataset=mvsec",
            f"dataset.root={d}",
            "dataset.sequences.train=[outdoor_day9]",
            "dataset.sequences.test=[]",
        ],
        r"outdoor_day9",
    ),
    BadRecording(
        "mvsec: a gt bag without the depth topic",
        _mvsec_bags,
        r"outdoor_day1_gt\.bag: field 'dataset\.bag_topics\.depth': expected one of the bag's topics of type "
        r"sensor_msgs/msg/Image: \[\], found '/davis/left/depth_image_rect'",
    ),
    BadRecording(
        "mvsec: a sequence both as HDF5 and as bags",
        lambda d: _mvsec_bags(d, with_hdf5=True),
        r"field 'dataset\.format': expected one of outdoor_day1_data\.hdf5 or outdoor_day1_data\.bag",
    ),
    BadRecording(
        "uzh_fpv: a validation bag without the GT pose topic",
        _uzh_fpv_bag,
        r"indoor_forward_10_davis_with_gt\.bag: field 'dataset\.bag_topics\.pose'.*"
        r"geometry_msgs/msg/PoseStamped: \[\], found '/groundtruth/pose'",
    ),
    BadRecording(
        "dsec: a root that does not exist",
        lambda d: ["dataset=dsec", f"dataset.root={d / 'nowhere'}"],
        r"nowhere",
    ),
    BadRecording(
        "aedat4: no calibration and a focal length of 1e300 px",
        lambda d: _aedat4(d, _real_aedat4(), "dataset.focal_length=1e300"),
        r"dataset\.focal_length.*field of view.*1e\+300 px",
    ),
    BadRecording(
        "aedat4: a calibration whose fx gives a field of view of 0 deg",
        lambda d: _aedat4(
            d,
            _real_aedat4(),
            _calibration(d, {**CALIBRATION, "K": [[1e300, 0, 160], [0, 1e300, 120], [0, 0, 1]]}),
        ),
        r"calib\.yaml: field 'K'.*field of view",
    ),
    BadRecording(
        "any reader: a bin duration of 0",
        lambda d: _aedat4(d, _real_aedat4(), "dataset.bin_duration=0"),
        r"dataset\.bin_duration.*positive",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_a_bad_recording_is_one_line_and_leaves_nothing(case, tmp_path, monkeypatch, capsys):
    if "aedat4" in case.name or "any reader" in case.name:
        shared_data_file("dvxplorer_sample.aedat4")  # skips with the reason where the sample is absent
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    cache = tmp_path / "cache"
    args = [*case.write(inputs), f"cache_root={cache}", f"hydra.run.dir={tmp_path / 'run'}", "num_workers=0"]
    monkeypatch.setattr(sys, "argv", ["evdepth-data", *args])
    with pytest.raises(SystemExit) as stop:
        data_app.main()
    err = capsys.readouterr().err
    assert stop.value.code == case.status, err[-2000:]
    assert "Traceback" not in err
    [line] = [ln for ln in err.splitlines() if ln.startswith("evdepth-data:")]
    assert line.startswith("evdepth-data: error: ") and re.search(case.words, line), line
    leftovers = [p for p in cache.rglob("*") if p.is_file()] if cache.exists() else []
    assert leftovers == []
