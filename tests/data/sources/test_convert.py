"""convert_recording: streamed binning, rectification, outside counts, sparse depth, poses, bad input."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from source_helpers import chunked_recording, identity_camera

from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile
from evdepth.data.sources.binner import StreamBinner
from evdepth.data.sources.convert import convert_recording
from evdepth.data.sources.recording import CropBox, DepthFrame, crop_and_subsample
from evdepth.errors import EvdepthInputError
from evdepth.events.binning import bin_events

H, W = 4, 6
# t [s], x, y, p: 3 events in bin 0 ([0, 0.25)), 2 in bin 1, none in bin 2, 1 in bin 3 (4 bins over [0, 1)).
T = np.array([0.0, 0.1, 0.2, 0.3, 0.35, 0.9])
X = np.array([0, 1, 5, 2, 2, 3])
Y = np.array([0, 1, 3, 2, 2, 1])
P = np.array([1, -1, 1, 1, 1, -1])


def test_stream_binner_equals_bin_events_for_any_chunking() -> None:
    rng = np.random.default_rng(3)
    for trial in range(60):
        t = np.sort(np.round(rng.uniform(0, 0.99, rng.integers(0, 200)), 2 + trial % 3))
        cap, duration = (None, 1, 4, 9)[trial % 4], (0.05, 0.013, 0.3)[trial % 3]
        expected = bin_events(t, duration, cap, t_start=0.0, t_end=1.0)
        binner = StreamBinner(duration, cap, 0.0, 1.0)
        cuts = np.sort(rng.integers(0, len(t) + 1, 5))
        for part in np.split(t, cuts):
            binner.add(part)
        got = binner.finish()
        np.testing.assert_array_equal(got.offsets, expected.offsets)
        np.testing.assert_array_equal(got.t_edges, expected.t_edges)


def test_convert_writes_known_events_bins_and_frames(tmp_path) -> None:
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, chunk=4)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    assert (report.events_read, report.events_written, report.events_outside, report.bins) == (6, 6, 0, 4)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        np.testing.assert_array_equal(sf.offsets, [0, 3, 5, 5, 6])
        np.testing.assert_array_equal(sf.t_edges, [0.0, 0.25, 0.5, 0.75, 1.0])
        seq = sf.read_sequence()
        np.testing.assert_array_equal(seq.events.t, T)
        np.testing.assert_array_equal(seq.events.x, X)
        np.testing.assert_array_equal(seq.events.p, P)
        np.testing.assert_array_equal(np.concatenate([x for x, _ in sf.read_raw_xy(0, 4)]), X)
        clip = read_clip(sf, 0, 2, min_events=1)
        # Identity remap: the count frame of bin 1 is 2 positive events at (x=2, y=2).
        assert clip.frames[1, 1, 2, 2] == 2.0 and clip.frames[1].sum() == 2.0
        assert clip.frames[0, 0, 1, 1] == 1.0 and clip.frames[0, 1, 3, 5] == 1.0
        assert sf.attrs["conversion"]["events_outside"] == 0


def test_events_rectifying_outside_are_counted_not_dropped_silently(tmp_path) -> None:
    # Crop columns 1..5 and rows 0..3: raw x = 0 falls outside (one event), x = 5 stays (x_out = 4).
    camera = crop_and_subsample(identity_camera(H, W), CropBox(0, 1, 4, 6))
    rec = chunked_recording(camera, T, X, Y, P)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    assert (report.events_outside, report.events_written, report.events_read) == (1, 5, 6)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        assert sf.attrs["conversion"]["events_outside"] == 1
        np.testing.assert_array_equal(sf.read_sequence().events.x, X[1:] - 1)


def test_span_trims_and_counts_events_before_and_after(tmp_path) -> None:
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, t_start=0.05, t_end=0.5)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.2, bin_cap=None)
    assert (report.events_before_span, report.events_after_span, report.events_written) == (1, 1, 4)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        np.testing.assert_allclose(sf.t_edges, [0.05, 0.25, 0.45, 0.5])  # the last bin ends at t_end
        np.testing.assert_array_equal(sf.offsets, [0, 2, 4, 4])


def test_bin_cap_ends_bins_early(tmp_path) -> None:
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, chunk=2)
    convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.5, bin_cap=2)
    expected = bin_events(T, 0.5, 2, t_start=0.0, t_end=1.0)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        np.testing.assert_array_equal(sf.offsets, expected.offsets)
        np.testing.assert_array_equal(sf.t_edges, expected.t_edges)


def test_sparse_depth_at_nearest_edges_and_zero_elsewhere(tmp_path) -> None:
    d1, d2, d3 = (np.full((H, W), v, np.float32) for v in (2.0, 3.0, 4.0))
    d1[0, 0] = 0.0  # invalid pixel stays 0
    # 0.26 -> edge 1 (0.25); 0.3 -> edge 1 too but farther (superseded); 0.8 -> edge 3 (0.75); 1.5 outside.
    frames = [DepthFrame(0.26, d1), DepthFrame(0.3, d2), DepthFrame(0.8, d3), DepthFrame(1.5, d3)]
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, depth=frames)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    assert (report.depth_frames, report.depth_frames_superseded, report.depth_frames_outside) == (2, 1, 1)
    assert report.depth_offset_max == pytest.approx(0.05)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        np.testing.assert_array_equal(sf.depth_edges, [1, 3])
        np.testing.assert_allclose(sf.depth_times, [0.26, 0.8])
        depth = sf.read_gt(0, 4)["depth"]
        np.testing.assert_array_equal(depth[1], d1)
        np.testing.assert_array_equal(depth[3], d3)
        assert not depth[[0, 2, 4]].any()


def test_gt_at_the_end_of_the_bin_holding_its_timestamp(tmp_path) -> None:
    d1, d2, d3 = (np.full((H, W), v, np.float32) for v in (2.0, 3.0, 4.0))
    # 0.26 and 0.3 lie in bin 1 = [0.25, 0.5): the latest (0.3) is scored at its end, edge 2; 0.5 lies in
    # bin 2 = [0.5, 0.75) (an edge belongs to the bin it starts): edge 3; 1.0 = t_end is outside.
    frames = [DepthFrame(0.26, d1), DepthFrame(0.3, d2), DepthFrame(0.5, d3), DepthFrame(1.0, d3)]
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, depth=frames)
    report = convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None, gt_timing="bin_end")
    assert (report.depth_frames, report.depth_frames_superseded, report.depth_frames_outside) == (2, 1, 1)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        np.testing.assert_array_equal(sf.depth_edges, [2, 3])
        np.testing.assert_allclose(sf.depth_times, [0.3, 0.5])
        np.testing.assert_array_equal(sf.read_gt(0, 4)["depth"][2], d2)
        assert sf.attrs["gt_timing"] == "bin_end"
    # The nearest edge instead: 0.26 -> edge 1 (0.3 farther, superseded), 0.5 -> edge 2, 1.0 -> edge 4.
    convert_recording(rec, tmp_path / "near.h5", bin_duration=0.25, bin_cap=None, gt_timing="nearest_edge")
    with SequenceFile(tmp_path / "near.h5") as sf:
        np.testing.assert_array_equal(sf.depth_edges, [1, 2, 4])
    with pytest.raises(EvdepthInputError, match=r"dataset\.gt_timing.*'bin_start'"):
        convert_recording(rec, tmp_path / "bad.h5", bin_duration=0.25, bin_cap=None, gt_timing="bin_start")


def _shifted_camera(dx: float, dy: float):
    """The identity camera whose output pixels sample the raw image at (x + dx, y + dy)."""
    camera = identity_camera(H, W)
    camera.rect_to_raw = camera.rect_to_raw + np.array([dx, dy], np.float32)
    return camera


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_count_frames_remap_with_the_recorded_interpolation(tmp_path, interpolation) -> None:
    # Output pixel (u, v) samples raw (u + 0.3, v + 0.6): nearest takes raw (u, v + 1), bilinear blends.
    rec = chunked_recording(_shifted_camera(0.3, 0.6), T, X, Y, P)
    convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None, count_remap=interpolation)
    raw = np.zeros((2, H, W), np.float32)
    for x, y, p in zip(X[3:5], Y[3:5], P[3:5], strict=True):  # bin 1: two positive events at raw (2, 2)
        raw[int(p > 0), y, x] += 1
    if interpolation == "nearest":
        expected = np.zeros_like(raw)
        expected[:, :-1, :] = raw[:, 1:, :]  # v + 0.6 rounds to v + 1, u + 0.3 to u
    else:
        wx, wy = 0.3, 0.6
        pad = np.pad(raw, ((0, 0), (0, 1), (0, 1)))
        expected = (
            (1 - wx) * (1 - wy) * pad[:, :-1, :-1]
            + wx * (1 - wy) * pad[:, :-1, 1:]
            + (1 - wx) * wy * pad[:, 1:, :-1]
            + wx * wy * pad[:, 1:, 1:]
        )
    with SequenceFile(tmp_path / "seq.h5") as sf:
        assert sf.raw_remap.interpolation == interpolation and sf.attrs["count_remap"] == interpolation
        frames = read_clip(sf, 1, 2, min_events=1).frames[0]
    np.testing.assert_allclose(frames, expected, atol=1 / 32)  # OpenCV's 1/32 px position quantisation
    if interpolation == "nearest":
        np.testing.assert_array_equal(frames, np.round(frames))  # integer counts
        assert frames[1, 1, 2] == 2.0


def test_files_without_an_interpolation_attribute_remap_bilinearly(tmp_path) -> None:
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P)
    convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None, count_remap="nearest")
    with h5py.File(tmp_path / "seq.h5", "a") as f:
        del f["calib/rect_to_raw"].attrs["interpolation"]
    with SequenceFile(tmp_path / "seq.h5") as sf:
        assert sf.raw_remap.interpolation == "bilinear"


def test_poses_become_relative_poses_per_bin(tmp_path) -> None:
    # Camera moving along +z at 2 m/s, rotating about y at 0.4 rad/s; poses at 0, 0.5, 1.0 s.
    def pose(t):
        a = 0.4 * t
        T_ = np.eye(4)
        T_[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
        T_[2, 3] = 2.0 * t
        return T_

    times = np.array([0.0, 0.5, 1.0])
    rec = chunked_recording(
        identity_camera(H, W), T, X, Y, P, poses=(times, np.stack([pose(t) for t in times]))
    )
    convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    with SequenceFile(tmp_path / "seq.h5") as sf:
        gt = sf.read_gt(0, 4)
    # Bin 0: inv(T(0)) T(0.25): rotation 0.1 rad about y, translation (0, 0, 0.5).
    np.testing.assert_allclose(gt["rel_pose"][0], [0, 0.1, 0, 0, 0, 0.5], atol=1e-6)
    # Bin 1: inv(T(0.25)) T(0.5): translation R(0.1)^T (0, 0, 0.5) = (-0.5 sin 0.1, 0, 0.5 cos 0.1).
    np.testing.assert_allclose(
        gt["rel_pose"][1], [0, 0.1, 0, -0.5 * np.sin(0.1), 0, 0.5 * np.cos(0.1)], atol=1e-6
    )
    np.testing.assert_allclose(gt["cam_pose"][2], pose(0.5), atol=1e-12)


def test_backwards_timestamps_name_the_file_and_the_event(tmp_path) -> None:
    t = T.copy()
    t[4] = 0.05
    rec = chunked_recording(identity_camera(H, W), t, X, Y, P, chunk=4)
    with pytest.raises(EvdepthInputError, match=r"tiny_events\.bin.*event 4: t=0\.05 < previous t=0\.3"):
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def test_events_off_the_sensor_and_bad_polarity_are_errors(tmp_path) -> None:
    x = X.copy()
    x[2] = W
    rec = chunked_recording(identity_camera(H, W), T, x, Y, P)
    with pytest.raises(EvdepthInputError, match=r"tiny_events\.bin.*'x'.*event 2: x=6"):
        convert_recording(rec, tmp_path / "a.h5", bin_duration=0.25, bin_cap=None)
    p = P.copy()
    p[5] = 0
    rec = chunked_recording(identity_camera(H, W), T, X, Y, p)
    with pytest.raises(EvdepthInputError, match=r"'p'.*event 5: p=0"):
        convert_recording(rec, tmp_path / "b.h5", bin_duration=0.25, bin_cap=None)


def test_files_without_raw_coordinates_read_as_before(tmp_path) -> None:
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P)
    path = tmp_path / "seq.h5"
    convert_recording(rec, path, bin_duration=0.25, bin_cap=None)
    with h5py.File(path, "a") as f:  # strip the raw data: an old-style file
        for key in ("events/x_raw", "events/y_raw", "calib/rect_to_raw"):
            del f[key]
    with SequenceFile(path) as sf:
        assert sf.raw_remap is None
        clip = read_clip(sf, 0, 1, min_events=1)
        assert clip.frames[0, 0, 1, 1] == 1.0 and clip.frames[0].sum() == 3.0
    assert json.loads(json.dumps(sf.attrs))["recording"] == "tiny"


def test_reader_checks_the_recorded_data_fields(tmp_path) -> None:
    frames = [DepthFrame(0.25, np.ones((H, W), np.float32))]
    path = tmp_path / "seq.h5"
    convert_recording(
        chunked_recording(identity_camera(H, W), T, X, Y, P, depth=frames),
        path,
        bin_duration=0.25,
        bin_cap=None,
    )
    with h5py.File(path, "a") as f:
        f["gt/depth_edges"][0] = 9  # beyond the last edge (4)
    with pytest.raises(EvdepthInputError, match=r"seq\.h5: field 'gt/depth_edges'.*edges in \[0, 4\]"):
        SequenceFile(path)
    with h5py.File(path, "a") as f:
        f["gt/depth_edges"][0] = 1
        del f["calib/rect_to_raw"]
    with pytest.raises(EvdepthInputError, match=r"seq\.h5: field 'calib/rect_to_raw'.*missing"):
        SequenceFile(path)


def test_a_bin_duration_whose_bins_exceed_memory_is_refused_up_front(tmp_path) -> None:
    """``dataset.bin_duration=1e-12`` on a 1 s recording would be 1e12 bins: refused before any event is read
    (issue 30: memory grew until the machine ran out), with the computed size; no file is left."""
    from evdepth.data.sources.binner import available_memory

    assert available_memory() is not None  # Linux: the check is active here
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, chunk=2)
    with pytest.raises(EvdepthInputError, match=r"dataset\.bin_duration.*1e-12 s: 1e\+12 bins.*GB\)"):
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=1e-12, bin_cap=None)
    assert list(tmp_path.iterdir()) == []


def test_poses_wholly_outside_the_events_are_refused(tmp_path) -> None:
    """GT poses on another clock than the events (issue 30: every relative pose was 0, silently)."""
    times = np.array([50.0, 51.0])
    rec = chunked_recording(identity_camera(H, W), T, X, Y, P, poses=(times, np.tile(np.eye(4), (2, 1, 1))))
    with pytest.raises(
        EvdepthInputError, match=r"tiny: poses.*overlapping the events' span.*\[50\.0, 51\.0\]"
    ):
        convert_recording(rec, tmp_path / "seq.h5", bin_duration=0.25, bin_cap=None)
    assert list(tmp_path.iterdir()) == []
