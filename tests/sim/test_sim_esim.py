"""ESIM-style event generation: polarity, counts, timestamps, refractory period, adaptive stepping."""

import dataclasses

import numpy as np
import pytest

from evdepth.sim.config import SimConfig
from evdepth.sim.esim import PixelArray, background_activity, simulate_events
from evdepth.sim.world import build_world

H, W = 48, 64


def ramp_pixels(start, c_pos=0.2, c_neg=0.3, refractory=0.0):
    start = np.asarray(start, dtype=float).reshape(1, -1)
    return PixelArray(start, np.full_like(start, c_pos), np.full_like(start, c_neg), refractory)


def test_brightening_gives_positive_and_darkening_negative_events_at_interpolated_times():
    pixels = ramp_pixels([0.0, 0.0, 0.0])
    # Pixel 0 brightens by 0.45 (2 crossings of C+ = 0.2), pixel 1 darkens by 0.65 (2 of C- = 0.3),
    # pixel 2 changes by less than a threshold.
    pixels.advance(1.0, np.array([[0.0, 0.0, 0.0]]), 2.0, np.array([[0.45, -0.65, 0.15]]), t_limit=10.0)
    ev = pixels.events()
    assert len(ev) == 4
    np.testing.assert_array_equal(ev.p[ev.x == 0], [1, 1])
    np.testing.assert_array_equal(ev.p[ev.x == 1], [-1, -1])
    np.testing.assert_allclose(ev.t[ev.x == 0], [1 + 0.2 / 0.45, 1 + 0.4 / 0.45])
    np.testing.assert_allclose(ev.t[ev.x == 1], [1 + 0.3 / 0.65, 1 + 0.6 / 0.65])
    assert np.all(np.diff(ev.t) >= 0) and np.all(ev.y == 0)
    np.testing.assert_allclose(pixels.reference, [0.4, -0.6, 0.0])


def test_reference_carries_over_between_renders():
    pixels = ramp_pixels([0.0])
    pixels.advance(0.0, np.array([[0.0]]), 1.0, np.array([[0.15]]), t_limit=10.0)
    assert len(pixels.events()) == 0
    pixels.advance(1.0, np.array([[0.15]]), 2.0, np.array([[0.25]]), t_limit=10.0)
    ev = pixels.events()
    np.testing.assert_allclose(ev.t, [1.5])  # crossing of 0.2 half-way through the second ramp
    np.testing.assert_array_equal(ev.p, [1])


def test_refractory_period_suppresses_crossings_and_counts_them():
    pixels = ramp_pixels([0.0], c_pos=0.1, refractory=0.25)
    # Ten crossings, 0.1 s apart: only every third one is at least 0.25 s after the previous event.
    pixels.advance(0.0, np.array([[0.0]]), 1.0, np.array([[1.0 + 1e-9]]), t_limit=10.0)
    ev = pixels.events()
    np.testing.assert_allclose(ev.t, [0.1, 0.4, 0.7, 1.0], atol=1e-8)
    assert pixels.n_suppressed == 6
    np.testing.assert_allclose(pixels.reference, [1.0])  # suppressed crossings still consume thresholds


def test_events_never_reach_the_end_of_the_span():
    pixels = ramp_pixels([0.0])
    pixels.advance(0.0, np.array([[0.0]]), 1.0, np.array([[0.2]]), t_limit=1.0)
    assert pixels.events().t[0] < 1.0


@pytest.fixture(scope="module")
def world():
    cfg = SimConfig(contrast_sigma=0.0, refractory=0.0)
    return cfg, build_world(cfg, height=H, width=W, duration=0.1, seed=0)


