"""The depth-based yaw controller of Hagenaars et al. (CVPR 2025, §3.4 and supplement): a pure function.

The depth map (H, W) is sliced into K vertical bins (column strips, bin 0 the leftmost: columns
``[k W / K, (k + 1) W / K)``). Each bin's mean inverse depth ``d_k`` [1/m] is taken over its valid pixels
(finite and > 0; a bin without any is free, ``d_k = 0``). With ``k̄ = (K − 1) / 2`` the commanded yaw rate is

    ψ̇ = λ_goal (k* − k̄) + λ_avoid Σ_k (k̄ − k) exp(−α / d_k) exp(−(k − k̄)² / (2σ²))

clipped to ±``max_yaw_rate`` [rad/s]. **Sign: ψ̇ > 0 turns the drone right** (clockwise seen from above;
note that the world yaw of :func:`evdepth.sim.rigid.camera_rotation` turns left, so the world heading
changes by −ψ̇). The goal term steers towards the freest bin k* = argmin_k d_k (when several bins share
the minimum, k* is the mean of their indices, so a uniform view commands nothing); the avoidance term
pushes away from near bins: an obstacle on the left (k < k̄) gives a positive term, a right turn. A
bin with ``d_k = 0`` contributes nothing to it (exp(−α / 0) = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.checks import check_int, check_number, check_positive
from evdepth.errors import input_error

_SOURCE = "controller"


@dataclass(frozen=True)
class ControllerConfig:
    """The ``controller`` config group, a structured config (``conf/__init__.py``); its defaults are the
    paper's parameters (§3.4 and supplement).

    Attributes:
        n_bins: K, vertical bins of the depth map.
        goal_gain: λ_goal [rad/s per bin].
        avoid_gain: λ_avoid [rad/s per bin].
        alpha: α [1/m], the inverse depth at which a bin's avoidance weight is exp(−1).
        sigma: σ [bins], width of the Gaussian weighting of bins by their offset from the centre.
        max_yaw_rate: |ψ̇| limit [rad/s].
    """

    n_bins: int = 8
    goal_gain: float = 0.2
    avoid_gain: float = 1.0
    alpha: float = 0.5
    sigma: float = 12.0
    max_yaw_rate: float = 1.0

    def __post_init__(self) -> None:
        check_int(f"{_SOURCE}.n_bins", "n_bins", self.n_bins, low=1)
        for name in ("goal_gain", "avoid_gain", "alpha"):
            check_number(f"{_SOURCE}.{name}", name, getattr(self, name), low=0)
        check_positive(f"{_SOURCE}.sigma", "sigma", self.sigma)
        check_positive(f"{_SOURCE}.max_yaw_rate", "max_yaw_rate", self.max_yaw_rate)


def bin_inverse_depth(depth: np.ndarray, n_bins: int) -> np.ndarray:
    """(K,) mean inverse depth [1/m] of the valid pixels (finite, > 0) of each vertical bin of ``depth``.

    Args:
        depth: (H, W) z-depth [m]; 0, negative or non-finite = invalid. W must be at least K.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2 or depth.shape[1] < n_bins:
        raise input_error(_SOURCE, "depth", f"an (H, W) depth map with W >= n_bins = {n_bins}", depth.shape)
    valid = np.isfinite(depth) & (depth > 0)
    inverse = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)
    edges = np.linspace(0, depth.shape[1], n_bins + 1).round().astype(int)
    sums = np.add.reduceat(inverse.sum(axis=0), edges[:-1])
    counts = np.add.reduceat(valid.sum(axis=0), edges[:-1])
    return np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)


def yaw_rate_from_bins(inverse_depth: np.ndarray, cfg: ControllerConfig) -> float:
    """The commanded yaw rate ψ̇ [rad/s] (> 0: right) from the per-bin mean inverse depths ``d_k`` (K,)."""
    d = np.asarray(inverse_depth, dtype=np.float64)
    k = np.arange(d.shape[0], dtype=np.float64)
    centre = (d.shape[0] - 1) / 2
    goal_bin = float(k[d == d.min()].mean())
    near = np.where(d > 0, np.exp(-cfg.alpha / np.where(d > 0, d, 1.0)), 0.0)
    weight = np.exp(-((k - centre) ** 2) / (2 * cfg.sigma**2))
    rate = cfg.goal_gain * (goal_bin - centre) + cfg.avoid_gain * float(np.sum((centre - k) * near * weight))
    return float(np.clip(rate, -cfg.max_yaw_rate, cfg.max_yaw_rate))


def yaw_rate_command(depth: np.ndarray, cfg: ControllerConfig) -> float:
    """The commanded yaw rate ψ̇ [rad/s] (> 0: right) for a depth map (H, W) [m] (module docstring)."""
    return yaw_rate_from_bins(bin_inverse_depth(depth, cfg.n_bins), cfg)
