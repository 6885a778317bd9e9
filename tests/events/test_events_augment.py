"""Augmentations: involutions, and exact consistency of events, frames, K and analytic GT."""

import copy

import cv2
import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.events.augment import (
    AugmentConfig,
    augment,
    flip_left_right,
    flip_polarity,
    invert_pose,
    reverse_time,
    rodrigues,
)
from evdepth.events.bin_time import is_empty_bin, normalised_time
from evdepth.events.clip import Clip, make_clip
from evdepth.events.frames import count_frame
from evdepth.events.types import Events

H, W, L = 12, 16, 4
K = np.array([[20.0, 0.0, 7.2], [0.0, 21.0, 5.9], [0.0, 0.0, 1.0]])


# --- a tiny analytic scene: a slanted plane seen by a moving camera (numpy reference geometry) ---


def _grid():
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return np.stack([u, v], axis=-1)  # (H, W, 2)


def _rot(omega):
    return cv2.Rodrigues(np.asarray(omega, dtype=np.float64).reshape(3, 1))[0]


def _backproject(K, depth):
    g = _grid()
    pix = np.concatenate([g, np.ones((H, W, 1))], axis=-1)
    return (pix @ np.linalg.inv(K).T) * depth[..., None].astype(np.float64)


def _project(K, X):
    x = X @ K.T
    return x[..., :2] / x[..., 2:3]


def forward_flow(depth_a, pose, K):
    """(2, H, W) flow on the grid at start edge a, to end edge b; pose maps frame b into frame a."""
    R, t = _rot(pose[:3]), np.asarray(pose[3:], dtype=np.float64)
    X_b = (_backproject(K, depth_a) - t) @ R  # R^T (X_a - t), row vectors
    return (_project(K, X_b) - _grid()).transpose(2, 0, 1)


def backward_flow(depth_b, pose, K):
    """(2, H, W) flow on the grid at end edge b, back to start edge a (docs/design.md §5 geometry)."""
    R, t = _rot(pose[:3]), np.asarray(pose[3:], dtype=np.float64)
    X_a = _backproject(K, depth_b) @ R.T + t
    return (_project(K, X_a) - _grid()).transpose(2, 0, 1)


def _scene():
    """Depth at L+1 edges, relative poses and forward/backward flows of a plane n.X = d (world)."""
    n, d = np.array([0.25, -0.1, 1.0]), 4.0
    centres = [np.array([0.02 * k, -0.01 * k, 0.03 * k]) for k in range(L + 1)]
    rotations = [_rot([0.01 * k, 0.02 * k, -0.015 * k]) for k in range(L + 1)]
    pix = np.concatenate([_grid(), np.ones((H, W, 1))], axis=-1) @ np.linalg.inv(K).T  # rays, z = 1
    depth = np.stack([(d - n @ c) / ((pix @ R.T) @ n) for c, R in zip(centres, rotations, strict=True)])
    rel_pose = []
    for j in range(L):
        R_rel = rotations[j].T @ rotations[j + 1]
        t_rel = rotations[j].T @ (centres[j + 1] - centres[j])
        rel_pose.append(np.concatenate([cv2.Rodrigues(R_rel)[0].ravel(), t_rel]))
    rel_pose = np.array(rel_pose, dtype=np.float32)
    depth = depth.astype(np.float32)
    flow = np.stack([forward_flow(depth[j], rel_pose[j], K) for j in range(L)])
    flow_bwd = np.stack([backward_flow(depth[j + 1], rel_pose[j], K) for j in range(L)])
    return depth, rel_pose, flow.astype(np.float32), flow_bwd.astype(np.float32)


def _events(rng, t0, t1, n, integer=False):
    t = np.sort(rng.uniform(t0, t1, n))
    if integer:
        x, y = rng.integers(0, W, n).astype(float), rng.integers(0, H, n).astype(float)
    else:
        x, y = rng.uniform(0, W, n), rng.uniform(0, H, n)
    return Events(t, x, y, rng.choice([-1, 1], n))


def make_test_clip(integer=False, with_edges=True, seed=0):
    rng = np.random.default_rng(seed)
    t_edges = 1000.0 + 0.01 * np.arange(L + 1)
    counts = [300, 5, 200, 150]  # bin 1 is empty (< 10 events)
    events = [_events(rng, t_edges[j], t_edges[j + 1], c, integer) for j, c in enumerate(counts)]
    depth, rel_pose, flow, flow_bwd = _scene()
    gt = dict(depth=depth, rel_pose=rel_pose, flow=flow, flow_bwd=flow_bwd)
    if with_edges:
        gt["t_edges"] = t_edges
    return make_clip(events, K, H, W, **gt)


