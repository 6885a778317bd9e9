"""The AEDAT4 reader: the real DVXplorer recording end to end, calibration files written in their real layouts
(a small YAML, a DV calibration XML through cv2.FileStorage), and bad input."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from source_helpers import convert_with_evdepth_data, shared_data_file

from evdepth.data.sources import aedat4, sensor
from evdepth.errors import EvdepthInputError

# The real file, as the aedat decoder reports it (shared/data/README.md: 320 x 240, ~112k events, µs).
REAL_EVENTS = 111954
REAL_T_FIRST_US, REAL_T_LAST_US = 1605537493718345, 1605537494308262
K_CAL = [[250.0, 0.0, 160.5], [0.0, 251.0, 118.5], [0.0, 0.0, 1.0]]
# The structured dtype of the events of an aedat packet.
PACKET_DTYPE = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "?")])


def real_file() -> Path:
    return shared_data_file("dvxplorer_sample.aedat4")


def config(path: Path | str, **overrides) -> dict:
    cfg = {
        "kind": "aedat4",
        "name": "aedat4_test",
        "path": str(path),
        "split": "train",
        "stream_id": None,
        "calibration": None,
        "calibration_camera": None,
        "focal_length": 300.0,
        "assumed_hfov_deg": 90.0,
        "crop": None,
        "subsample": 1,
        "size_multiple": 1,
        "height": 240,
        "width": 320,
        "bin_duration": 0.01,
        "bin_cap": None,
        "min_events_per_bin": 10,
        "chunk_events": 40000,
    }
    cfg.update(overrides)
    return cfg


def write_yaml_calibration(path: Path, model: str = "radtan", resolution=(320, 240), drop: str | None = None):
    doc = {
        "K": K_CAL,
        "distortion_model": model,
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
        "resolution": list(resolution),
    }
    doc.pop(drop, None)
    path.write_text(yaml.safe_dump(doc))
    return path


def write_dv_xml(path: Path, cameras=("DVXplorer_DXA00093",), fisheye: int = 0, width: int = 320):
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name in cameras:
        storage.startWriteStruct(name, cv2.FileNode_MAP)
        storage.write("camera_matrix", np.array(K_CAL))
        storage.write("distortion_coefficients", np.array([[-0.1, 0.05, 0.001, -0.002, 0.0]]))
        storage.write("image_width", width)
        storage.write("image_height", 240)
        storage.write("use_fisheye_model", fisheye)
        storage.write("type", "camera")
        storage.endWriteStruct()
    storage.release()
    return path


def test_the_real_dvxplorer_recording_reads_end_to_end():
    [(split, rec)] = aedat4.recordings(config(real_file()))
    assert split == "train" and rec.name == "dvxplorer_sample"
    assert (rec.camera.raw_width, rec.camera.raw_height, rec.camera.width, rec.camera.height) == (
        320,
        240,
        320,
        240,
    )
    chunks = list(rec.events())
    assert all(len(c) < 40000 + 2000 for c in chunks)  # whole packets of about a thousand events
    t = np.concatenate([c.t for c in chunks])
    p = np.concatenate([c.p for c in chunks])
    x, y = np.concatenate([c.x for c in chunks]), np.concatenate([c.y for c in chunks])
    assert t.shape == (REAL_EVENTS,) and rec.provenance["n_events"] == REAL_EVENTS
    assert t[0] == 0.0 and t[-1] == pytest.approx((REAL_T_LAST_US - REAL_T_FIRST_US) / 1e6, abs=1e-12)
    assert rec.provenance["t0_us"] == REAL_T_FIRST_US
    assert rec.t_start == 0.0 and rec.t_end == pytest.approx(0.589918)
    assert np.all(np.diff(t) >= 0)
    assert set(np.unique(p)) == {-1, 1} and 0.45 < np.mean(p > 0) < 0.55
    assert (x.min(), y.min()) >= (0, 0) and (x.max(), y.max()) == (319, 239)


def test_without_calibration_the_camera_is_an_assumed_ideal_pinhole(caplog):
    with caplog.at_level(logging.WARNING, logger="evdepth.data.sources.sensor"):
        rec = aedat4.recording(config(real_file(), focal_length=300.0, subsample=4, height=60, width=80))
    assert "ideal pinhole" in caplog.text and "assumed focal length 300 px" in caplog.text
    assert "ideal pinhole" in rec.provenance["camera"] and rec.provenance["distortion_model"] == "none"
    # Subsampling by 4 with pixel-area centres: f / 4, c' = (c + 0.5) / 4 - 0.5 with c = (W - 1) / 2.
    cam = rec.camera
    assert (cam.height, cam.width, cam.subsample) == (60, 80, 4)
    np.testing.assert_allclose(cam.K, [[75.0, 0, 39.5], [0, 75.0, 29.5], [0, 0, 1]])
    # Raw pixel (13, 7) lands in output pixel ((13 + 0.5) / 4 - 0.5, (7 + 0.5) / 4 - 0.5).
    np.testing.assert_allclose(cam.raw_to_rect[7, 13], [2.875, 1.375])


def test_the_real_recording_converts_and_every_event_is_accounted_for(tmp_path):
    from evdepth.data.format import SequenceFile
    from evdepth.data.sources.convert import convert_recording

    rec = aedat4.recording(config(real_file(), subsample=4, height=60, width=80, chunk_events=30000))
    x = np.concatenate([c.x for c in rec.events()])
    y = np.concatenate([c.y for c in rec.events()])
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.01, bin_cap=None)
    assert report.events_read == REAL_EVENTS
    # Raw pixels 0 and 1 map to (r + 0.5) / 4 - 0.5 < 0, left of the first output pixel centre's area
    # boundary at 0: the converter counts them as outside. Every other event is written.
    outside = int(np.count_nonzero((x < 2) | (y < 2)))
    assert report.events_outside == outside and report.events_written == REAL_EVENTS - outside
    assert report.bins == 59  # 0.589918 s in 10 ms bins
    sf = SequenceFile(tmp_path / "seq.h5", check="index")
    assert (sf.height, sf.width, sf.n_bins) == (60, 80, 59)


def test_a_yaml_calibration_sets_the_camera_and_must_fit_the_sensor(tmp_path):
    calibration = write_yaml_calibration(tmp_path / "calib.yaml")
    rec = aedat4.recording(config(real_file(), calibration=str(calibration)))
    np.testing.assert_allclose(rec.camera.K, K_CAL)
    assert (
        rec.provenance["camera"].startswith("calibration YAML")
        and rec.provenance["distortion_model"] == "radtan"
    )
    # Zero coefficients: undistortion to the same K is the identity.
    np.testing.assert_allclose(rec.camera.raw_to_rect[100, 200], [200, 100], atol=1e-4)
    other = write_yaml_calibration(tmp_path / "other.yaml", resolution=(640, 480))
    with pytest.raises(
        EvdepthInputError, match=r"other\.yaml: field 'resolution'.*320 x 240, found 640 x 480"
    ):
        aedat4.recording(config(real_file(), calibration=str(other)))
    unknown = write_yaml_calibration(tmp_path / "unknown.yaml", model="omnidir")
    with pytest.raises(EvdepthInputError, match=r"unknown\.yaml: field 'distortion_model'.*'omnidir'"):
        aedat4.recording(config(real_file(), calibration=str(unknown)))
    missing = write_yaml_calibration(tmp_path / "missing.yaml", drop="K")
    with pytest.raises(EvdepthInputError, match=r"missing\.yaml: field 'K'"):
        sensor.read_yaml_calibration(missing)


def test_a_dv_calibration_xml_is_read_through_opencv_filestorage(tmp_path):
    model = sensor.read_dv_calibration(write_dv_xml(tmp_path / "calibration.xml"), None)
    np.testing.assert_array_equal(model.K, K_CAL)
    assert model.coeffs == (-0.1, 0.05, 0.001, -0.002, 0.0) and model.model == "radtan"
    assert (model.width, model.height) == (320, 240) and "DVXplorer_DXA00093" in model.description
    fisheye = sensor.read_dv_calibration(write_dv_xml(tmp_path / "fisheye.xml", fisheye=1), None)
    assert fisheye.model == "equidistant"
    two = write_dv_xml(tmp_path / "two.xml", cameras=("cam_a", "cam_b"))
    with pytest.raises(EvdepthInputError, match=r"two\.xml: field 'camera'.*\['cam_a', 'cam_b'\]"):
        sensor.read_dv_calibration(two, None)
    assert "cam_b" in sensor.read_dv_calibration(two, "cam_b").description
    wide = write_dv_xml(tmp_path / "wide.xml", width=640)
    with pytest.raises(EvdepthInputError, match=r"wide\.xml: field 'resolution'"):
        aedat4.recording(config(real_file(), calibration=str(wide)))


def test_timestamps_going_backwards_are_named(monkeypatch, tmp_path):
    packets = [
        np.array([(10, 1, 2, True), (20, 3, 4, False)], PACKET_DTYPE),
        np.array([(15, 5, 6, True)], PACKET_DTYPE),
    ]

    class FakeDecoder:
        """The aedat.Decoder interface: id_to_stream() and an iterator of packets."""

        def __init__(self, path: str):
            self.path = path

        def id_to_stream(self):
            return {0: {"type": "events", "width": 8, "height": 8}, 1: {"type": "imus"}}

        def __iter__(self):
            yield {"stream_id": 1, "imus": np.zeros(2)}
            for events in packets:
                yield {"stream_id": 0, "events": events}

    fake = tmp_path / "fake.aedat4"
    fake.write_bytes(b"#!AER-DAT4.0\r\n")
    monkeypatch.setattr(aedat4.aedat, "Decoder", FakeDecoder)
    with pytest.raises(EvdepthInputError, match=r"fake\.aedat4: field 'events\.t'.*15 after 20 at event 2"):
        aedat4.scan_events(fake, None)
    packets[1]["t"] = 25
    info = aedat4.scan_events(fake, None)
    assert (info.n_events, info.width, info.height, info.t_first_us, info.t_last_us) == (3, 8, 8, 10, 25)
    [chunk] = list(aedat4.iter_events(fake, 0, 100, 10))
    np.testing.assert_array_equal(chunk.t, [0.0, 10e-6, 15e-6])
    np.testing.assert_array_equal(chunk.p, [1, -1, 1])
    with pytest.raises(EvdepthInputError, match=r"field 'stream_id'.*among \[0\].*1"):
        aedat4.scan_events(fake, 1)


def test_missing_files_and_bad_config_values_are_named(tmp_path):
    with pytest.raises(EvdepthInputError, match=r"nowhere\.aedat4: field 'dataset\.path'.*no such file"):
        aedat4.recording(config(tmp_path / "nowhere.aedat4"))
    raw = tmp_path / "prophesee.aedat4"  # a Prophesee RAW file under an .aedat4 name
    raw.write_bytes(b"% evt 3.0\n% geometry 640x480\n% end\n" + bytes(16))
    with pytest.raises(
        EvdepthInputError, match=r"prophesee\.aedat4: field 'file': expected a readable AEDAT 4\.0"
    ):
        aedat4.recording(config(raw))
    with pytest.raises(EvdepthInputError, match=r"dataset\.calibration.*no_calib\.yaml"):
        aedat4.recording(config(real_file(), calibration=str(tmp_path / "no_calib.yaml")))
    with pytest.raises(EvdepthInputError, match=r"dataset\.focal_length"):
        aedat4.validate(config(tmp_path / "x.aedat4", focal_length=-1.0))
    with pytest.raises(EvdepthInputError, match=r"dataset\.assumed_hfov_deg"):
        aedat4.validate(config(tmp_path / "x.aedat4", focal_length=None, assumed_hfov_deg=180.0))
    with pytest.raises(EvdepthInputError, match=r"dataset\.split"):
        aedat4.validate(config(tmp_path / "x.aedat4", split="holdout"))
    with pytest.raises(
        EvdepthInputError,
        match=r"dataset\.crop/subsample: field 'height': expected dataset\.height = 120 .*"
        r"set dataset\.height=240, or null.*found 240",
    ):
        aedat4.recording(config(real_file(), height=120, width=160))


def compose_dataset(*overrides: str) -> dict:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["dataset=aedat4", *overrides])
    return OmegaConf.to_container(cfg.dataset, resolve=True)


def test_the_dataset_config_composes_with_evdepth_train():
    from evdepth.model.depth_pose_net import DOWNSAMPLING

    plain = compose_dataset("dataset.path=/data/flight.aedat4")
    assert plain["kind"] == "aedat4" and plain["path"] == "/data/flight.aedat4"
    assert plain["subsample"] == 4 and plain["calibration"] is None and plain["focal_length"] is None
    # The size comes from the sensor; the output is fitted to the network's constraint.
    assert plain["height"] is None and plain["width"] is None and plain["size_multiple"] == DOWNSAMPLING
    aedat4.validate(plain)


def test_the_real_recording_takes_its_size_from_the_sensor_with_the_default_config(caplog):
    """The defaults on the real 320 x 240 DVXplorer: subsample 4 gives 80 x 60, not a multiple of 8, so the
    sensor is centre-cropped to 320 x 224 (rows 8..232) -> 80 x 56; the assumed focal length is the
    90 deg field of view over 320 px (160 px), not the 640 x 480 camera's 320 px."""
    plain = compose_dataset(f"dataset.path={real_file()}")
    with caplog.at_level(logging.INFO, logger="evdepth.data.sources.sensor"):
        [(_, rec)] = aedat4.recordings(plain)
    cam = rec.camera
    assert (cam.height, cam.width, cam.raw_height, cam.raw_width) == (56, 80, 240, 320)
    assert rec.provenance["crop"] == [8, 0, 232, 320] and rec.provenance["fitted_crop"] is True
    assert rec.provenance["output_size"] == [56, 80]
    assert "centre-cropped to dataset.crop=[8,0,232,320]" in caplog.text
    assert (
        "assumed focal length 160 px (a 90 deg horizontal field of view over the 320 px sensor" in caplog.text
    )
    # f = 160 px over 4: 40; the principal point (159.5, 119.5) moved by the crop (row 8) and subsampled.
    np.testing.assert_allclose(
        cam.K, [[40.0, 0, (159.5 + 0.5) / 4 - 0.5], [0, 40.0, (111.5 + 0.5) / 4 - 0.5], [0, 0, 1]]
    )