def test_events_integrate_to_the_log_intensity_change(world):
    """Without refractory period and threshold spread, sum(p) C follows the log-intensity change per pixel."""
    cfg, (renderer, trajectory, _, rng) = world
    duration = 0.1
    events, stats = simulate_events(renderer, trajectory, cfg, duration, np.random.default_rng(0))
    assert stats.n_forced_steps == 0 and stats.n_refractory_suppressed == 0
    change = (
        renderer.render(trajectory.pose(duration)).log_intensity
        - renderer.render(trajectory.pose(0.0)).log_intensity
    )
    pix = events.y.astype(int) * W + events.x.astype(int)
    signed = np.bincount(pix, weights=events.p.astype(float), minlength=H * W).reshape(H, W)
    signed *= cfg.contrast_pos
    assert len(events) > H * W  # the scene really moves
    assert np.all(np.abs(change - signed) < cfg.contrast_pos + 1e-9)
    assert np.corrcoef(change.ravel(), signed.ravel())[0, 1] > 0.95


def test_adaptive_steps_respect_both_limits(world):
    cfg, (renderer, trajectory, _, _) = world
    _, stats = simulate_events(renderer, trajectory, cfg, 0.05, np.random.default_rng(0))
    assert stats.max_px_step <= cfg.max_px_step
    assert stats.max_log_step <= cfg.max_log_step
    assert stats.n_renders > 10


def test_tighter_step_limits_need_more_renders(world):
    cfg, (renderer, trajectory, _, _) = world
    _, loose = simulate_events(renderer, trajectory, cfg, 0.03, np.random.default_rng(0))
    tight_cfg = dataclasses.replace(cfg, max_log_step=0.2, max_px_step=0.2)
    _, tight = simulate_events(renderer, trajectory, tight_cfg, 0.03, np.random.default_rng(0))
    assert tight.n_renders > 1.5 * loose.n_renders
    assert tight.max_log_step <= 0.2 and tight.max_px_step <= 0.2


def count_events(seed=2, **overrides):
    cfg = SimConfig(**overrides)
    renderer, trajectory, _, rng = build_world(cfg, height=H, width=W, duration=0.05, seed=seed)
    events, _ = simulate_events(renderer, trajectory, cfg, 0.05, rng)
    return len(events)


def test_event_count_grows_with_contrast_and_drops_with_threshold():
    low, base, high = (count_events(log_contrast=c) for c in (0.75, 1.5, 3.0))
    assert low < base < high and high > 1.6 * low
    coarse = count_events(contrast_pos=0.4, contrast_neg=0.4)
    assert coarse < 0.7 * base


def test_refractory_period_is_respected_per_pixel():
    refractory = 2e-3
    cfg = SimConfig(refractory=refractory, log_contrast=2.0)
    renderer, trajectory, _, rng = build_world(cfg, height=H, width=W, duration=0.05, seed=2)
    events, stats = simulate_events(renderer, trajectory, cfg, 0.05, rng)
    pix = events.y.astype(int) * W + events.x.astype(int)
    order = np.lexsort((events.t, pix))
    same_pixel = np.diff(pix[order]) == 0
    gaps = np.diff(events.t[order])[same_pixel]
    assert gaps.size > 100 and stats.n_refractory_suppressed > 0
    assert gaps.min() >= refractory * (1 - 1e-9)


def test_background_activity_rate_and_polarity_balance():
    cfg = SimConfig(noise_rate=50.0)
    noise = background_activity(cfg, H, W, 0.5, np.random.default_rng(0))
    expected = 50.0 * H * W * 0.5
    assert abs(len(noise) - expected) < 5 * np.sqrt(expected)
    assert abs(np.mean(noise.p)) < 0.05 and np.all(np.diff(noise.t) >= 0)
    noise.validate(H, W)


def test_image_motion_limit_binds_when_intensity_limit_is_loose(world):
    cfg, (renderer, trajectory, _, _) = world
    px_cfg = dataclasses.replace(cfg, max_log_step=50.0, max_px_step=0.3)
    _, stats = simulate_events(renderer, trajectory, px_cfg, 0.03, np.random.default_rng(0))
    assert 0.2 < stats.max_px_step <= 0.3