def assert_clips_close(a: Clip, b: Clip, t_atol=0.0, x_atol=0.0, pose_atol=0.0):
    assert a.height == b.height and a.width == b.width and a.n_bins == b.n_bins
    for ea, eb in zip(a.events, b.events, strict=True):
        np.testing.assert_allclose(ea.t, eb.t, rtol=0, atol=t_atol)
        np.testing.assert_allclose(ea.x, eb.x, rtol=0, atol=x_atol)
        np.testing.assert_array_equal(ea.y, eb.y)
        np.testing.assert_array_equal(ea.p, eb.p)
    np.testing.assert_array_equal(a.frames, b.frames)
    np.testing.assert_allclose(a.K, b.K, rtol=0, atol=1e-12)
    for name in ("depth", "flow", "flow_bwd"):
        if getattr(a, name) is None:
            assert getattr(b, name) is None
        else:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    if a.rel_pose is not None:
        np.testing.assert_allclose(a.rel_pose, b.rel_pose, rtol=0, atol=pose_atol)
    if a.t_edges is not None:
        np.testing.assert_allclose(a.t_edges, b.t_edges, rtol=0, atol=t_atol)


def _recount(clip: Clip) -> np.ndarray:
    return np.stack(
        [
            np.zeros((2, H, W), np.float32) if is_empty_bin(ev.t) else count_frame(ev.x, ev.y, ev.p, H, W)
            for ev in clip.events
        ]
    )


# --- polarity ---


def test_polarity_flip():
    clip = make_test_clip()
    out = flip_polarity(clip)
    for a, b in zip(clip.events, out.events, strict=True):
        np.testing.assert_array_equal(b.p, -a.p)
    np.testing.assert_array_equal(out.frames[:, 0], clip.frames[:, 1])
    np.testing.assert_array_equal(out.frames, _recount(out))
    assert_clips_close(flip_polarity(out), clip)


# --- left-right ---


def test_left_right_involution():
    clip = make_test_clip(integer=True)
    assert_clips_close(flip_left_right(flip_left_right(clip)), clip)  # exact for integer pixels
    clip = make_test_clip(integer=False)
    assert_clips_close(flip_left_right(flip_left_right(clip)), clip, x_atol=4e-6)  # float32 at |x| < W


def test_left_right_events_and_frames():
    clip = make_test_clip()
    out = flip_left_right(clip)
    for a, b in zip(clip.events, out.events, strict=True):
        np.testing.assert_allclose(b.x, W - 1 - a.x.astype(np.float64), atol=1e-6)
    np.testing.assert_array_equal(out.frames, clip.frames[..., ::-1])
    # Random float coordinates are never exactly halfway, so re-counting agrees with the mirrored frames.
    np.testing.assert_array_equal(out.frames, _recount(out))


@pytest.mark.parametrize("skew", [0.0, 0.7])
def test_left_right_intrinsics_project_mirrored_points(skew):
    Ks = K.copy()
    Ks[0, 1] = skew
    clip = make_clip([Events.empty()], Ks, H, W)
    out = flip_left_right(clip)
    assert out.K[0, 2] == W - 1 - K[0, 2]
    rng = np.random.default_rng(3)
    X = np.stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(1, 5, 50)], 1)
    before = _project(Ks, X)
    after = _project(out.K, X * np.array([-1.0, 1.0, 1.0]))  # the mirrored 3-D point
    np.testing.assert_allclose(after[:, 0], W - 1 - before[:, 0], atol=1e-10)
    np.testing.assert_allclose(after[:, 1], before[:, 1], atol=1e-10)


def test_left_right_gt_flow_equals_flow_of_flipped_gt():
    clip = make_test_clip()
    out = flip_left_right(clip)
    np.testing.assert_array_equal(out.rel_pose[:, [0, 4, 5]], clip.rel_pose[:, [0, 4, 5]])
    np.testing.assert_array_equal(out.rel_pose[:, [1, 2, 3]], -clip.rel_pose[:, [1, 2, 3]])
    for j in range(L):
        fwd = forward_flow(out.depth[j], out.rel_pose[j], out.K)
        bwd = backward_flow(out.depth[j + 1], out.rel_pose[j], out.K)
        np.testing.assert_allclose(fwd, out.flow[j], atol=1e-4)
        np.testing.assert_allclose(bwd, out.flow_bwd[j], atol=1e-4)
        # The test has teeth: forgetting to negate u, or mirroring the pose wrongly, is visible.
        assert np.abs(fwd[0] + out.flow[j][0]).max() > 1e-2
        wrong_pose = out.rel_pose[j].copy()
        wrong_pose[[1, 2, 3]] *= -1
        assert np.abs(forward_flow(out.depth[j], wrong_pose, out.K) - out.flow[j]).max() > 1e-2


# --- time reversal ---


@pytest.mark.parametrize("with_edges", [True, False])
def test_time_reversal_involution(with_edges):
    clip = make_test_clip(with_edges=with_edges)
    back = reverse_time(reverse_time(clip))
    assert_clips_close(back, clip, t_atol=1e-9, pose_atol=1e-6)
    for a, b in zip(clip.events, back.events, strict=True):
        if not is_empty_bin(a.t):
            np.testing.assert_allclose(normalised_time(b.t), normalised_time(a.t), atol=1e-9)


