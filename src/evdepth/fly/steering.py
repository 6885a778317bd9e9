"""What a depth map tells the controller: the yaw commands of a network's depth against GT's, bin by bin.

A network can score a lower MAE than a constant depth and still steer worse: the controller
(:mod:`evdepth.fly.controller`) reads only the order and size of K column means of inverse depth, and a
constant depth commands nothing (ψ̇ = 0), which a sparse arena rewards. So the held-out test flight is also
scored for steering: for every test bin, the command the controller would give on the network's depth
(at the flight's metric scale, as flown) against the command on the GT depth of the same edge.

- ``correlation``: Pearson r of the two command series (0 when either is constant);
- ``sign_agreement``: share of the bins with |ψ̇_GT| ≥ ``min_rate`` where the network turns the same way
  (a constant depth: 0);
- ``mae``: mean |ψ̇_net − ψ̇_GT| [rad/s]; ``constant_mae``: the same for a constant depth, mean |ψ̇_GT|.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.fly.controller import ControllerConfig, yaw_rate_command


@dataclass(frozen=True)
class SteeringAgreement:
    """A depth source's yaw commands against GT's over ``bins`` test bins (module docstring)."""

    bins: int
    correlation: float
    sign_agreement: float
    mae: float
    constant_mae: float


def commands_of(depths: np.ndarray, cfg: ControllerConfig, scale: float = 1.0) -> np.ndarray:
    """(N,) yaw commands [rad/s] (> 0: right) for depth maps (N, H, W) times ``scale`` [m per unit]."""
    return np.array([yaw_rate_command(scale * d, cfg) for d in depths], dtype=np.float64)


def steering_agreement(
    net_commands: np.ndarray, gt_commands: np.ndarray, min_rate: float
) -> SteeringAgreement:
    """Compare (N,) command series [rad/s] of a depth source and of GT (module docstring)."""
    net, gt = np.asarray(net_commands, np.float64), np.asarray(gt_commands, np.float64)
    if net.shape != gt.shape or net.ndim != 1 or net.size == 0:
        raise ValueError(f"two command series of one length >= 1, got {net.shape} and {gt.shape}")
    spread = net.std() * gt.std()
    correlation = float(np.mean((net - net.mean()) * (gt - gt.mean())) / spread) if spread > 0 else 0.0
    turning = np.abs(gt) >= min_rate
    same_way = np.sign(net[turning]) == np.sign(gt[turning])
    return SteeringAgreement(
        bins=int(net.size),
        correlation=correlation,
        sign_agreement=float(same_way.mean()) if turning.any() else float("nan"),
        mae=float(np.mean(np.abs(net - gt))),
        constant_mae=float(np.mean(np.abs(gt))),
    )
