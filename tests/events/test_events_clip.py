"""make_clip / Clip: frames per bin, zero frames for empty bins, shape and order checks."""

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.events.clip import Clip, make_clip
from evdepth.events.types import Events

H, W = 6, 8
K = np.array([[10.0, 0, 3.5], [0, 10.0, 2.5], [0, 0, 1]])


def _bin(t0, n, x=1.0, y=2.0, p=1, dt=1e-4):
    return Events(t0 + dt * np.arange(n), np.full(n, x), np.full(n, y), np.full(n, p))


def test_frames_and_empty_bins():
    tied = Events(np.full(15, 0.025), np.ones(15), np.ones(15), np.ones(15))
    bins = [_bin(0.0, 12, p=-1), _bin(0.01, 9), tied, _bin(0.03, 10, x=7.0, y=5.0)]
    clip = make_clip(bins, K, H, W)
    assert clip.frames.shape == (4, 2, H, W) and clip.frames.dtype == np.float32
    assert clip.frames[0, 0, 2, 1] == 12 and clip.frames[0].sum() == 12  # negative channel
    assert not clip.frames[1].any()  # 9 events < 10: empty
    assert not clip.frames[2].any()  # t_last == t_first: empty
    assert clip.frames[3, 1, 5, 7] == 10
    assert len(clip.events[1]) == 9  # events of empty bins are kept, not dropped
    assert make_clip(bins, K, H, W, min_events=5).frames[1, 1, 2, 1] == 9
    assert clip.n_bins == 4


def test_gt_shapes_are_checked_by_name():
    bins = [_bin(0.0, 12), _bin(0.01, 12)]
    clip = make_clip(
        bins,
        K,
        H,
        W,
        depth=np.ones((3, H, W)),
        rel_pose=np.zeros((2, 6)),
        t_edges=np.array([0.0, 0.01, 0.02]),
    )
    assert clip.depth.dtype == np.float32 and clip.rel_pose.dtype == np.float32
    with pytest.raises(EvdepthInputError, match="'depth'"):
        make_clip(bins, K, H, W, depth=np.ones((2, H, W)))
    with pytest.raises(EvdepthInputError, match="'flow_bwd'"):
        make_clip(bins, K, H, W, flow_bwd=np.ones((2, 2, H, W + 1)))
    with pytest.raises(EvdepthInputError, match="'rel_pose'"):
        make_clip(bins, K, H, W, rel_pose=np.zeros((2, 7)))
    with pytest.raises(EvdepthInputError, match="'K'"):
        make_clip(bins, np.eye(2), H, W)
    with pytest.raises(EvdepthInputError, match="'disparity'"):
        make_clip(bins, K, H, W, disparity=np.ones((3, H, W)))
    with pytest.raises(EvdepthInputError, match="'frames'"):
        Clip(events=bins, frames=np.zeros((3, 2, H, W)), K=K, height=H, width=W)


def test_event_checks_name_bin_and_field():
    with pytest.raises(EvdepthInputError, match=r"events\[1\].*'t'"):
        make_clip([_bin(0.0, 12), _bin(0.0005, 12)], K, H, W)  # bin 1 starts before bin 0 ends
    with pytest.raises(EvdepthInputError, match=r"events\[0\].*'t'.*sorted"):
        make_clip([Events(np.array([0.1, 0.0]), np.ones(2), np.ones(2), np.ones(2))], K, H, W)
    with pytest.raises(EvdepthInputError, match=r"events\[1\].*'x'"):
        make_clip([_bin(0.0, 12), _bin(0.01, 3, x=float(W))], K, H, W)  # also for empty bins
    with pytest.raises(EvdepthInputError, match=r"events\[0\].*'p'"):
        make_clip([Events(np.zeros(2), np.ones(2), np.ones(2), np.ones(3))], K, H, W)
    with pytest.raises(EvdepthInputError, match="t_edges"):
        make_clip([_bin(0.0, 12)], K, H, W, t_edges=np.array([0.0005, 0.01]))