@pytest.mark.parametrize("with_edges", [True, False])
def test_time_reversal_events_tau_frames_edges(with_edges):
    clip = make_test_clip(with_edges=with_edges)
    out = reverse_time(clip)
    for jn in range(L):
        old, new = clip.events[L - 1 - jn], out.events[jn]
        assert len(new) == len(old)
        assert np.all(np.diff(new.t) >= 0)
        np.testing.assert_array_equal(new.p, -old.p[::-1])
        np.testing.assert_array_equal(new.x, old.x[::-1])
        if not is_empty_bin(old.t):
            np.testing.assert_allclose(normalised_time(new.t), 1.0 - normalised_time(old.t)[::-1], atol=1e-9)
    # Bins follow one another in time, inside the mirrored edges.
    for jn in range(L - 1):
        if len(out.events[jn]) and len(out.events[jn + 1]):
            assert out.events[jn].t[-1] <= out.events[jn + 1].t[0]
    if with_edges:
        np.testing.assert_allclose(out.t_edges, 1000.0 + 0.01 * np.arange(L + 1), atol=1e-9)
        for jn, ev in enumerate(out.events):
            assert np.all(ev.t >= out.t_edges[jn]) and np.all(ev.t <= out.t_edges[jn + 1])
    # Frames are exactly the counts of the reversed (polarity-negated) events.
    np.testing.assert_array_equal(out.frames, _recount(out))
    np.testing.assert_array_equal(out.frames[0], clip.frames[L - 1][::-1])
    np.testing.assert_array_equal(out.depth, clip.depth[::-1])


def test_time_reversal_poses_compose_to_identity_and_flows_stay_consistent():
    clip = make_test_clip()
    out = reverse_time(clip)
    for jn in range(L):
        j = L - 1 - jn
        R_new, t_new = _rot(out.rel_pose[jn, :3]), out.rel_pose[jn, 3:].astype(np.float64)
        R_old, t_old = _rot(clip.rel_pose[j, :3]), clip.rel_pose[j, 3:].astype(np.float64)
        np.testing.assert_allclose(R_new @ R_old, np.eye(3), atol=1e-6)
        np.testing.assert_allclose(R_new @ t_old + t_new, 0.0, atol=1e-6)
        # GT flow of the reversed clip agrees with its reversed depth and inverted pose.
        np.testing.assert_allclose(forward_flow(out.depth[jn], out.rel_pose[jn], K), out.flow[jn], atol=1e-3)
        np.testing.assert_allclose(
            backward_flow(out.depth[jn + 1], out.rel_pose[jn], K), out.flow_bwd[jn], atol=1e-3
        )
    np.testing.assert_array_equal(out.flow, clip.flow_bwd[::-1])


def test_time_reversal_needs_both_flows():
    clip = make_test_clip()
    clip.flow_bwd = None
    with pytest.raises(EvdepthInputError, match="flow_bwd"):
        reverse_time(clip)


def test_transforms_commute():
    clip = make_test_clip()
    assert_clips_close(
        reverse_time(flip_left_right(clip)), flip_left_right(reverse_time(clip)), t_atol=1e-9, pose_atol=1e-6
    )
    assert_clips_close(reverse_time(flip_polarity(clip)), flip_polarity(reverse_time(clip)), t_atol=1e-9)


def test_rodrigues_and_inverse():
    rng = np.random.default_rng(5)
    omegas = np.concatenate([rng.normal(0, 1, (20, 3)), [[0, 0, 0], [1e-9, 0, -2e-9], [0, np.pi, 0]]])
    R = rodrigues(omegas)
    for w, Rw in zip(omegas, R, strict=True):
        np.testing.assert_allclose(Rw, _rot(w), atol=1e-12)
    pose = np.concatenate([omegas, rng.normal(0, 1, (len(omegas), 3))], axis=1)
    np.testing.assert_allclose(invert_pose(invert_pose(pose)), pose, atol=1e-12)


def test_transforms_do_not_modify_inputs():
    clip = make_test_clip()
    snapshot = copy.deepcopy(clip)
    for transform in (flip_polarity, flip_left_right, reverse_time):
        out = transform(clip)
        assert out is not clip and out.frames is not clip.frames
        assert_clips_close(clip, snapshot)


# --- random augmentation ---


def test_augment_probabilities():
    clip = make_test_clip()
    rng = np.random.default_rng(0)
    none = augment(clip, AugmentConfig(0.0, 0.0, 0.0), rng)
    assert none is not clip and none.frames is not clip.frames
    assert_clips_close(none, clip)
    every = augment(clip, AugmentConfig(1.0, 1.0, 1.0), rng)
    assert_clips_close(every, reverse_time(flip_left_right(flip_polarity(clip))))
    # Each transform is drawn independently with its probability.
    small_events = Events(np.arange(20) * 1e-4, np.full(20, 1.0), np.full(20, 2.0), np.ones(20))
    small = make_clip([small_events], K, H, W)
    flipped = [augment(small, AugmentConfig(0.5, 0.0, 0.0), rng).events[0].p[0] < 0 for _ in range(400)]
    assert 160 < sum(flipped) < 240
    with pytest.raises(EvdepthInputError, match="left_right"):
        augment(clip, AugmentConfig(left_right=1.5), rng)
