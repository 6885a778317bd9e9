"""Every ISA build of the CPU op that this machine can run computes bit for bit what the portable build
computes (``torch.equal`` on images, saved state and gradient, and the compiled CM loss and its gradients):
the hand-written AVX-512 and AVX2 splat and scatter, the AVX2 warp and adjoint (``cm_cpu_simd.h``) and the
loss's vectorised lanes (``cm_loss_cpu.h``) against the scalar loops of a build without ISA flags.

Each build runs in its own subprocess (the ISA flags are read when the op is built, once per process); the
builds are cached on disk, in folders that name the ISA variant (``loader.build_isa``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from evdepth.backends.kernel import KernelToolchainMissing, loader

# Forward and backward of the op with seeded gradients, planar and interleaved per pixel (both motion models),
# and the compiled CM loss on its images (per reference and its mean), on a float32 case with two windows,
# masked events, padding and bin ranges that are not multiples of 8 or 16 events; saved with the build's ISA
# variant.
_CASE = """
import sys, torch
from evdepth.backends.kernel import cpu_extension
from evdepth.bench.synthetic_inputs import synthetic_cm_inputs
xy, z, b, p, w, flows = [t.detach() for t in synthetic_cm_inputs(777, batch_size=2, num_bins=6, height=40,
                                                                    width=52).args()]
ext = cpu_extension()
iwe, iwt, positions, valid, order = ext.forward(xy, z, b, p, w, flows, 3, 64, False)
g = torch.Generator().manual_seed(0)
grads = [torch.randn(iwe.shape, generator=g) for _ in range(2)]
result = {"iwe": iwe, "iwt": iwt, "positions": positions, "valid": valid, "order": order}
for linear in (False, True):
    state = (xy, z, b, p, w, flows, *ext.forward(xy, z, b, p, w, flows, 3, 64, linear)[2:], 3, 64, linear)
    key = "grad_linear" if linear else "grad"
    result[key] = ext.backward(*grads, *state)
    pairs = torch.stack(grads, -1)
    result[key + "_interleaved"] = ext.backward(pairs[..., 0], pairs[..., 1], *state)
loss, count = ext.cm_loss_forward(iwe, iwt, 1e-9, False)
loss_grads = ext.cm_loss_backward(torch.rand(loss.shape, generator=g), iwe, iwt, count, 1e-9)
mean = ext.cm_loss_forward(iwe, iwt, 1e-9, True)[0]
mean_grads = ext.cm_loss_backward(torch.rand((), generator=g), iwe, iwt, count, 1e-9)
result.update(loss=loss, loss_grad_iwe=loss_grads[..., 0], loss_grad_iwt=loss_grads[..., 1], isa=ext.isa())
result.update(mean=mean, mean_grads=mean_grads)
torch.save(result, sys.argv[1])
"""

# ISA builds: (test id, EVDEPTH_KERNEL_CFLAGS or None for the default -march=native, the ISA variant it must
# compile, the /proc/cpuinfo flags the CPU needs to run it).
ISA_BUILDS = [
    ("native-avx512", None, "avx512", ("avx512f",)),
    ("native-avx2", None, "avx2", ("avx2",)),
    ("avx2-fma", "-mavx2 -mfma", "avx2", ("avx2", "fma")),
]


def _cpu_flags() -> set[str]:
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        return set()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            return set(line.partition(":")[2].split())
    return set()


def _run_case(out: Path, cflags: str | None) -> dict:
    env = dict(os.environ)
    if cflags is None:
        env.pop(loader.CFLAGS_ENV, None)
    else:
        env[loader.CFLAGS_ENV] = cflags
    subprocess.run([sys.executable, "-c", _CASE, str(out)], check=True, timeout=900, env=env)
    return torch.load(out)


@pytest.fixture(scope="module")
def portable(tmp_path_factory) -> dict:
    """The portable build's results (EVDEPTH_KERNEL_CFLAGS="": the compiler's default target, scalar
    loops)."""
    try:
        loader._check_compiler()
    except KernelToolchainMissing as exc:
        pytest.skip(f"the kernel CPU op cannot be built here: {exc}")
    result = _run_case(tmp_path_factory.mktemp("portable") / "portable.pt", "")
    assert result["isa"] == "scalar"
    for key in ("grad", "grad_linear"):
        assert torch.equal(result[key + "_interleaved"], result[key]), key
    return result


@pytest.mark.parametrize(
    ("cflags", "isa", "needs"), [b[1:] for b in ISA_BUILDS], ids=[b[0] for b in ISA_BUILDS]
)
def test_isa_build_matches_the_portable_build(portable, tmp_path, cflags, isa, needs):
    missing = [flag for flag in needs if flag not in _cpu_flags()]
    if missing:
        pytest.skip(f"this CPU lacks {', '.join(missing)}: the {isa} build cannot run here")
    if cflags is None and loader.build_isa(tuple(loader.BASE_CFLAGS + loader.DEFAULT_ISA_CFLAGS)) != isa:
        pytest.skip(f"-march=native does not select the {isa} variant on this CPU")
    result = _run_case(tmp_path / "isa.pt", cflags)
    assert result.pop("isa") == isa
    for key in ("grad", "grad_linear"):  # the gradients' layout does not change a bit
        assert torch.equal(result[key + "_interleaved"], result[key]), key
    assert bool(result["valid"].any()) and not bool(
        result["valid"].all()
    )  # live and masked events both present
    for key, value in result.items():
        assert torch.equal(value, portable[key]), key


def test_build_folder_names_the_isa_variant(monkeypatch):
    """The build folder of each flag set names the variant it compiles (the speed study reports it too)."""
    monkeypatch.setenv(loader.CFLAGS_ENV, "")
    assert "-scalar-" in loader.build_directory(loader.CPU_NAME).name
    monkeypatch.setenv(loader.CFLAGS_ENV, "-mavx2 -mfma")
    assert "-avx2-" in loader.build_directory(loader.CPU_NAME).name
