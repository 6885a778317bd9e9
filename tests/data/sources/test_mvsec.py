"""The MVSEC reader against tiny files in the exact MVSEC layout (keys, dtypes, calibration files)."""

from __future__ import annotations

import logging
import os

import h5py
import numpy as np
import pytest
from source_helpers import CROP, P_RECT, RAW_H, RAW_W, mvsec_config, write_camchain, write_mvsec

from evdepth.data.cache import ensure_dataset, validate_dataset_config
from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile
from evdepth.data.sources import mvsec
from evdepth.data.sources.convert import convert_recording
from evdepth.errors import EvdepthInputError

# (x, y, t [s], p): with the maps (x + 0.25, y - 0.5) and the crop [0, 1, 8, 11] an event lands at
# (x - 0.75, y - 0.5), inside the 8 x 10 output for 1 <= x <= 10 and 1 <= y <= 8.
EVENTS = np.array(
    [
        [3, 2, 100.00, 1],
        [0, 4, 100.05, -1],  # x_out = -0.75: outside
        [5, 5, 100.12, -1],
        [11, 3, 100.15, 1],  # x_out = 10.25: outside
        [4, 1, 100.21, 1],
        [6, 9, 100.30, -1],  # y_out = 8.5: outside
        [7, 7, 100.31, 1],
    ]
)
INSIDE = [0, 2, 4, 6]
DEPTH_TS = np.array([100.11, 100.29])


def _depth() -> np.ndarray:
    depth = np.arange(2 * RAW_H * RAW_W, dtype=np.float32).reshape(2, RAW_H, RAW_W) / 10 + 1
    depth[0, 2, 3] = np.nan  # invalid -> 0 (output pixel (x=2, y=2))
    return depth


def _poses() -> tuple[np.ndarray, np.ndarray]:
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[1, :3, 3] = [0.0, 0.0, 4.0]  # 4 m forward over 0.4 s
    return poses, np.array([100.0, 100.4])


def _write(root, events=EVENTS, sequence="outdoor_day1"):
    poses, pose_ts = _poses()
    return write_mvsec(root, sequence, events, _depth(), DEPTH_TS, poses, pose_ts)


def test_known_events_depth_and_poses_come_back_exactly(tmp_path) -> None:
    _write(tmp_path)
    cfg = mvsec_config(tmp_path)
    [(split, rec)] = mvsec.recordings(cfg)
    assert split == "test" and (rec.camera.height, rec.camera.width) == (8, 10)
    # K_rect = projection_matrix[:, :3], shifted by the crop's left column.
    np.testing.assert_allclose(rec.camera.K, [[12.0, 0, 5.0], [0, 12.0, 5.0], [0, 0, 1]])
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)
    assert (report.events_read, report.events_outside, report.events_written) == (7, 3, 4)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        seq = sf.read_sequence()
        np.testing.assert_array_equal(seq.events.t, EVENTS[INSIDE, 2])
        np.testing.assert_array_equal(seq.events.x, EVENTS[INSIDE, 0] - 0.75)
        np.testing.assert_array_equal(seq.events.y, EVENTS[INSIDE, 1] - 0.5)
        np.testing.assert_array_equal(seq.events.p, EVENTS[INSIDE, 3])
        raw = sf.read_raw_xy(0, sf.n_bins)
        np.testing.assert_array_equal(np.concatenate([x for x, _ in raw]), EVENTS[INSIDE, 0])
        np.testing.assert_array_equal(np.concatenate([y for _, y in raw]), EVENTS[INSIDE, 1])
        np.testing.assert_array_equal(sf.offsets, [0, 1, 2, 3, 4])
        # Depth at the nearest edges (100.1 and 100.3), cropped, NaN -> 0, nothing elsewhere.
        np.testing.assert_array_equal(sf.depth_edges, [1, 3])
        depth = sf.read_gt(0, sf.n_bins)["depth"]
        expected = np.nan_to_num(_depth()[:, CROP[0] : CROP[2], CROP[1] : CROP[3]], nan=0.0)
        np.testing.assert_array_equal(depth[1], expected[0])
        np.testing.assert_array_equal(depth[3], expected[1])
        assert depth[1, 2, 2] == 0.0 and not depth[[0, 2, 4]].any()
        # Poses: 10 m/s along z, identity rectification: every 0.1 s bin moves 1 m.
        np.testing.assert_allclose(sf.read_gt(0, 3)["rel_pose"][:, 5], 1.0, atol=1e-5)
        assert sf.attrs["source"] == "mvsec" and sf.attrs["conversion"]["events_outside"] == 3


