"""Calibration text files a user may get wrong: each is one clear line naming the file (issue 30, item 4).

One row per bad file: which reader reads it, the file's bytes (or the fields changed in a valid camchain), and
the words the error must hold. Before,
these were ``UnicodeDecodeError``, ``ValueError`` or ``TypeError`` tracebacks.
"""

from __future__ import annotations

import os

import pytest
from source_helpers import write_camchain

from evdepth.data.sources.dsec import read_calibration
from evdepth.data.sources.kalibr import read_kalibr_camera
from evdepth.data.sources.uzh_fpv import read_cam_imu
from evdepth.errors import EvdepthInputError

RIGID = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]


READERS = {"kalibr": read_kalibr_camera, "cam_imu": read_cam_imu, "dsec": read_calibration}
BAD_FILES = [
    ("kalibr", b"\x89PNG\r\n\x1a\n\x00\x00binary", r"UTF-8 text file.*not text at byte 0"),
    ("cam_imu", "cam0: {camera_model: 'caf\u00e9'}".encode("latin-1"), r"UTF-8 text file.*not text"),
    ("dsec", "intrinsics: caf\u00e9".encode("latin-1"), r"UTF-8 text file"),
    ("kalibr", b"cam0: {intrinsics: [1, 2\n", r"line \d+.*valid YAML"),
    ("dsec", b"intrinsics:\n  cam0: [1, 2\n  - x\n", r"line \d+.*valid YAML"),
    ("kalibr", {"intrinsics": ["abc", 10.0, 5.5, 4.5]}, r"cam0\.intrinsics.*finite numbers.*abc"),
    ("kalibr", {"intrinsics": [10.0, 10.0, 5.5]}, r"cam0\.intrinsics.*shape \(4,\)"),
    ("kalibr", {"distortion_coeffs": [0.0, "x", 0.0, 0.0]}, r"cam0\.distortion_coeffs.*finite numbers"),
    ("cam_imu", {"T_cam_imu": [["a"] * 4] * 4}, r"cam0\.T_cam_imu.*finite numbers"),
    ("cam_imu", {"timeshift_cam_imu": "soon"}, r"cam0\.timeshift_cam_imu.*finite numbers.*soon"),
    ("cam_imu", {"timeshift_cam_imu": True}, r"cam0\.timeshift_cam_imu.*finite numbers"),
]


@pytest.mark.parametrize(("reader", "content", "words"), BAD_FILES)
def test_a_bad_calibration_file_is_one_line_naming_it(tmp_path, reader, content, words):
    path = tmp_path / "calib.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:  # a valid camchain with these fields changed
        write_camchain(path, **({"T_cam_imu": RIGID} | content))
    with pytest.raises(EvdepthInputError, match=rf"calib\.yaml.*{words}") as err:
        READERS[reader](path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("reader", list(READERS))
def test_a_fifo_as_calibration_is_refused_without_blocking(tmp_path, reader):
    path = tmp_path / "calib.yaml"
    os.mkfifo(path)
    with pytest.raises(EvdepthInputError, match=r"calib\.yaml.*not a regular file"):
        READERS[reader](path)