def test_a_sensor_that_does_not_fit_is_cropped_or_refused_with_the_override_that_works():
    """A DAVIS346 (346 x 260) with subsample 4: the default config crops to 320 x 256 -> 80 x 64; an explicit
    crop that does not fit is refused with the crop that would."""
    plain = compose_dataset("dataset.path=davis346.aedat4")
    model = sensor.assumed_pinhole(346, 260, 173.0, "test")
    fit = sensor.sensor_camera(plain, model)
    assert (fit.camera.height, fit.camera.width) == (64, 80) and fit.fitted
    assert (fit.crop.top, fit.crop.left, fit.crop.bottom, fit.crop.right) == (2, 13, 258, 333)
    with pytest.raises(
        EvdepthInputError,
        match=r"dataset\.crop: field 'crop': expected a crop whose height and width are multiples of "
        r"subsample x size_multiple = 32 \(e\.g\. dataset\.crop=\[2,13,258,333\]\), found 260 x 346",
    ):
        sensor.sensor_camera({**plain, "crop": [0, 0, 260, 346]}, model)
    exact = sensor.sensor_camera({**plain, "crop": [2, 13, 258, 333], "height": 64, "width": 80}, model)
    assert not exact.fitted and (exact.camera.height, exact.camera.width) == (64, 80)
    with pytest.raises(EvdepthInputError, match=r"at least 32 x 32 px.*lower dataset\.subsample"):
        sensor.sensor_camera(plain, sensor.assumed_pinhole(30, 20, 15.0, "test"))


def test_evdepth_data_converts_the_real_recording_with_the_default_config(tmp_path):
    """The command of issue 28 that stopped on the size: ``evdepth-data dataset=aedat4 dataset.path=<the
    DVXplorer sample>`` converts, at the size the sensor gives (80 x 56), and reuses the cache after."""
    from evdepth.data.format import SequenceFile

    cached, written = convert_with_evdepth_data(tmp_path, "dataset=aedat4", f"dataset.path={real_file()}")
    [seq] = cached.files["train"]
    with SequenceFile(seq, check="index") as sf:
        assert (sf.height, sf.width, sf.n_bins) == (56, 80, 59)
        assert sf.attrs["output_size"] == [56, 80] and sf.attrs["fitted_crop"] is True
    assert any(p.name == "train_seq0000.png" for p in written)
    again, _ = convert_with_evdepth_data(tmp_path, "dataset=aedat4", f"dataset.path={real_file()}")
    assert again.generated == 0 and again.key == cached.key
