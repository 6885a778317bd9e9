"""Just-in-time build and loading of the C++ CPU and CUDA CM ops.

The sources next to this file (``cm_event.h``, ``cm_cpu_simd.h``, ``cm_cpu.cpp``, ``cm_cuda.cu``) are
compiled with ``torch.utils.cpp_extension.load`` on first use and cached. The machinery every compiled part
of the project shares (cache root, flags digest, stale locks, clear errors) is :mod:`evdepth.compiled`:

- cache root: env ``EVDEPTH_KERNEL_CACHE`` if set, else ``<repo root>/.cache/evdepth/kernels`` in a source
  checkout, else ``$XDG_CACHE_HOME/evdepth/kernels`` (default ``~/.cache``) for a regular install;
- one build folder per extension, torch version and Python version, e.g.
  ``evdepth_cm_cpu/torch2.13.0_cpu-py312-avx2-<hash>``, so different environments never share binaries. For
  the CPU op the name carries the vector variant the flags select (:func:`build_isa`: ``avx512``, ``avx2`` or
  ``scalar``, the compiled op's ``isa()``) and ``<hash>`` is a digest of the effective compiler flags and,
  where they target the build machine (``-march=native``), of this CPU's identity (model and ISA feature
  flags from ``/proc/cpuinfo``): a cache folder shared between machines (network home, container image)
  never hands one CPU a binary built for another. torch itself rebuilds when the sources or flags change.

Flags of the CPU op: ``-O3 -fopenmp -ffp-contract=off`` always (the op parallelises with
``at::parallel_for``, which torch backs with OpenMP; no floating-point contraction, so that a vectorised
loop and its scalar remainder round alike and the results stay bit-identical for every thread count and
grain), then the ISA flags: ``-march=native`` by default (the op's loops are written to be vectorised, and
the splat and scatter have AVX-512 and AVX2 versions, the warp and adjoint AVX2 ones; figures against a
baseline x86-64 build: ``NOTES.md``),
or env ``EVDEPTH_KERNEL_CFLAGS`` if set (space separated; it replaces ``-march=native``, e.g. ``-mavx2 -mfma``
for the AVX2 variant, which also runs on CPUs without AVX-512, or an empty string for the compiler's default
target: the portable scalar reference).

Stale locks of a build killed half-way are removed before building (:func:`remove_stale_lock`, owner gone
or older than ``EVDEPTH_KERNEL_LOCK_STALE_MINUTES``, default 30 minutes).
"""

from __future__ import annotations

import functools
import os
import subprocess
import types
from pathlib import Path

import torch

from evdepth import compiled

# The shared build machinery under this module's earlier names (jobs, tests and the package import them here).
from evdepth.compiled import (  # noqa: F401
    CACHE_ENV,
    DEFAULT_STALE_LOCK_MINUTES,
    STALE_LOCK_ENV,
    cpu_identity,
    remove_stale_lock,
)
from evdepth.compiled import CompiledBuildError as KernelBuildError  # noqa: F401
from evdepth.compiled import ToolchainMissing as KernelToolchainMissing
from evdepth.compiled import cache_dir as kernel_cache_dir

CFLAGS_ENV = "EVDEPTH_KERNEL_CFLAGS"
CPU_NAME = "evdepth_cm_cpu"
CUDA_NAME = "evdepth_cm_cuda"

SOURCE_DIR = Path(__file__).resolve().parent
CPU_SOURCES = ("cm_cpu.cpp",)
CUDA_SOURCES = ("cm_cuda.cu",)
BASE_CFLAGS = ("-O3", "-fopenmp", "-ffp-contract=off")
DEFAULT_ISA_CFLAGS = ("-march=native",)
BASE_LDFLAGS = ("-fopenmp",)
CUDA_FLAGS = ("-O3", "--expt-relaxed-constexpr")


