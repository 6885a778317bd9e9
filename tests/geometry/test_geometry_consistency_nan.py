"""A NaN projection (e.g. from an absurd pose) must not reach ``grid_sample``: its backward then indexes
memory out of bounds and the process dies with signal 11 (run in a child process: the test fails instead)."""

from __future__ import annotations

import subprocess
import sys

CHILD = """
import torch
from evdepth.geometry.consistency import geometric_consistency, sample_bilinear

image = torch.rand(2, 1, 12, 16, requires_grad=True)
pixels = torch.rand(2, 2, 12, 16) * 10
pixels[0, :, 3:5] = float("nan")
pixels.requires_grad_(True)
sampled = sample_bilinear(image, pixels)
sampled.sum().backward()
for value in (sampled, image.grad, pixels.grad):
    assert torch.isfinite(value).all()
assert (pixels.grad[0, :, 3:5] == 0).all()  # no gradient through a NaN position

depth = torch.full((1, 1, 12, 16), 2.0, requires_grad=True)
pose = torch.tensor([[1e30, 0.0, 0.0, 1e30, 0.0, 0.0]], requires_grad=True)
K = torch.tensor([[10.0, 0.0, 8.0], [0.0, 10.0, 6.0], [0.0, 0.0, 1.0]])
result = geometric_consistency(depth, depth.detach().clone(), pose, K)
result.loss.backward()
assert torch.isfinite(result.loss)
print("ok")
"""


def test_nan_projections_sample_as_outside_without_crashing():
    done = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr[-3000:])
