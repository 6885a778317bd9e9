"""The UZH-FPV reader against tiny files written in the dataset's exact layouts (events.txt, groundtruth.txt,
Kalibr camchain)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from source_helpers import write_uzh_camchain, write_uzh_sequence

from evdepth.data.sources import uzh_fpv
from evdepth.errors import EvdepthInputError

RAW_H, RAW_W = 12, 16
FU, FV, PU, PV = 20.0, 22.0, 7.5, 5.5
# Known events (t [s], x, y, p 0/1).
EVENTS = [
    (10.0, 0, 0, 1),
    (10.2, 15, 11, 0),
    (10.5, 3, 4, 1),
    (10.5, 4, 4, 0),
    (10.9, 8, 6, 1),
    (11.25, 2, 9, 0),
]
# T_cam_imu: camera axes rotated 90 degrees about z from the IMU's, offset 0.1 m.
T_CAM_IMU = [[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
S = float(np.sqrt(0.5))
GROUNDTRUTH = [(0, 10.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0), (1, 10.5, 1.5, 2.0, 3.0, 0.0, 0.0, S, S)]


def write_camchain(
    path: Path, model: str = "pinhole", distortion: str = "equidistant", resolution=(RAW_W, RAW_H)
):
    write_uzh_camchain(path, (FU, FV, PU, PV), resolution, T_CAM_IMU, model, distortion)


def write_sequence(folder: Path, events=EVENTS) -> None:
    write_uzh_sequence(folder, np.array(events), np.array(GROUNDTRUTH))


def config(root: Path, **overrides) -> dict:
    cfg = {
        "kind": "uzh_fpv",
        "name": "uzh_tiny",
        "root": str(root),
        "calibration": "calib",
        "raw_height": RAW_H,
        "raw_width": RAW_W,
        "crop": [2, 2, 10, 14],
        "subsample": 2,
        "height": 4,
        "width": 6,
        "start_offset": 0.4,
        "bin_duration": 0.01,
        "bin_cap": None,
        "min_events_per_bin": 10,
        "chunk_lines": 3,
        "sequences": {"train": ["flight_a"], "val": [], "test": []},
    }
    cfg.update(overrides)
    return cfg


@pytest.fixture
def tiny_root(tmp_path: Path) -> Path:
    write_camchain(tmp_path / "calib" / "camchain-imucam-tiny.yaml")
    write_sequence(tmp_path / "flight_a")
    return tmp_path


def test_events_come_back_exactly_in_bounded_chunks(tiny_root):
    [(split, rec)] = uzh_fpv.recordings(config(tiny_root))
    assert (split, rec.name) == ("train", "flight_a")
    chunks = list(rec.events())
    assert max(len(c) for c in chunks) <= 3  # the header line counts as one of the 3 lines read
    np.testing.assert_array_equal(np.concatenate([c.t for c in chunks]), [e[0] for e in EVENTS])
    np.testing.assert_array_equal(np.concatenate([c.x for c in chunks]), [e[1] for e in EVENTS])
    np.testing.assert_array_equal(np.concatenate([c.y for c in chunks]), [e[2] for e in EVENTS])
    np.testing.assert_array_equal(np.concatenate([c.p for c in chunks]), [1, -1, 1, -1, 1, -1])
    assert rec.t_start == pytest.approx(10.4) and 11.25 < rec.t_end < 11.25 + 1e-9
    assert rec.provenance["timeshift_cam_imu"] == 0.002 and rec.provenance["crop"] == [2, 2, 10, 14]


def test_equidistant_rectification_crop_and_subsampling_match_a_hand_computed_map(tiny_root):
    cam = uzh_fpv.recordings(config(tiny_root))[0][1].camera
    assert (cam.height, cam.width, cam.raw_height, cam.raw_width, cam.subsample) == (4, 6, RAW_H, RAW_W, 2)
    # K: the raw pinhole K, shifted by the crop (2, 2) and halved with pixel-area centres.
    cx, cy = (PU - 2 + 0.5) / 2 - 0.5, (PV - 2 + 0.5) / 2 - 0.5
    np.testing.assert_allclose(cam.K, [[FU / 2, 0, cx], [0, FV / 2, cy], [0, 0, 1]])
    # Equidistant with k = 0: the distorted radius is theta, the undistorted one tan(theta).
    x, y = 13.0, 2.0
    a, b = (x - PU) / FU, (y - PV) / FV
    r_d = np.hypot(a, b)
    scale = np.tan(r_d) / r_d
    rect_x, rect_y = PU + FU * a * scale, PV + FV * b * scale
    expected = ((rect_x - 2 + 0.5) / 2 - 0.5, (rect_y - 2 + 0.5) / 2 - 0.5)
    np.testing.assert_allclose(cam.raw_to_rect[int(y), int(x)], expected, atol=1e-4)
    # The principal point is a fixed point of the map.
    np.testing.assert_allclose(
        cam.raw_to_rect[5, 7], ((7 - 2 + 0.5) / 2 - 0.5, (5 - 2 + 0.5) / 2 - 0.5), atol=1e-4
    )


def test_ground_truth_becomes_camera_to_world_through_t_cam_imu(tiny_root):
    times, cam_to_world = uzh_fpv.recordings(config(tiny_root))[0][1].poses
    np.testing.assert_array_equal(times, [10.0, 10.5])
    # inv(T_cam_imu) = [R^T | -R^T t] = rotation [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], translation (0, 0.1, 0).
    R_imu_cam = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(cam_to_world[0, :3, :3], R_imu_cam, atol=1e-12)
    np.testing.assert_allclose(cam_to_world[0, :3, 3], [1.0, 2.1, 3.0], atol=1e-12)
    # Second pose: body yawed by 90 degrees, so the camera offset (0, 0.1, 0) turns into (-0.1, 0, 0).
    R_z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(cam_to_world[1, :3, :3], R_z90 @ R_imu_cam, atol=1e-12)
    np.testing.assert_allclose(cam_to_world[1, :3, 3], [1.4, 2.0, 3.0], atol=1e-12)
    assert uzh_fpv.recordings(config(tiny_root))[0][1].depth is None


def test_missing_files_and_keys_are_named(tiny_root):
    with pytest.raises(EvdepthInputError, match=r"dataset\.sequences\.train: field 'flight_b'"):
        uzh_fpv.recordings(config(tiny_root, sequences={"train": ["flight_b"]}))
    (tiny_root / "flight_a" / "groundtruth.txt").unlink()
    # A flight without GT trains (the paper's indoor_forward_{8,11,12}_davis), unless its split needs GT.
    [(_, rec)] = uzh_fpv.recordings(config(tiny_root))
    assert rec.poses is None and rec.provenance["groundtruth"] is None
    with pytest.raises(EvdepthInputError, match=r"groundtruth\.txt.*no such file"):
        uzh_fpv.recordings(config(tiny_root, require_gt=["train"]))
    (tiny_root / "flight_a" / "events.txt").unlink()
    with pytest.raises(EvdepthInputError, match=r"events\.txt.*no such file"):
        uzh_fpv.recordings(config(tiny_root))
    doc = yaml.safe_load((tiny_root / "calib" / "camchain-imucam-tiny.yaml").read_text())
    del doc["cam0"]["T_cam_imu"]
    write_sequence(tiny_root / "flight_c")
    (tiny_root / "calib" / "camchain-imucam-tiny.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(EvdepthInputError, match=r"camchain-imucam-tiny\.yaml: field 'cam0\.T_cam_imu'"):
        uzh_fpv.recordings(config(tiny_root, sequences={"train": ["flight_c"]}))


@pytest.mark.parametrize(
    ("model", "distortion", "message"),
    [
        ("omni", "equidistant", r"cam0\.camera_model.*'pinhole'.*'omni'"),
        ("pinhole", "fov", r"distortion_model.*'fov'"),
    ],
)
def test_unknown_camera_models_are_named(tmp_path, model, distortion, message):
    write_camchain(tmp_path / "calib" / "camchain.yaml", model=model, distortion=distortion)
    write_sequence(tmp_path / "flight_a")
    with pytest.raises(EvdepthInputError, match=message):
        uzh_fpv.recordings(config(tmp_path))


def test_a_calibration_for_another_resolution_is_an_error(tmp_path):
    write_camchain(tmp_path / "calib" / "camchain.yaml", resolution=(346, 260))
    write_sequence(tmp_path / "flight_a")
    with pytest.raises(
        EvdepthInputError, match=r"camchain\.yaml: field 'cam0\.resolution'.*\[16, 12\].*\[346, 260\]"
    ):
        uzh_fpv.recordings(config(tmp_path))


def test_timestamps_going_backwards_and_bad_lines_are_named(tmp_path):
    write_camchain(tmp_path / "calib" / "camchain.yaml")
    events = list(EVENTS)
    events[4] = (10.3, 8, 6, 1)  # after 10.5
    write_sequence(tmp_path / "flight_a", events=events)
    rec = uzh_fpv.recordings(config(tmp_path))[0][1]
    with pytest.raises(EvdepthInputError, match=r"events\.txt: field 't'.*10\.3 after 10\.5 at event 4"):
        list(rec.events())
    write_sequence(tmp_path / "flight_b")
    events_txt = tmp_path / "flight_b" / "events.txt"
    with events_txt.open("a") as f:
        f.write("11.5 3 x 1\n")  # line 8, after the header and the 6 events
    with pytest.raises(EvdepthInputError, match=r"events\.txt: field 'lines 8-8'.*four numbers"):
        list(uzh_fpv.iter_events(events_txt, 7, RAW_H, RAW_W))
    with pytest.raises(EvdepthInputError, match=r"events\.txt: field 'x'.*\[0, 4\), found 15\.0 at event 1"):
        list(uzh_fpv.iter_events(events_txt, 3, RAW_H, 4))


def test_the_dataset_config_composes_with_evdepth_train():
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["dataset=uzh_fpv", "dataset.root=/data/uzh_fpv"])
    plain = OmegaConf.to_container(cfg.dataset, resolve=True)
    assert plain["kind"] == "uzh_fpv" and plain["root"] == "/data/uzh_fpv"
    assert plain["crop"] == [2, 13, 258, 333] and plain["subsample"] == 2
    top, left, bottom, right = plain["crop"]
    assert ((bottom - top) // 2, (right - left) // 2) == (plain["height"], plain["width"]) == (128, 160)
    assert (plain["bin_duration"], plain["start_offset"]) == (0.01, 30.0)
    assert plain["start_offsets"] == {"indoor_forward_12_davis": 20.0}
    assert plain["preprocess"] == "raw_crop_subsample" and plain["require_gt"] == ["val", "test"]
    assert plain["sequences"]["val"] and not set(plain["sequences"]["train"]) & set(plain["sequences"]["val"])


def test_a_flight_converts_into_the_cache_from_the_start_offset_with_poses(tiny_root, tmp_path):
    import h5py

    from evdepth.data.cache import ensure_dataset

    cached = ensure_dataset(
        config(tiny_root, bin_duration=0.25), cache_root=tmp_path / "c", num_workers=0, progress=False
    )
    [entry] = cached.manifest["splits"]["train"]
    with h5py.File(cached.files["train"][0], "r") as f:
        t = f["events/t"][...]
        t_edges = f["bins/t_edges"][...]
        cam_pose = f["gt/cam_pose"][...]
        K = f["calib/K"][...]
    # Events before 10.0 + 0.4 s are left out. Of the rest, raw (2, 9) rectifies left of column 2 (the
    # fisheye undistortion pushes it outwards: 2 - 5.5 * (tan(r) / r - 1) < 2), outside the crop.
    np.testing.assert_array_equal(t, [10.5, 10.5, 10.9])
    assert entry["n_events"] == 3 and entry["events_outside"] == 1
    # 0.25 s bins from 10.4 s; the last one ends just past the last event (11.25 s).
    np.testing.assert_allclose(t_edges, [10.4, 10.65, 10.9, 11.15, 11.25], atol=1e-9)
    np.testing.assert_allclose(K, [[10.0, 0, 2.5], [0, 11.0, 1.5], [0, 0, 1]])  # (7.5 - 2 + 0.5) / 2 - 0.5
    assert cam_pose.shape == (len(t_edges), 4, 4)


def test_the_authors_raw_crop_keeps_every_second_pixel_and_counts_the_rest(tiny_root):
    # Crop rows 2..10, columns 2..14 of the 12 x 16 sensor, every second pixel: a 4 x 6 raw grid.
    cfg = config(tiny_root, preprocess="raw_crop_subsample", start_offset=0.0)
    [(_, rec)] = uzh_fpv.recordings(cfg)
    cam = rec.camera
    assert (cam.height, cam.width, cam.raw_height, cam.raw_width, cam.subsample) == (4, 6, 4, 6, 1)
    # K: the raw K shifted by the crop, then halved (index convention: raw x = 2 + 2 x').
    np.testing.assert_allclose(cam.K, [[FU / 2, 0, (PU - 2) / 2], [0, FV / 2, (PV - 2) / 2], [0, 0, 1]])
    chunks = list(rec.events())
    x, y = np.concatenate([c.x for c in chunks]), np.concatenate([c.y for c in chunks])
    # EVENTS: (0, 0) and (15, 11) lie outside the crop; (3, 4): x - 2 odd, dropped; (4, 4) -> (1, 1);
    # (8, 6) -> (3, 2); (2, 9): y - 2 odd, dropped.
    np.testing.assert_array_equal(x, [1, 3])
    np.testing.assert_array_equal(y, [1, 2])
    np.testing.assert_array_equal(np.concatenate([c.t for c in chunks]), [10.5, 10.9])
    assert rec.provenance["left_out_by_preprocess"] == {
        "events_outside_crop": 2,
        "events_on_skipped_pixels": 2,
    }
    # Rectifying the grid (k = 0): its principal point is a fixed point.
    cx, cy = (PU - 2) / 2, (PV - 2) / 2
    np.testing.assert_allclose(cam.raw_to_rect[int(cy), int(cx)], [int(cx), int(cy)], atol=0.1)


def test_the_two_preprocessings_differ_by_the_skipped_pixels_event_count(tmp_path):
    """One event on every raw pixel of the sensor: the authors' way keeps 1 in 4 of the crop's events."""
    write_camchain(tmp_path / "calib" / "camchain.yaml")
    ys, xs = np.mgrid[0:RAW_H, 0:RAW_W]
    events = [
        (10.0 + 1e-3 * i, int(x), int(y), 1)
        for i, (x, y) in enumerate(zip(xs.ravel(), ys.ravel(), strict=True))
    ]
    write_sequence(tmp_path / "flight_a", events=events)
    authors = uzh_fpv.recordings(config(tmp_path, preprocess="raw_crop_subsample", start_offset=0.0))[0][1]
    kept = sum(len(c) for c in authors.events())
    assert kept == 4 * 6 and authors.provenance["left_out_by_preprocess"] == {
        "events_outside_crop": RAW_H * RAW_W - 8 * 12,
        "events_on_skipped_pixels": 8 * 12 - 4 * 6,
    }
    pooled = uzh_fpv.recordings(config(tmp_path, preprocess="rectify_crop_pool", start_offset=0.0))[0][1]
    assert sum(len(c) for c in pooled.events()) == RAW_H * RAW_W  # all read; the converter keeps the crop's


def test_per_sequence_start_offsets_and_bad_values_are_named(tiny_root):
    cfg = config(tiny_root, start_offsets={"flight_a": 0.75})
    assert uzh_fpv.recordings(cfg)[0][1].t_start == pytest.approx(10.75)
    with pytest.raises(EvdepthInputError, match=r"dataset\.start_offsets\.flight_a"):
        uzh_fpv.validate(config(tiny_root, start_offsets={"flight_a": -1.0}))
    with pytest.raises(EvdepthInputError, match=r"dataset\.preprocess.*'pool'"):
        uzh_fpv.validate(config(tiny_root, preprocess="pool"))
    with pytest.raises(EvdepthInputError, match=r"dataset\.require_gt"):
        uzh_fpv.validate(config(tiny_root, require_gt=["training"]))


def test_a_missing_flight_names_the_folder_and_the_flights_there(tiny_root):
    with pytest.raises(EvdepthInputError) as info:
        uzh_fpv.validate(config(tiny_root, sequences={"train": ["flight_a", "indoor_forward_8_davis"]}))
    assert f"no sequence 'indoor_forward_8_davis' there (sequences in {tiny_root}: calib, flight_a)" in str(
        info.value
    )


def test_the_authors_preprocessing_converts_with_its_left_out_events_in_the_provenance(tiny_root, tmp_path):
    from evdepth.data.cache import ensure_dataset
    from evdepth.data.format import SequenceFile

    cfg = config(tiny_root, preprocess="raw_crop_subsample", start_offset=0.0, bin_duration=0.5)
    cfg |= {"count_remap": "nearest", "gt_timing": "bin_end"}
    cached = ensure_dataset(cfg, cache_root=tmp_path / "c", num_workers=0, progress=False)
    with SequenceFile(cached.files["train"][0]) as sf:
        left_out = sf.attrs["left_out_by_preprocess"]
        assert left_out == {"events_outside_crop": 2, "events_on_skipped_pixels": 2}
        np.testing.assert_array_equal(sf.read_sequence().events.t, [10.5, 10.9])
        assert sf.raw_remap.interpolation == "nearest" and (sf.height, sf.width) == (4, 6)


def test_the_format_is_what_the_root_holds_and_both_need_a_choice(tiny_root):
    """A sequence folder (text) or ``<sequence>.bag``; with both, one line names them and ``dataset.format``;
    a missing sequence lists the folders and bags there."""
    assert uzh_fpv.sequence_format(tiny_root, "flight_a", config(tiny_root, format=None)) == "text"
    (tiny_root / "flight_a.bag").write_bytes(b"")
    with pytest.raises(
        EvdepthInputError, match=r"field 'dataset\.format'.*flight_a\.bag, or dataset\.format=text\|bag"
    ):
        uzh_fpv.validate(config(tiny_root, format=None))
    (tiny_root / "flight_b.bag").write_bytes(b"")
    with pytest.raises(EvdepthInputError, match=r"no sequence 'flight_c'.*: calib, flight_a, flight_b"):
        uzh_fpv.validate(config(tiny_root, sequences={"train": ["flight_c"]}, format=None))
    with pytest.raises(EvdepthInputError, match=r"no sequence 'flight_b'.*: calib, flight_a\)"):
        uzh_fpv.validate(config(tiny_root, sequences={"train": ["flight_b"]}, format="text"))