def test_count_frames_sample_raw_counts_through_the_model_map(tmp_path) -> None:
    _write(tmp_path)
    [(_, rec)] = mvsec.recordings(mvsec_config(tmp_path))
    # Equidistant with zero coefficients: the output pixel (u, v) is the rectified (u + 1, v), i.e. the ray
    # (a, b) = ((u + 1 - 6) / 12, (v - 5) / 12), which meets the raw sensor at
    # 10 atan(r) / r (a, b) + (5.5, 4.5), r = |(a, b)|.
    for u, v in ((5, 5), (9, 1), (0, 7)):
        a, b = (u + 1 - 6) / 12, (v - 5) / 12
        r = np.hypot(a, b)
        scale = 1.0 if r == 0 else np.arctan(r) / r
        np.testing.assert_allclose(
            rec.camera.rect_to_raw[v, u], [10 * scale * a + 5.5, 10 * scale * b + 4.5], atol=1e-4
        )
    convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        remap = sf.raw_remap
        np.testing.assert_allclose(remap.rect_to_raw, rec.camera.rect_to_raw)
        # One positive event at raw (3, 2): each output pixel gets its bilinear weight at that raw pixel.
        frame = remap.count_frame(np.array([3]), np.array([2]), np.array([1]))
        gx, gy = remap.rect_to_raw[..., 0], remap.rect_to_raw[..., 1]
        weight = np.clip(1 - np.abs(gx - 3), 0, None) * np.clip(1 - np.abs(gy - 2), 0, None)
        # cv2.remap quantises sample positions to 1/32 px, so the weights agree to about 2/32.
        np.testing.assert_allclose(frame[1], weight, atol=2 / 32)
        assert frame[1].sum() == pytest.approx(weight.sum(), abs=0.05)
        assert weight.max() > 0.5 and not frame[0].any()
        # Every bin here holds a single event: empty by the rule of docs/design.md §2, a zero frame.
        assert not read_clip(sf, 0, sf.n_bins, min_events=1).frames.any()


def test_span_is_seconds_after_the_first_event(tmp_path) -> None:
    _write(tmp_path)
    cfg = mvsec_config(tmp_path, spans={"outdoor_day1": [0.1, 0.25]})
    [(_, rec)] = mvsec.recordings(cfg)
    assert rec.t_start == pytest.approx(100.1) and rec.t_end == pytest.approx(100.25)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.05, bin_cap=None)
    # Events at 100.12 (in) and 100.15 (outside the image) and 100.21 (in) lie in the span; the
    # reader starts streaming at the span (binary search), so few events are read before it.
    assert (report.events_written, report.events_outside) == (2, 1)


def test_a_span_ending_after_the_recording_ends_at_its_last_event(tmp_path, caplog) -> None:
    # outdoor_day2's recipe span is [45, 650] s: a shorter recording must not get bins up to 650 s.
    _write(tmp_path)
    cfg = mvsec_config(tmp_path, spans={"outdoor_day1": [0.1, 650.0]})
    with caplog.at_level(logging.WARNING, logger="evdepth.data.sources.mvsec"):
        [(_, rec)] = mvsec.recordings(cfg)
    assert "dataset.spans.outdoor_day1 ends 650.000 s after the first event" in caplog.text
    assert rec.t_start == pytest.approx(100.1) and 100.31 < rec.t_end < 100.31 + 1e-9
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)
    assert report.bins == 3 and report.events_written == 3  # 100.1 .. 100.31, not 6,499 bins


