"""Calibration text files a user may get wrong: each is one clear line naming the file (issue 30, item 4).

One row per bad file: which reader reads it, the file's bytes (or the fields changed in a valid camchain), and
the words the error must hold. Before,
these were ``UnicodeDecodeError``, ``ValueError`` or ``TypeError`` tracebacks.
"""

from __future__ import annotations

import os

import pytest
from source_helpers import write_camchain

from evdepth.data.sources.dsec_calibration import read_calibration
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


DV_XML = """<?xml version="1.0"?>
<opencv_storage>
<DVXplorer_DXA00093>
  <camera_matrix type_id="opencv-matrix"><rows>3</rows><cols>3</cols><dt>d</dt>
    <data>200. 0. 160. 0. 200. 120. 0. 0. 1.</data></camera_matrix>
  <distortion_coefficients type_id="opencv-matrix"><rows>1</rows><cols>5</cols><dt>d</dt>
    <data>0. 0. 0. 0. 0.</data></distortion_coefficients>
  <image_width>320</image_width>
  <image_height>240</image_height>
</DVXplorer_DXA00093>
</opencv_storage>
"""
# DV calibration XMLs (OpenCV FileStorage) a user may get wrong: SystemError or cv2.error tracebacks before.
BAD_DV_XML = {
    "truncated": (DV_XML[:200], r"well-formed OpenCV FileStorage XML"),
    "malformed": (DV_XML.replace("</data></camera_matrix>", "</camera_matrix>"), r"well-formed OpenCV"),
    "NaN in the camera matrix": (DV_XML.replace("200. 0. 160.", "nan 0. 160."), r"numbers in the DV"),
    "a word as width": (DV_XML.replace("<image_width>320", "<image_width>abc"), r"image_width.*whole number"),
    "empty": ("", r"well-formed OpenCV FileStorage XML"),
}


@pytest.mark.parametrize("case", BAD_DV_XML, ids=list(BAD_DV_XML))
def test_a_bad_dv_calibration_is_one_line_naming_it(tmp_path, case):
    from evdepth.data.sources.sensor import read_dv_calibration

    text, words = BAD_DV_XML[case]
    path = tmp_path / "calib.xml"
    path.write_text(text)
    with pytest.raises(EvdepthInputError, match=rf"calib\.xml: field '.*{words}") as err:
        read_dv_calibration(path, None)
    assert "\n" not in str(err.value)
    path.write_text(DV_XML)
    assert (read_dv_calibration(path, None).width, read_dv_calibration(path, None).height) == (320, 240)
