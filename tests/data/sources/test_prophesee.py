"""The Prophesee RAW reader on EVT 2.0 / EVT 3.0 files the tests write word by word per the public
specification (tests/data/sources/evt_words.py), checked event for event against the independent reference
decode; the header's size and format; bad input; the whole ``evdepth-data dataset=prophesee`` path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from evt_words import EVT3_WRAP, decode_evt2, decode_evt3, encode_evt2, encode_evt3, header, random_events
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from source_helpers import convert_with_evdepth_data

from evdepth.data.sources import prophesee
from evdepth.errors import EvdepthInputError

WIDTH, HEIGHT = 640, 480  # a Gen3 sensor
ENCODERS = {"2.0": (encode_evt2, decode_evt2), "3.0": (encode_evt3, decode_evt3)}


def compose_dataset(*overrides: str) -> dict:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="data", overrides=["dataset=prophesee", *overrides])
    return OmegaConf.to_container(cfg.dataset, resolve=True)


def write_raw(path: Path, version: str, events, width: int = WIDTH, height: int = HEIGHT) -> bytes:
    payload = ENCODERS[version][0](*events)
    path.write_bytes(header(version, width, height) + payload)
    return payload


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_evt_files_decode_event_for_event_like_the_reference(version, tmp_path):
    rng = np.random.default_rng(7)
    # 3000 events over 40 ms that cross the EVT 3.0 24-bit wrap (16.777216 s).
    events = random_events(rng, 3000, WIDTH, HEIGHT, t0=EVT3_WRAP - 20_000, span=40_000)
    path = tmp_path / f"rec_{version}.raw"
    payload = write_raw(path, version, events)
    t_ref, x_ref, y_ref, p_ref = ENCODERS[version][1](payload)
    np.testing.assert_array_equal(t_ref, events[0])  # the writer and the reference agree
    cfg = compose_dataset(f"dataset.path={path}", "dataset.chunk_events=500")
    [(split, rec)] = prophesee.recordings(cfg)
    assert split == "train" and rec.provenance["format"] == {"2.0": "evt2", "3.0": "evt3"}[version]
    chunks = list(rec.events())
    assert len(chunks) >= 4 and all(len(c) < 2 * 500 for c in chunks)
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_array_equal(np.round(t * 1e6).astype(np.int64) + rec.provenance["t0_us"], t_ref)
    np.testing.assert_array_equal(np.concatenate([c.x for c in chunks]), x_ref)
    np.testing.assert_array_equal(np.concatenate([c.y for c in chunks]), y_ref)
    np.testing.assert_array_equal(np.concatenate([c.p for c in chunks]), np.where(p_ref == 1, 1, -1))
    assert rec.provenance["n_events"] == 3000 and rec.provenance["t0_us"] == int(t_ref[0])
    # The size comes from the header: 640 x 480 subsampled by 4 is 160 x 120, a multiple of 8.
    cam = rec.camera
    assert (cam.raw_width, cam.raw_height, cam.width, cam.height) == (640, 480, 160, 120)
    assert rec.provenance["fitted_crop"] is False and rec.provenance["sensor"] == [640, 480]


def test_the_header_size_is_fitted_and_a_calibration_file_is_taken(tmp_path):
    """A 1280 x 720 IMX636: subsample 4 gives 320 x 180, cropped to 320 x 176; a calibration YAML sets K."""
    events = random_events(np.random.default_rng(1), 200, 1280, 720)
    path = tmp_path / "imx636.raw"
    write_raw(path, "3.0", events, 1280, 720)
    K = [[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]]
    calib = tmp_path / "calib.yaml"
    doc = {"K": K, "distortion_model": "none", "distortion_coeffs": [], "resolution": [1280, 720]}
    calib.write_text(yaml.safe_dump(doc))
    [(_, rec)] = prophesee.recordings(compose_dataset(f"dataset.path={path}", f"dataset.calibration={calib}"))
    assert (rec.camera.height, rec.camera.width) == (176, 320) and rec.provenance["crop"] == [8, 0, 712, 1280]
    np.testing.assert_allclose(rec.camera.K[0, 0], 900.0 / 4)
    assert rec.provenance["camera"].startswith("calibration YAML")


def test_bad_files_are_named_with_the_offset_or_event(tmp_path):
    events = random_events(np.random.default_rng(2), 300, WIDTH, HEIGHT)
    good = tmp_path / "good.raw"
    write_raw(good, "3.0", events)

    def read(path: Path, *overrides: str):
        return prophesee.recordings(compose_dataset(f"dataset.path={path}", *overrides))

    other = tmp_path / "camera.raw"  # an AEDAT 4.0 file under a .raw name
    other.write_bytes(b"#!AER-DAT4.0\r\n" + bytes(64))
    with pytest.raises(EvdepthInputError, match=r"camera\.raw: field 'header'.*'% ' header.*AER-DAT4"):
        read(other)
    truncated = tmp_path / "truncated.raw"
    data = good.read_bytes()
    truncated.write_bytes(data[:-1])
    offset = len(data) - 2
    with pytest.raises(
        EvdepthInputError,
        match=rf"truncated\.raw: field 'data'.*2-byte evt3 words.*1 trailing bytes at byte offset {offset}",
    ):
        read(truncated)
    unknown = tmp_path / "evt4.raw"
    unknown.write_bytes(b"% evt 4.0\n% geometry 640x480\n% end\n" + bytes(8))
    with pytest.raises(EvdepthInputError, match=r"evt4\.raw: field 'header 'format''.*EVT3.*found '4\.0'"):
        read(unknown)
    sizeless = tmp_path / "sizeless.raw"
    sizeless.write_bytes(b"% evt 3.0\n% end\n" + bytes(8))
    with pytest.raises(EvdepthInputError, match=r"sizeless\.raw: field 'header'.*geometry"):
        read(sizeless)
    t = np.array([100, 200, 5000, 300, 400])
    xy = np.array([1, 2, 3, 4, 5])
    backwards = tmp_path / "backwards.raw"
    write_raw(backwards, "3.0", (t, xy, xy, np.ones(5, int)))
    with pytest.raises(
        EvdepthInputError, match=r"backwards\.raw: field 'events\.t'.*300 after 5000 at event 3"
    ):
        read(backwards)
    # EVT 2.0's decoder unrolls a time that goes back as a 2**34 µs wrap: refused as a jump.
    wrapped = tmp_path / "wrapped.raw"
    write_raw(wrapped, "2.0", (t, xy, xy, np.ones(5, int)))
    with pytest.raises(
        EvdepthInputError, match=r"wrapped\.raw: field 'events\.t'.*at most 10000000 µs.*event 3"
    ):
        read(wrapped)
    off_sensor = tmp_path / "small.raw"
    off_sensor.write_bytes(header("3.0", 4, 4) + encode_evt3(t[:2], xy[:2] + 10, xy[:2], np.ones(2, int)))
    with pytest.raises(
        EvdepthInputError, match=r"small\.raw: field 'events\.x'.*4 x 4 sensor.*11 at event 0"
    ):
        read(off_sensor)
    with pytest.raises(EvdepthInputError, match=r"nowhere\.raw: field 'dataset\.path'"):
        read(tmp_path / "nowhere.raw")


def test_evdepth_data_converts_a_raw_file_end_to_end_and_writes_nothing_for_a_bad_one(tmp_path):
    from evdepth.data.format import SequenceFile

    events = random_events(np.random.default_rng(3), 4000, WIDTH, HEIGHT, span=100_000)
    path = tmp_path / "recording.raw"
    write_raw(path, "2.0", events)
    cached, written = convert_with_evdepth_data(tmp_path, "dataset=prophesee", f"dataset.path={path}")
    [seq] = cached.files["train"]
    with SequenceFile(seq, check="index") as sf:
        assert (sf.height, sf.width, sf.n_bins) == (120, 160, 10)
        assert sf.n_events == cached.manifest["splits"]["train"][0]["n_events"] > 3000
    assert any(p.name == "train_seq0000.png" for p in written)
    truncated = tmp_path / "truncated.raw"
    truncated.write_bytes(path.read_bytes()[:-3])
    with pytest.raises(EvdepthInputError, match=r"truncated\.raw: field 'data'"):
        convert_with_evdepth_data(tmp_path / "bad", "dataset=prophesee", f"dataset.path={truncated}")
    assert not list((tmp_path / "bad" / "cache").rglob("*.h5*"))
