"""Exact clip augmentations: polarity flip, left-right flip, time reversal (docs/design.md §2, §5).

Each transform returns a new :class:`Clip` (the input is never modified) that is consistent across
events, count frames, intrinsics K and every ground-truth field, so that GT flow computed from the
transformed GT depth and pose still equals the transformed GT flow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.errors import input_error
from evdepth.events.clip import Clip
from evdepth.events.types import Events
from evdepth.geometry.intrinsics import flip_intrinsics

# Indices of (wy, wz, tx) in a (wx, wy, wz, tx, ty, tz) pose vector: the components that change sign
# when the scene is mirrored about the camera's y-z plane (R -> M R M, t -> M t, M = diag(-1, 1, 1)).
_MIRRORED_POSE_COMPONENTS = [1, 2, 3]
# Below this rotation angle (rad) the Rodrigues coefficients use their Taylor series (no 0/0).
_SMALL_ANGLE = 1e-6


def _copy(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else a.copy()


def flip_polarity(clip: Clip) -> Clip:
    """Negate every polarity (p -> -p) and swap the two frame channels. An involution."""
    return clip.copy_with(
        events=[Events(ev.t.copy(), ev.x.copy(), ev.y.copy(), -ev.p) for ev in clip.events],
        frames=clip.frames[:, ::-1].copy(),
    )


def _mirror_flow(flow: np.ndarray | None) -> np.ndarray | None:
    if flow is None:
        return None
    out = flow[..., ::-1].copy()
    out[:, 0] *= -1.0
    return out


def flip_left_right(clip: Clip) -> Clip:
    """Mirror the clip about the vertical centre line of the sensor, x -> W-1-x.

    - events: x -> W-1-x (computed in float64, stored as float32; exact for integer coordinates,
      otherwise within float32 rounding at magnitude W);
    - frames, GT depth, flow and flow_bwd: reversed along W; the flows' u component is negated;
    - K: cx -> W-1-cx and the skew K[0, 1] negated (zero for rectified cameras), so that the new K
      projects the mirrored 3-D point (-X, Y, Z) to W-1-x of the old projection;
    - rel_pose (wx, wy, wz, tx, ty, tz): wy, wz and tx negated (R -> M R M, t -> M t with
      M = diag(-1, 1, 1)).

    Frames are mirrored as arrays; they equal :func:`count_frame` of the mirrored events except for
    events exactly halfway between two pixel centres (round-half-up is not mirror symmetric).
    An involution.
    """
    w1 = float(clip.width - 1)
    K = flip_intrinsics(clip.K, width=clip.width)
    rel_pose = _copy(clip.rel_pose)
    if rel_pose is not None:
        rel_pose[:, _MIRRORED_POSE_COMPONENTS] *= -1.0
    return clip.copy_with(
        events=[
            Events(ev.t.copy(), (w1 - ev.x.astype(np.float64)).astype(np.float32), ev.y.copy(), ev.p.copy())
            for ev in clip.events
        ],
        frames=clip.frames[..., ::-1].copy(),
        K=K,
        depth=None if clip.depth is None else clip.depth[..., ::-1].copy(),
        rel_pose=rel_pose,
        flow=_mirror_flow(clip.flow),
        flow_bwd=_mirror_flow(clip.flow_bwd),
    )


def rodrigues(omega: np.ndarray) -> np.ndarray:
    """Rotation matrices of axis-angle vectors.

    Args:
        omega: (..., 3) axis-angle vectors in radians (float64 recommended).

    Returns:
        (..., 3, 3) float64 ``R = I + a [w]x + b [w]x^2`` with ``a = sin(th)/th``,
        ``b = (1 - cos(th))/th^2``, th = |omega| (Taylor series below a small angle).
    """
    w = np.asarray(omega, dtype=np.float64)
    th2 = np.sum(w * w, axis=-1)
    th = np.sqrt(th2)
    small = th < _SMALL_ANGLE
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    zero = np.zeros_like(wx)
    cross = np.stack(
        [np.stack([zero, -wz, wy], -1), np.stack([wz, zero, -wx], -1), np.stack([-wy, wx, zero], -1)], -2
    )
    eye = np.broadcast_to(np.eye(3), cross.shape)
    return eye + a[..., None, None] * cross + b[..., None, None] * (cross @ cross)


def invert_pose(rel_pose: np.ndarray) -> np.ndarray:
    """Inverse rigid motions: (omega, t) -> (-omega, -R^T t), R = rodrigues(omega).

    Args:
        rel_pose: (L, 6) (axis-angle, translation); computed in float64.

    Returns:
        (L, 6) float64 inverse poses.
    """
    pose = np.asarray(rel_pose, dtype=np.float64)
    R = rodrigues(pose[:, :3])
    t_inv = -np.einsum("lji,lj->li", R, pose[:, 3:])  # -R^T t
    return np.concatenate([-pose[:, :3], t_inv], axis=1)


def _time_pivot(clip: Clip) -> float:
    """E of the time mirror t -> E - t: first plus last bin edge, else first plus last event time."""
    if clip.t_edges is not None:
        return float(clip.t_edges[0] + clip.t_edges[-1])
    nonempty = [ev for ev in clip.events if len(ev)]
    if not nonempty:
        return 0.0  # no event and no edge to map: any pivot is exact
    return float(nonempty[0].t[0] + nonempty[-1].t[-1])


def reverse_time(clip: Clip) -> Clip:
    """Play the clip backwards.

    Exact mapping, with pivot ``E = t_edges[0] + t_edges[-1]`` (or, without ``t_edges``, the first
    plus the last event time of the clip):

    - bin order reversed: new bin j' holds the events of old bin L-1-j';
    - every event time t -> E - t, and each bin's events reversed in order, so they stay sorted
      (ties keep a reversible order). Per bin, t_first' = E - t_last and t_last' = E - t_first, hence
      ``tau -> 1 - tau`` (up to float64 rounding of the absolute timestamps), and each new bin's
      events lie within its new edges;
    - polarity negated: an event is a brightness change, and a brightness increase played backwards
      is a decrease. Frames are reversed along bins with channels swapped accordingly, which is
      exactly the count frame of the reversed events;
    - t_edges -> (E - t_edges) reversed (edges stay sorted, bin durations reversed);
    - GT depth reversed along edges (new edge r = old edge L - r);
    - rel_pose of new bin j' = inverse of old bin L-1-j': (omega, t) -> (-omega, -R^T t), because the
      new bin maps the frame at old edge j into the frame at old edge j+1;
    - new flow = old flow_bwd reversed, new flow_bwd = old flow reversed (grids and directions match
      by construction, pixels per bin unchanged).

    An involution on tau, frames, depth, poses (up to float32 rounding) and flows.

    Raises:
        EvdepthInputError: if exactly one of ``flow`` and ``flow_bwd`` is given (reversing GT flow
            needs both, and dropping one would break the involution).
    """
    if (clip.flow is None) != (clip.flow_bwd is None):
        missing = "flow_bwd" if clip.flow_bwd is None else "flow"
        raise input_error("reverse_time", missing, "both flow and flow_bwd to time-reverse GT flow", "None")
    E = _time_pivot(clip)
    events = [
        Events((E - ev.t)[::-1].copy(), ev.x[::-1].copy(), ev.y[::-1].copy(), -ev.p[::-1])
        for ev in reversed(clip.events)
    ]
    return Clip(
        events=events,
        frames=clip.frames[::-1, ::-1].copy(),
        K=clip.K.copy(),
        height=clip.height,
        width=clip.width,
        depth=None if clip.depth is None else clip.depth[::-1].copy(),
        rel_pose=None if clip.rel_pose is None else invert_pose(clip.rel_pose)[::-1].astype(np.float32),
        flow=None if clip.flow_bwd is None else clip.flow_bwd[::-1].copy(),
        flow_bwd=None if clip.flow is None else clip.flow[::-1].copy(),
        t_edges=None if clip.t_edges is None else (E - clip.t_edges)[::-1].copy(),
    )


@dataclass
class AugmentConfig:
    """Probabilities (in [0, 1]) of each augmentation, drawn once per clip (docs/design.md §2)."""

    polarity: float = 0.5
    left_right: float = 0.5
    time_reversal: float = 0.5


def augment(clip: Clip, cfg: AugmentConfig, rng: np.random.Generator) -> Clip:
    """Apply each augmentation independently with its probability, in the order polarity flip,
    left-right flip, time reversal (they commute). Always draws three uniforms from ``rng``, so the
    random stream does not depend on the outcomes. Returns a new clip (a copy if none applies).
    """
    for name in ("polarity", "left_right", "time_reversal"):
        prob = getattr(cfg, name)
        if not 0.0 <= prob <= 1.0:
            raise input_error("augment", name, "a probability in [0, 1]", prob)
    u = rng.random(3)
    out = clip
    if u[0] < cfg.polarity:
        out = flip_polarity(out)
    if u[1] < cfg.left_right:
        out = flip_left_right(out)
    if u[2] < cfg.time_reversal:
        out = reverse_time(out)
    return clip.copy_with() if out is clip else out