def isa_cflags() -> list[str]:
    """ISA flags of the CPU op: env ``EVDEPTH_KERNEL_CFLAGS`` (space separated) if set, else
    ``-march=native``."""
    env = os.environ.get(CFLAGS_ENV)
    return env.split() if env is not None else list(DEFAULT_ISA_CFLAGS)


def cpu_cflags() -> list[str]:
    """Every compiler flag of the CPU op: the fixed ones, then :func:`isa_cflags`."""
    return [*BASE_CFLAGS, *isa_cflags()]


def build_fingerprint(cflags: list[str]) -> str:
    """Digest (12 hex digits) of the compiler flags, plus :func:`cpu_identity` if any flag targets the build
    machine (``native``)."""
    return compiled.build_fingerprint(cflags, cpu_identity)


@functools.cache
def build_isa(cflags: tuple[str, ...]) -> str:
    """The vector variant of the CPU op's splat and scatter that ``cflags`` compile (``cm_cpu_simd.h``):
    ``avx512`` where the compiler then defines ``__AVX512F__``, ``avx2`` where ``__AVX2__``, else ``scalar``;
    ``unknown`` if the compiler (env ``CXX``, default ``c++``) cannot be asked. Asked of the compiler's
    predefined macros, so it holds for ``-march=native`` and explicit flags alike."""
    compiler = os.environ.get("CXX", "c++")
    try:
        result = subprocess.run(
            [compiler, *cflags, "-dM", "-E", "-x", "c++", os.devnull],
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    macros = {line.split()[1] for line in result.stdout.splitlines() if line.startswith("#define ")}
    if "__AVX512F__" in macros:
        return "avx512"
    if "__AVX2__" in macros:
        return "avx2"
    return "scalar"


def build_directory(name: str) -> Path:
    """Build folder of extension ``name`` for the running torch and Python versions (and, for the CPU op, its
    ISA variant, its flags and this CPU: see the module docstring)."""
    tag = compiled.version_tag()
    if name == CPU_NAME:
        cflags = cpu_cflags()
        tag += f"-{build_isa(tuple(cflags))}-{build_fingerprint(cflags)}"
    return kernel_cache_dir() / name / compiled.folder_name(tag)


def _check_compiler() -> None:
    compiled.check_toolchain("use another CM backend (backend=batched)")


def _build(name: str, sources: tuple[str, ...], **kwargs: object) -> types.ModuleType:
    _check_compiler()
    return compiled.build(
        name, [SOURCE_DIR / s for s in sources], build_directory(name), SOURCE_DIR, **kwargs
    )


@functools.cache
def cpu_extension() -> types.ModuleType:
    """The compiled CPU op module (``forward``, ``backward``, ``events_valid``, ``isa``), built on first
    call."""
    return _build(
        CPU_NAME,
        CPU_SOURCES,
        extra_cflags=cpu_cflags(),
        extra_ldflags=list(BASE_LDFLAGS),
    )


def cuda_unavailable_reason() -> str | None:
    """Why the CUDA op cannot be built here, or None if it can (GPU torch, a device and a toolkit)."""
    from torch.utils.cpp_extension import CUDA_HOME

    if torch.version.cuda is None:
        return f"torch {torch.__version__} is a CPU-only build"
    if not torch.cuda.is_available():
        return "no CUDA device is visible (torch.cuda.is_available() is False)"
    if CUDA_HOME is None:
        return "no CUDA toolkit found (set CUDA_HOME to the toolkit that has bin/nvcc)"
    return None


@functools.cache
def cuda_extension() -> types.ModuleType:
    """The compiled CUDA op module (``forward``, ``backward``), built on first call."""
    reason = cuda_unavailable_reason()
    if reason is not None:
        raise KernelToolchainMissing(f"cannot build the CUDA CM op: {reason}")
    return _build(
        CUDA_NAME,
        CUDA_SOURCES,
        extra_cflags=["-O3"],
        extra_cuda_cflags=list(CUDA_FLAGS),
    )