def test_converts_into_the_cache_once(tmp_path, killed_writer) -> None:
    paths = _write(tmp_path / "mvsec")
    cfg = mvsec_config(tmp_path / "mvsec")
    first = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    assert first.generated == 1 and len(first.files["test"]) == 1 and not first.files["train"]
    with SequenceFile(first.files["test"][0]) as sf:
        assert sf.n_events == 4
    again = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    assert again.generated == 0 and again.key == first.key
    # A conversion killed with SIGKILL leaves its temporary file; the next run removes it.
    orphan = killed_writer(first.files["test"][0])
    ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    assert not orphan.exists()
    # A changed input file (new modification time) is a new dataset.
    st = os.stat(paths["data"])
    os.utime(paths["data"], ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    changed = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    assert changed.key != first.key and changed.generated == 1


def test_config_validation_accepts_the_source_kind(tmp_path) -> None:
    _write(tmp_path)
    cfg = validate_dataset_config(mvsec_config(tmp_path))
    assert cfg["kind"] == "mvsec" and "sequence_duration" not in cfg
    with pytest.raises(EvdepthInputError, match=r"dataset\.crop"):
        validate_dataset_config(mvsec_config(tmp_path, crop=[0, 0, 20, 5]))
    with pytest.raises(EvdepthInputError, match=r"dataset\.spans\.outdoor_day1.*> 5"):
        validate_dataset_config(mvsec_config(tmp_path, spans={"outdoor_day1": [5, 1]}))


def test_missing_file_and_missing_key_are_named(tmp_path) -> None:
    cfg = mvsec_config(tmp_path)
    paths = _write(tmp_path)
    os.remove(paths["data"])
    # Before any file is read: the sequence, the folder and the sequences there.
    with pytest.raises(
        EvdepthInputError,
        match=rf"dataset\.sequences\.test: field 'outdoor_day1'.*no sequence 'outdoor_day1' there "
        rf"\(sequences in {tmp_path}: none\)",
    ):
        mvsec.recordings(cfg)
    with h5py.File(paths["data"], "w") as f:
        f.create_dataset("davis/right/events", data=EVENTS)
    with pytest.raises(
        EvdepthInputError, match=r"outdoor_day1_data\.hdf5: field 'davis/left/events'.*missing"
    ):
        mvsec.recordings(cfg)
    _write(tmp_path)
    with h5py.File(paths["gt"], "a") as f:
        del f["davis/left/pose_ts"]
    with pytest.raises(
        EvdepthInputError, match=r"outdoor_day1_gt\.hdf5: field 'davis/left/pose_ts'.*missing"
    ):
        mvsec.recordings(cfg)


def test_truncated_hdf5_is_a_clear_error(tmp_path) -> None:
    many = np.column_stack([np.full(5000, 3), np.full(5000, 2), 100 + np.arange(5000) * 1e-4, np.ones(5000)])
    paths = _write(tmp_path, events=many)
    size = os.path.getsize(paths["data"])
    with open(paths["data"], "r+b") as f:
        f.truncate(size // 2)
    with pytest.raises(EvdepthInputError, match=r"outdoor_day1_data\.hdf5.*(unreadable|read failed)"):
        [(_, rec)] = mvsec.recordings(mvsec_config(tmp_path))
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)


def test_backwards_timestamps_name_the_data_file_and_event(tmp_path) -> None:
    events = EVENTS.copy()
    events[4, 2] = 100.01  # before event 3 (t = 100.15)
    _write(tmp_path, events=events)
    [(_, rec)] = mvsec.recordings(mvsec_config(tmp_path))
    with pytest.raises(EvdepthInputError, match=r"outdoor_day1_data\.hdf5: field 't'.*event 4: t=100\.01"):
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)


def test_calibration_for_another_resolution_is_an_error(tmp_path) -> None:
    paths = _write(tmp_path)
    write_camchain(paths["camchain"], resolution=(346, 260))
    with pytest.raises(
        EvdepthInputError, match=r"camchain-imucam-outdoor_day\.yaml: field 'cam0\.resolution'"
    ):
        mvsec.recordings(mvsec_config(tmp_path))
    write_camchain(paths["camchain"])
    np.savetxt(paths["calib"] / "outdoor_day_left_x_map.txt", np.zeros((RAW_H, RAW_W + 1)))
    with pytest.raises(EvdepthInputError, match=r"outdoor_day_left_x_map\.txt.*10 rows x 12 values.*10 x 13"):
        mvsec.recordings(mvsec_config(tmp_path))
    write_camchain(paths["camchain"], projection_matrix=None)
    with pytest.raises(EvdepthInputError, match=r"cam0\.projection_matrix.*missing"):
        mvsec.recordings(mvsec_config(tmp_path))
    assert P_RECT[0][0] == 12.0


def test_events_off_the_sensor_are_an_error(tmp_path) -> None:
    events = EVENTS.copy()
    events[2, 0] = RAW_W  # x = 12 on a 12-column sensor
    _write(tmp_path, events=events)
    [(_, rec)] = mvsec.recordings(mvsec_config(tmp_path))
    with pytest.raises(EvdepthInputError, match=r"outdoor_day1_data\.hdf5: field 'x'.*event 2: x=12"):
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.1, bin_cap=None)


def test_evdepth_data_converts_and_previews_and_clips_read_it(tmp_path) -> None:
    from hydra import compose, initialize_config_module

    from evdepth.apps.data import run
    from evdepth.events.augment import AugmentConfig, augment

    many = np.column_stack(
        [
            np.tile([3, 5, 7, 4], 50),
            np.tile([2, 5, 7, 1], 50),
            100 + np.arange(200) * 2e-3,
            np.tile([1, -1], 100),
        ]
    )
    _write(tmp_path / "mvsec", events=many)
    tiny = mvsec_config(tmp_path / "mvsec")
    overrides = [f"dataset.{k}={v}" for k, v in tiny.items() if k in ("root", "raw_height", "raw_width")]
    overrides += [
        "dataset=mvsec",
        "dataset.crop=[0,1,8,11]",
        "dataset.height=8",
        "dataset.width=10",
        "dataset.bin_duration=0.05",
        "dataset.sequences.train=[outdoor_day1]",
        "dataset.sequences.test=[]",
        f"cache_root={tmp_path / 'cache'}",
        "num_workers=0",
        "progress=false",
    ]
    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=overrides)
    cached, written = run(cfg, tmp_path / "run")
    assert len(cached.files["train"]) == 1 and any(p.name == "train_seq0000.png" for p in written)
    # What the datamodule's ClipDataset does per item: read a slice, augment it (all flips on here).
    with SequenceFile(cached.files["train"][0]) as sf:
        clip = read_clip(sf, 0, 4, min_events=10)
    always = AugmentConfig(polarity=1.0, left_right=1.0, time_reversal=1.0)
    flipped = augment(clip, always, np.random.default_rng(0))
    assert clip.frames.shape == (4, 2, 8, 10) and clip.frames.sum() > 0
    assert clip.depth is not None and clip.rel_pose is not None
    assert flipped.frames.sum() == pytest.approx(clip.frames.sum())


