"""Every backend reproduces the independent float64 reference vectors of ../shared/vectors (design §3-§4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from evdepth.loss import cm_loss

VECTORS = Path(__file__).resolve().parents[2] / ".." / "shared" / "vectors" / "cm_reference.npz"
CASES = [0, 1, 2, 3]
TOLERANCE = 1e-9  # relative to the largest magnitude of each output


def relative_error(actual: torch.Tensor, expected: torch.Tensor) -> float:
    return float((actual - expected).abs().max() / expected.abs().max().clamp_min(1e-300))


@pytest.fixture(scope="module")
def vectors():
    if not VECTORS.is_file():
        pytest.skip(f"reference vectors not found at {VECTORS.resolve()} (shared folder absent)")
    with np.load(VECTORS) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize("case", CASES)
def test_backend_reproduces_reference_vectors(vectors, case, backend_name, make_backend):
    backend = make_backend(backend_name)
    get = lambda key: torch.from_numpy(vectors[f"case{case}_{key}"])  # noqa: E731
    flows = get("flows").clone().requires_grad_(True)
    iwe, iwt = backend.warp_splat(
        get("xy"), get("z"), get("bin"), get("p"), get("batch"), flows, int(vectors[f"case{case}_base"])
    )
    loss = cm_loss(iwe, iwt)
    loss.backward()
    assert iwe.dtype == torch.float64 and iwe.shape == get("iwe").shape
    assert relative_error(iwe.detach(), get("iwe")) < TOLERANCE
    assert relative_error(iwt.detach(), get("iwt")) < TOLERANCE
    assert relative_error(loss.detach(), get("loss")) < TOLERANCE
    assert relative_error(flows.grad, get("grad_flows")) < TOLERANCE
