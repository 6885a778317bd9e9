"""read_clip: the one reader of a clip of bins [start, stop) from a sequence file."""

from __future__ import annotations

import numpy as np
import pytest

from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile, write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.events.frames import count_frame


def test_clip_matches_the_sequence_it_was_read_from(tmp_path, make_sequence):
    seq = make_sequence(n_bins=12, per_bin=30)
    path = write_sequence(tmp_path / "s.h5", seq)
    with SequenceFile(path) as sf:
        clip = read_clip(sf, 3, 7, min_events=1)
    assert clip.n_bins == 4
    for j, ev in enumerate(clip.events):
        a, b = seq.bins.offsets[3 + j], seq.bins.offsets[4 + j]
        np.testing.assert_array_equal(ev.t, seq.events.t[a:b])
        np.testing.assert_array_equal(ev.x, seq.events.x[a:b])
        # Frames are the count frames of the bin's own events (independent count).
        expected = count_frame(seq.events.x[a:b], seq.events.y[a:b], seq.events.p[a:b], seq.height, seq.width)
        np.testing.assert_array_equal(clip.frames[j], expected)
    np.testing.assert_array_equal(clip.t_edges, seq.bins.t_edges[3:8])
    np.testing.assert_array_equal(clip.depth, seq.depth[3:8])  # per edge: stop + 1
    np.testing.assert_array_equal(clip.rel_pose, seq.rel_pose[3:7])  # per bin
    np.testing.assert_array_equal(clip.flow_bwd, seq.flow_bwd[3:7])
    np.testing.assert_array_equal(clip.K, seq.K)


def test_selected_gt_only_and_empty_bins_zero(tmp_path, make_sequence):
    seq = make_sequence(n_bins=6, per_bin=5)
    path = write_sequence(tmp_path / "s.h5", seq)
    with SequenceFile(path) as sf:
        clip = read_clip(sf, 0, 6, gt_fields=("depth",), min_events=1000)
    assert clip.depth is not None and clip.rel_pose is None and clip.flow is None and clip.flow_bwd is None
    assert not clip.frames.any()  # every bin has fewer than min_events events: zero frames
    assert sum(len(ev) for ev in clip.events) == len(seq.events)  # but no event is dropped


def test_bad_range_and_fields_are_named(tmp_path, make_sequence):
    path = write_sequence(tmp_path / "s.h5", make_sequence(n_bins=6))
    with SequenceFile(path) as sf:
        with pytest.raises(EvdepthInputError, match="bins"):
            read_clip(sf, 4, 7)
        with pytest.raises(EvdepthInputError, match="cam_pose"):
            read_clip(sf, 0, 2, gt_fields=("cam_pose",))  # not a clip field
        with pytest.raises(EvdepthInputError, match="disparity"):
            read_clip(sf, 0, 2, gt_fields=("disparity",))