def test_events_all_at_one_time_name_the_data_file_not_the_cache(tmp_path) -> None:
    events = EVENTS.copy()
    events[:, 2] = 100.0
    _write(tmp_path, events)
    with pytest.raises(
        EvdepthInputError, match=r"outdoor_day1_data\.hdf5: field 't'.*spanning at least a bin"
    ):
        ensure_dataset(mvsec_config(tmp_path), tmp_path / "cache", num_workers=0, progress=False)


def test_an_events_dataset_larger_than_what_was_written_is_named(tmp_path) -> None:
    """A dataset allocated for 10^10 rows with only the first ones written reads zeros at its end: named as
    the data file's unsorted rows (it said the recording lasts -100 s and blamed dataset.spans)."""
    paths = _write(tmp_path)
    with h5py.File(paths["data"], "r+") as f:
        written = f["davis/left/events"][...]
        del f["davis/left/events"]
        ds = f.create_dataset("davis/left/events", shape=(10**10, 4), dtype=np.float64, chunks=(1024, 4))
        ds[: len(written)] = written
    with pytest.raises(
        EvdepthInputError, match=r"outdoor_day1_data\.hdf5.*10000000000 rows.*before the first"
    ):
        mvsec.recordings(mvsec_config(tmp_path))


@pytest.mark.parametrize(
    "dtype", [h5py.string_dtype(), np.dtype([("x", "f8"), ("y", "f8"), ("t", "f8"), ("p", "f8")])]
)
def test_events_of_strings_or_records_are_named(tmp_path, dtype) -> None:
    paths = _write(tmp_path)
    with h5py.File(paths["data"], "r+") as f:
        del f["davis/left/events"]
        if dtype.kind == "V":
            f.create_dataset("davis/left/events", shape=(7, 4), dtype=dtype)
        else:
            f.create_dataset("davis/left/events", data=np.full((7, 4), "1.0", dtype=object), dtype=dtype)
    with pytest.raises(
        EvdepthInputError, match=r"outdoor_day1_data\.hdf5: field 'davis/left/events'.*numbers"
    ):
        mvsec.recordings(mvsec_config(tmp_path))


def test_the_format_is_what_the_folder_holds_and_both_need_a_choice(tmp_path) -> None:
    """``dataset.format: null`` reads the one of <seq>_data.hdf5 / <seq>_data.bag that is there; with both,
    one line names them and the key that chooses; a chosen format whose file is missing names the sequence."""
    folder = tmp_path / "outdoor_day"
    folder.mkdir()
    (folder / "outdoor_day1_data.bag").write_bytes(b"")
    topics = {
        "events": "/davis/left/events",
        "depth": "/davis/left/depth_image_rect",
        "pose": "/davis/left/pose",
    }
    cfg = mvsec_config(tmp_path, format=None, bag_topics=topics)
    mvsec.validate(cfg)  # the bag alone: no choice needed ...
    assert mvsec.sequence_format(tmp_path, "outdoor_day1", cfg) == "bag"
    with pytest.raises(EvdepthInputError, match=r"no sequence 'outdoor_day1'.*sequences in .*: none"):
        mvsec.validate(mvsec_config(tmp_path, format="hdf5"))
    (folder / "outdoor_day1_data.hdf5").write_bytes(b"")
    with pytest.raises(
        EvdepthInputError,
        match=r"field 'dataset\.format': expected one of outdoor_day1_data\.hdf5 or outdoor_day1_data\.bag, "
        r"or dataset\.format=hdf5\|bag naming the one to read, found both files",
    ):
        mvsec.validate(cfg)
    assert mvsec.sequence_format(tmp_path, "outdoor_day1", mvsec_config(tmp_path, format="hdf5")) == "hdf5"
    with pytest.raises(EvdepthInputError, match=r"dataset\.format.*one of \[None, 'hdf5', 'bag'\].*'h5'"):
        mvsec.validate(mvsec_config(tmp_path, format="h5"))
