"""The DSEC reader against tiny sequences written in DSEC's exact layout, and the real cam_to_cam.yaml."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from source_helpers import (
    dsec_calibration_doc,
    dsec_ms_to_idx,
    shared_data_file,
    write_dsec_events_h5,
    write_dsec_sequence,
)

from evdepth.data.sources import dsec
from evdepth.data.sources.dsec_calibration import focal_baseline_from_q, read_calibration
from evdepth.data.sources.dsec_disparity import read_disparity
from evdepth.data.sources.dsec_events import chunk_bounds
from evdepth.errors import EvdepthInputError

RAW_H, RAW_W = 6, 8
T_OFFSET = 5_000_000  # µs
# Known events: (t µs after t_offset, x, y, p 0/1), spanning 0..3 ms.
EVENTS = np.array(
    [
        (100, 0, 0, 1),
        (900, 7, 5, 0),
        (1000, 3, 2, 1),
        (1000, 4, 2, 0),
        (1500, 1, 1, 1),
        (2999, 2, 3, 0),
        (3000, 5, 4, 1),
    ],
    dtype=np.int64,
)
K_RAW = (10.0, 10.0, 3.5, 2.5)  # fx, fy, cx, cy
K_RECT = (20.0, 20.0, 3.0, 2.0)
BASELINE_INVERSE = 2.0  # Q[3,2] = 1 / b [1/m]: f*b = 20 / 2 = 10 px*m


def rectify_map(height: int = RAW_H, width: int = RAW_W) -> np.ndarray:
    """A known raw -> rectified map: x' = 0.5 x + 0.25 y, y' = y - 0.5 (float32 (H, W, 2))."""
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    return np.stack([0.5 * xs + 0.25 * ys, ys - 0.5], axis=-1)


def calibration_doc(raw=(RAW_W, RAW_H), rect=(RAW_W, RAW_H), model="radtan") -> dict:
    return dsec_calibration_doc(K_RAW, K_RECT, BASELINE_INVERSE, raw, rect, model)


def write_events_h5(path: Path, events: np.ndarray, drop: str | None = None) -> None:
    write_dsec_events_h5(path, events, T_OFFSET, drop)


def write_sequence(
    folder: Path, *, disparity: bool = True, events: np.ndarray = EVENTS, calib: dict | None = None
) -> Path:
    frames = None
    if disparity:
        frames = []
        for i, value in enumerate((512, 1024)):  # disparity 2 px and 4 px at 1 ms and 2 ms
            image = np.zeros((RAW_H, RAW_W), np.uint16)
            image[1:3, 2:5] = value
            frames.append((T_OFFSET + 1000 * (i + 1), image))
    return write_dsec_sequence(folder, events, T_OFFSET, rectify_map(), calib or calibration_doc(), frames)


def config(root: Path, **overrides) -> dict:
    cfg = {
        "kind": "dsec",
        "name": "dsec_tiny",
        "root": str(root),
        "height": RAW_H,
        "width": RAW_W,
        "bin_duration": 0.01,
        "bin_cap": 100000,
        "min_events_per_bin": 10,
        "chunk_events": 3,
        "split_folders": {"train": "train", "val": "train", "test": "test"},
        "sequences": {"train": ["seq_a"], "val": [], "test": ["seq_b"]},
    }
    cfg.update(overrides)
    return cfg


@pytest.fixture
def tiny_root(tmp_path: Path) -> Path:
    write_sequence(tmp_path / "train" / "seq_a")
    write_sequence(tmp_path / "test" / "seq_b", disparity=False)
    return tmp_path


def test_events_come_back_exactly_in_bounded_chunks(tiny_root):
    (split, rec), (test_split, test_rec) = dsec.recordings(config(tiny_root))
    assert (split, rec.name, test_split, test_rec.name) == ("train", "seq_a", "test", "seq_b")
    chunks = list(rec.events())
    assert max(len(c) for c in chunks) <= 3
    t = np.concatenate([c.t for c in chunks])
    np.testing.assert_array_equal(t, (EVENTS[:, 0] + T_OFFSET) / 1e6)
    np.testing.assert_array_equal(np.concatenate([c.x for c in chunks]), EVENTS[:, 1])
    np.testing.assert_array_equal(np.concatenate([c.y for c in chunks]), EVENTS[:, 2])
    np.testing.assert_array_equal(np.concatenate([c.p for c in chunks]), [1, -1, 1, -1, 1, -1, 1])
    assert rec.t_start == pytest.approx(5.0001) and rec.t_end == pytest.approx(5.003001)
    assert rec.events_source.endswith("events/left/events.h5")
    assert rec.provenance["n_events"] == 7 and rec.provenance["t_offset_us"] == T_OFFSET


def test_chunks_end_at_millisecond_boundaries_and_cover_every_event():
    index = dsec_ms_to_idx(EVENTS[:, 0])
    np.testing.assert_array_equal(index, [0, 2, 5, 6])  # first events at or after 0, 1, 2, 3 ms
    assert chunk_bounds(index, 7, 3) == [(0, 2), (2, 5), (5, 7)]
    # A millisecond with more events than the chunk size is cut by count.
    assert chunk_bounds(np.array([0, 0]), 5, 2) == [(0, 2), (2, 4), (4, 5)]


def test_rectification_is_the_rectify_map_and_its_inverse_the_radtan_model(tiny_root):
    rec = dsec.recordings(config(tiny_root))[0][1]
    cam = rec.camera
    np.testing.assert_array_equal(cam.raw_to_rect, rectify_map())
    np.testing.assert_allclose(cam.K, [[20, 0, 3], [0, 20, 2], [0, 0, 1]])
    assert (cam.height, cam.width, cam.raw_height, cam.raw_width) == (RAW_H, RAW_W, RAW_H, RAW_W)
    # Zero distortion, identity R: output pixel (u, v) sees raw x = cx + fx (u - cx') / fx'.
    u, v = 5, 4
    expected = (3.5 + 10 * (u - 3.0) / 20, 2.5 + 10 * (v - 2.0) / 20)  # (4.5, 3.5)
    np.testing.assert_allclose(cam.rect_to_raw[v, u], expected, atol=1e-4)


def test_depth_is_focal_baseline_over_disparity_at_the_disparity_timestamps(tiny_root):
    rec = dsec.recordings(config(tiny_root))[0][1]
    assert rec.focal_baseline == pytest.approx(10.0)
    frames = list(rec.depth())
    assert [f.t for f in frames] == pytest.approx([5.001, 5.002])
    for frame, disparity in zip(frames, (2.0, 4.0), strict=True):
        assert frame.depth.dtype == np.float32 and frame.depth.shape == (RAW_H, RAW_W)
        expected = np.zeros((RAW_H, RAW_W), np.float32)
        expected[1:3, 2:5] = 10.0 / disparity
        np.testing.assert_array_equal(frame.depth, expected)
    test_rec = dsec.recordings(config(tiny_root))[1][1]
    assert test_rec.depth is None


def test_the_real_cam_to_cam_yaml_reads_end_to_end():
    calib = read_calibration(shared_data_file("dsec_cam_to_cam.yaml"))
    fx = 583.3081203392971
    np.testing.assert_allclose(
        calib.K_rect, [[fx, 0, 336.83414459228516], [0, fx, 220.91131019592285], [0, 0, 1]]
    )
    assert calib.focal_baseline == pytest.approx(fx / 1.6687860862434196, rel=1e-12)  # 349.54 px*m
    assert calib.focal_baseline / fx == pytest.approx(0.5992, abs=1e-4)  # the event-camera baseline [m]
    assert (calib.raw_height, calib.raw_width, calib.rect_height, calib.rect_width) == (480, 640, 480, 640)
    np.testing.assert_allclose(calib.distortion[:2], [-0.09798194451582616, 0.2097934453326764])
    assert calib.R_rect[0, 2] == pytest.approx(0.009145240090297576)


def test_missing_files_and_keys_are_named(tiny_root):
    events_path = tiny_root / "train" / "seq_a" / "events" / "left" / "events.h5"
    write_events_h5(events_path, EVENTS, drop="ms_to_idx")
    with pytest.raises(EvdepthInputError, match=r"events\.h5: field 'ms_to_idx'"):
        dsec.recordings(config(tiny_root))
    events_path.unlink()
    with pytest.raises(EvdepthInputError, match=r"events\.h5.*no such file"):
        dsec.recordings(config(tiny_root))
    events_path.write_bytes(b"\x89HDF\r\n\x1a\n truncated")
    with pytest.raises(EvdepthInputError, match=r"events\.h5.*readable \(complete\) HDF5"):
        dsec.recordings(config(tiny_root))
    with pytest.raises(EvdepthInputError, match=r"dataset\.sequences\.train: field 'nowhere'"):
        dsec.validate(config(tiny_root, sequences={"train": ["nowhere"]}))
    doc = calibration_doc()
    del doc["disparity_to_depth"]["cams_03"]
    (tiny_root / "train" / "seq_a" / "calibration" / "cam_to_cam.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(EvdepthInputError, match=r"cam_to_cam\.yaml: field 'disparity_to_depth\.cams_03'"):
        read_calibration(tiny_root / "train" / "seq_a" / "calibration" / "cam_to_cam.yaml")


def test_a_disparity_png_that_is_not_a_regular_file_is_named_before_anything_is_read(tiny_root):
    png = tiny_root / "train" / "seq_a" / "disparity" / "event" / "000002.png"
    png.unlink()
    os.mkfifo(png)  # cv2.imread of a FIFO waits for a writer for ever
    with pytest.raises(
        EvdepthInputError, match=r"000002\.png: field 'disparity': expected a PNG file, found a FIFO"
    ):
        dsec.recordings(config(tiny_root))
    with pytest.raises(EvdepthInputError, match=r"000002\.png.*found a FIFO"):
        read_disparity(png, RAW_H, RAW_W)
    png.unlink()
    png.mkdir()
    with pytest.raises(EvdepthInputError, match=r"000002\.png.*found a folder"):
        dsec.recordings(config(tiny_root))


def test_unknown_camera_model_and_other_resolutions_are_errors(tmp_path):
    folder = write_sequence(tmp_path / "train" / "seq_a", calib=calibration_doc(model="equidistant"))
    with pytest.raises(
        EvdepthInputError, match=r"intrinsics\.cam0\.distortion_model.*'radtan'.*'equidistant'"
    ):
        dsec.sequence_recording(folder, config(tmp_path))
    other = write_sequence(tmp_path / "train" / "seq_c", calib=calibration_doc(raw=(16, 12)))
    with pytest.raises(EvdepthInputError, match=r"rectify_map\.h5: field 'rectify_map'.*\(12, 16, 2\)"):
        dsec.sequence_recording(other, config(tmp_path))
    with pytest.raises(EvdepthInputError, match=r"camRect0\.resolution.*dataset\.height = 480"):
        dsec.sequence_recording(folder.parent / "seq_c", config(tmp_path, height=480))


def test_timestamps_going_backwards_are_named_with_the_event_index(tmp_path):
    events = EVENTS.copy()
    events[4, 0] = 950  # after 1000
    folder = write_sequence(tmp_path / "train" / "seq_a", events=events)
    rec = dsec.sequence_recording(folder, config(tmp_path))
    with pytest.raises(EvdepthInputError, match=r"events/t.*950 after 1000 at event 4"):
        list(rec.events())


def test_the_dataset_config_composes_with_evdepth_train():
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["dataset=dsec", "dataset.root=/data/dsec"])
    plain = OmegaConf.to_container(cfg.dataset, resolve=True)
    assert plain["kind"] == "dsec" and plain["root"] == "/data/dsec"
    assert (plain["bin_duration"], plain["bin_cap"], plain["height"], plain["width"]) == (
        0.01,
        100000,
        480,
        640,
    )
    # The paper's split (supplement, "Training"): daylight interlaken_00_* and zurich_city_{04..08,11}_*.
    interlaken = [f"interlaken_00_{c}" for c in "cdefg"]
    zurich = [f"zurich_city_04_{c}" for c in "abcdef"] + ["zurich_city_05_a", "zurich_city_05_b"]
    zurich += ["zurich_city_06_a", "zurich_city_07_a", "zurich_city_08_a"]
    zurich += [f"zurich_city_11_{c}" for c in "abc"]
    assert plain["sequences"]["train"] == interlaken + zurich
    assert plain["sequences"]["val"] == ["thun_00_a"] and len(plain["sequences"]["test"]) == 12
    assert not set(plain["sequences"]["train"]) & set(plain["sequences"]["test"])
    # The cap shapes the training bins only; GT at the end of its bin; nearest-neighbour count frames.
    assert plain["bin_cap_splits"] == ["train"]
    assert (plain["gt_timing"], plain["count_remap"]) == ("bin_end", "nearest")


def test_the_cap_ends_training_bins_early_and_leaves_the_other_splits_uniform(tiny_root, tmp_path):
    from evdepth.data.cache import ensure_dataset
    from evdepth.data.format import SequenceFile

    write_sequence(tiny_root / "train" / "seq_v")
    cfg = config(
        tiny_root, bin_cap=2, bin_cap_splits=["train"], sequences={"train": ["seq_a"], "val": ["seq_v"]}
    )
    cached = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    with SequenceFile(cached.files["train"][0]) as train, SequenceFile(cached.files["val"][0]) as val:
        counts = np.diff(train.offsets)
        # 6 events in the image within one 10 ms span: capped at 2 a bin (ended early), none discarded.
        assert counts.max() <= 2 and counts.sum() == 6 and train.n_bins > 1
        assert np.all(np.diff(train.t_edges[:-1]) < 0.01)  # every bin but the last ended before 10 ms
        # The validation bins are not capped: one bin (the span is shorter than 10 ms) holds all 6.
        np.testing.assert_array_equal(np.diff(val.offsets), [6])
        assert train.attrs["bin_cap"] == 2 and val.attrs["bin_cap"] is None
    with pytest.raises(EvdepthInputError, match=r"dataset\.bin_cap_splits.*\['training'\]"):
        ensure_dataset({**cfg, "bin_cap_splits": ["training"]}, cache_root=tmp_path / "c2", num_workers=0)


def test_a_missing_sequence_names_the_folder_and_the_sequences_there(tiny_root):
    with pytest.raises(EvdepthInputError) as info:
        dsec.validate(config(tiny_root, sequences={"train": ["seq_a", "zurich_city_04_a"]}))
    message = str(info.value)
    assert "\n" not in message and "zurich_city_04_a" in message
    assert f"(sequences in {tiny_root / 'train'}: seq_a)" in message


def test_a_sequence_converts_into_the_cache_with_depth_at_the_nearest_edges(tiny_root, tmp_path):
    import h5py

    from evdepth.data.cache import ensure_dataset

    cfg = config(tiny_root, bin_duration=0.001, sequences={"train": ["seq_a"]})
    cached = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    [entry] = cached.manifest["splits"]["train"]
    # The rectify map sends raw row 0 to y = -0.5: the first event (y = 0) is outside, the others are in.
    assert (entry["events_outside"], entry["n_events"], entry["depth_frames"]) == (1, 6, 2)
    with h5py.File(cached.files["train"][0], "r") as f:
        t_edges = f["bins/t_edges"][...]
        np.testing.assert_array_equal(f["events/t"][...], (EVENTS[1:, 0] + T_OFFSET) / 1e6)
        np.testing.assert_allclose(f["events/x"][...], 0.5 * EVENTS[1:, 1] + 0.25 * EVENTS[1:, 2])
        np.testing.assert_allclose(f["events/y"][...], EVENTS[1:, 2] - 0.5)
        edges = f["gt/depth_edges"][...]
        depth = f["gt/depth"][...]
    # Bins of 1 ms from t_start = 5.0001 s; the frames at 5.001 s and 5.002 s go to the nearest edges.
    np.testing.assert_array_equal(edges, [np.argmin(abs(t_edges - 5.001)), np.argmin(abs(t_edges - 5.002))])
    assert depth[edges[0], 1, 2] == pytest.approx(5.0) and depth[edges[1], 2, 4] == pytest.approx(2.5)


def test_disparity_gt_is_scored_at_the_end_of_the_bin_holding_it(tiny_root, tmp_path):
    from evdepth.data.cache import ensure_dataset
    from evdepth.data.format import SequenceFile

    # 2.5 ms bins from 5.0001 s: the frames at 5.001 s and 5.002 s both lie in bin 0; the later one is scored
    # at its end (edge 1). The nearest edge would take 5.001 s to edge 0.
    cfg = config(tiny_root, bin_duration=0.0025, gt_timing="bin_end", sequences={"train": ["seq_a"]})
    cached = ensure_dataset(cfg, cache_root=tmp_path / "cache", num_workers=0, progress=False)
    with SequenceFile(cached.files["train"][0]) as sf:
        np.testing.assert_array_equal(sf.depth_edges, [1])
        np.testing.assert_allclose(sf.depth_times, [5.002])
        assert sf.read_gt(0, 2)["depth"][1, 2, 4] == pytest.approx(2.5)  # f*b / 4 px
    nearest = ensure_dataset({**cfg, "gt_timing": "nearest_edge"}, cache_root=tmp_path / "c2", num_workers=0)
    with SequenceFile(nearest.files["train"][0]) as sf:
        np.testing.assert_array_equal(sf.depth_edges, [0, 1])


def _events_file_with(path: Path, name: str, data: np.ndarray) -> None:
    """Replace dataset ``name`` of the events file ``path``."""
    import h5py

    with h5py.File(path, "r+") as f:
        del f[name]
        f.create_dataset(name, data=data)


def _float_events(column: int) -> np.ndarray:
    values = EVENTS[:, column].astype(np.float64) + 0.5
    values[0] = np.nan if column == 0 else values[0]
    return values


# One row per bad events file (issue 30): the dataset replaced, its new content, the words of the error naming
# the file. A float t or x was truncated silently, a NaN time reported as -9223372036854775808.
BAD_EVENT_FILES = {
    "float t with a NaN": ("events/t", lambda: _float_events(0), r"events/t'.*integers.*dtype float64"),
    "float x": ("events/x", lambda: _float_events(1), r"events/x'.*integers.*dtype float64"),
    "empty t_offset": ("t_offset", lambda: np.zeros(0, np.int64), r"t_offset'.*non-empty integers.*0 values"),
    "float t_offset": ("t_offset", lambda: np.float64(1.5), r"t_offset'.*non-empty integers.*float64"),
}


@pytest.mark.parametrize("case", BAD_EVENT_FILES, ids=list(BAD_EVENT_FILES))
def test_bad_event_files_are_named(tiny_root, case):
    name, data, words = BAD_EVENT_FILES[case]
    _events_file_with(tiny_root / "train" / "seq_a" / "events" / "left" / "events.h5", name, data())
    with pytest.raises(EvdepthInputError, match=rf"events\.h5: field '{words}"):
        dsec.recordings(config(tiny_root))


BAD_CALIBRATIONS = {
    "fractional resolution": (lambda: calibration_doc(rect=(RAW_W + 0.5, RAW_H)), r"camRect0\.resolution"),
    "negative resolution": (lambda: calibration_doc(raw=(-RAW_W, -RAW_H)), r"cam0\.resolution.*>= 1"),
}


@pytest.mark.parametrize("case", BAD_CALIBRATIONS, ids=list(BAD_CALIBRATIONS))
def test_bad_calibration_values_are_named(tmp_path, case):
    doc, words = BAD_CALIBRATIONS[case]
    folder = write_sequence(tmp_path / "train" / "seq_a", calib=doc())
    with pytest.raises(EvdepthInputError, match=rf"cam_to_cam\.yaml: field 'intrinsics\.{words}"):
        read_calibration(folder / "calibration" / "cam_to_cam.yaml")


def test_a_focal_baseline_without_float32_depths_names_the_q_matrix():
    Q = np.zeros((4, 4))
    Q[2, 3], Q[3, 2] = 1e36, 1e-10  # f·b = 1e46: depth overflows float32 (it named the cache's gt/depth)
    with pytest.raises(EvdepthInputError, match=r"cam_to_cam\.yaml: field 'Q'.*finite positive depths"):
        focal_baseline_from_q(Q, 1e36, Path("cam_to_cam.yaml"), "Q")


def test_evaluating_an_empty_split_names_the_sequences_key(tiny_root, tmp_path):
    """``evdepth-eval dataset=dsec split=val`` with no validation sequence names ``dataset.sequences.val``,
    the key a user sets (it named ``dataset.splits.val``, the synthetic datasets' key)."""
    from evdepth.apps.eval import held_out_files
    from evdepth.eval.protocol import HeldOutProtocol

    cfg = OmegaConf.create({"data_path": None, "cache_root": str(tmp_path / "cache"), "num_workers": 0})
    cfg.progress = False
    protocol = HeldOutProtocol(config(tiny_root), "val", None, None, window=2, base=1)
    with pytest.raises(EvdepthInputError, match=r"dataset\.sequences\.val: field 'val'.*at least one"):
        held_out_files(cfg, protocol)


def test_the_test_split_is_evaluated_without_the_training_folders(tiny_root, tmp_path):
    """``evdepth-eval dataset=dsec split=test`` (the benchmark submission) on a root holding only the test
    sequences: the test split alone is converted (issue 32: every training folder was required)."""
    import shutil

    from evdepth.data.selection import select_sequence_files

    shutil.rmtree(tiny_root / "train")
    files, source = select_sequence_files(
        None, "test", config(tiny_root), tmp_path / "cache", num_workers=0, progress=False
    )
    assert [dsec_name(f) for f in files] == ["seq_b"] and source.endswith("(test)")
    with pytest.raises(EvdepthInputError, match=r"dataset\.sequences\.train: field 'seq_a'"):
        select_sequence_files(
            None, "train", config(tiny_root), tmp_path / "cache", num_workers=0, progress=False
        )


def dsec_name(path: Path) -> str:
    import json

    import h5py

    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["provenance"])["sequence"]
