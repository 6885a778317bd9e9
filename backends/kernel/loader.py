"""Just-in-time build and loading of the C++ CPU and CUDA CM ops.

The sources next to this file (``cm_event.h``, ``cm_cpu_simd.h``, ``cm_cpu.cpp``, ``cm_cuda.cu``) are
compiled with ``torch.utils.cpp_extension.load`` on first use and cached:

- cache root: env ``EVDEPTH_KERNEL_CACHE`` if set, else ``<repo root>/.cache/evdepth/kernels`` when this
  package lives in a source checkout (a ``pyproject.toml`` two folders up), else
  ``$XDG_CACHE_HOME/evdepth/kernels`` (default ``~/.cache``) for a regular install;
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

Stale locks: torch serialises builds with a ``lock`` file in the build folder and waits for it to
disappear. A build killed half-way leaves that file and every later build would wait forever. Before
building we therefore write ``owner.txt`` (host and pid of the builder); a ``lock`` whose owner process
on this host is gone, or that is older than ``EVDEPTH_KERNEL_LOCK_STALE_MINUTES`` (default 30 minutes,
far longer than a build), is removed.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import re
import shutil
import socket
import subprocess
import sys
import time
import types
from pathlib import Path

import torch

CACHE_ENV = "EVDEPTH_KERNEL_CACHE"
CFLAGS_ENV = "EVDEPTH_KERNEL_CFLAGS"
STALE_LOCK_ENV = "EVDEPTH_KERNEL_LOCK_STALE_MINUTES"
DEFAULT_STALE_LOCK_MINUTES = 30.0
CPU_NAME = "evdepth_cm_cpu"
CUDA_NAME = "evdepth_cm_cuda"

SOURCE_DIR = Path(__file__).resolve().parent
CPU_SOURCES = ("cm_cpu.cpp",)
CUDA_SOURCES = ("cm_cuda.cu",)
HEADERS = ("cm_event.h", "cm_cpu_simd.h")
BASE_CFLAGS = ("-O3", "-fopenmp", "-ffp-contract=off")
DEFAULT_ISA_CFLAGS = ("-march=native",)
BASE_LDFLAGS = ("-fopenmp",)
CUDA_FLAGS = ("-O3", "--expt-relaxed-constexpr")


class KernelBuildError(RuntimeError):
    """The C++/CUDA op could not be built; the message says what is missing and how to fix it."""


class KernelToolchainMissing(KernelBuildError):
    """No C++ compiler, ninja or CUDA setup here: the op cannot be built on this machine at all (as opposed
    to a build that was tried and failed, which is a bug to report)."""


def kernel_cache_dir() -> Path:
    """Root folder of the kernel build cache (see the module docstring for the resolution order)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser().resolve()
    repo_root = SOURCE_DIR.parents[1]
    if (repo_root / "pyproject.toml").is_file():
        return repo_root / ".cache" / "evdepth" / "kernels"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "evdepth" / "kernels"


def isa_cflags() -> list[str]:
    """ISA flags of the CPU op: env ``EVDEPTH_KERNEL_CFLAGS`` (space separated) if set, else
    ``-march=native``."""
    env = os.environ.get(CFLAGS_ENV)
    return env.split() if env is not None else list(DEFAULT_ISA_CFLAGS)


def cpu_cflags() -> list[str]:
    """Every compiler flag of the CPU op: the fixed ones, then :func:`isa_cflags`."""
    return [*BASE_CFLAGS, *isa_cflags()]


def cpu_identity() -> str:
    """This CPU's model and ISA feature flags (Linux: the first processor of ``/proc/cpuinfo``), or the
    platform's machine and processor names elsewhere."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    fields = {}
    for line in lines:
        key, _, value = line.partition(":")
        key = key.strip()
        if key in ("vendor_id", "model name", "flags", "Features", "CPU part") and key not in fields:
            fields[key] = " ".join(sorted(value.split())) if key in ("flags", "Features") else value.strip()
    if fields:
        return "; ".join(f"{k}: {v}" for k, v in sorted(fields.items()))
    return f"{platform.machine()} {platform.processor()}"


def build_fingerprint(cflags: list[str]) -> str:
    """Digest (12 hex digits) of the compiler flags, plus :func:`cpu_identity` if any flag targets the build
    machine (``native``)."""
    parts = [" ".join(cflags)]
    if any("native" in flag for flag in cflags):
        parts.append(cpu_identity())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:12]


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
    tag = f"torch{torch.__version__}-py{sys.version_info.major}{sys.version_info.minor}"
    if name == CPU_NAME:
        cflags = cpu_cflags()
        tag += f"-{build_isa(tuple(cflags))}-{build_fingerprint(cflags)}"
    return kernel_cache_dir() / name / re.sub(r"[^A-Za-z0-9_.-]", "_", tag)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_lock(build_dir: Path, stale_minutes: float | None = None) -> bool:
    """Remove torch's ``lock`` file in ``build_dir`` if its builder is gone; return True if removed.

    The lock is stale when ``owner.txt`` names a process on this host that no longer exists, or when the
    lock is older than ``stale_minutes`` (default: env ``EVDEPTH_KERNEL_LOCK_STALE_MINUTES`` or 30).
    """
    lock = build_dir / "lock"
    if not lock.exists():
        return False
    if stale_minutes is None:
        stale_minutes = float(os.environ.get(STALE_LOCK_ENV, DEFAULT_STALE_LOCK_MINUTES))
    owner_gone = False
    owner = build_dir / "owner.txt"
    try:
        host, pid = owner.read_text().split()
        owner_gone = host == socket.gethostname() and not _pid_alive(int(pid))
    except (OSError, ValueError):
        pass
    try:
        too_old = time.time() - lock.stat().st_mtime > 60.0 * stale_minutes
    except FileNotFoundError:
        return False
    if not (owner_gone or too_old):
        return False
    try:
        lock.unlink()
    except FileNotFoundError:
        return False
    return True


def _check_compiler() -> None:
    compiler = os.environ.get("CXX", "c++")
    if shutil.which(compiler) is None:
        raise KernelToolchainMissing(
            f"no C++ compiler found: looked for '{compiler}' (env CXX, default 'c++') on PATH. "
            "Install one (Debian/Ubuntu: apt-get install g++; conda: conda install gxx) or set CXX to the "
            "compiler's path; or use another CM backend (backend=batched)."
        )
    from torch.utils.cpp_extension import is_ninja_available

    if not is_ninja_available():
        raise KernelToolchainMissing("the 'ninja' build tool is missing: pip install ninja")


def _build(name: str, sources: tuple[str, ...], **kwargs: object) -> types.ModuleType:
    from torch.utils.cpp_extension import load

    _check_compiler()
    build_dir = build_directory(name)
    build_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_lock(build_dir)
    owner = build_dir / "owner.txt"
    tmp = owner.with_name(f"owner.txt.{os.getpid()}.tmp")
    tmp.write_text(f"{socket.gethostname()} {os.getpid()}\n")
    os.replace(tmp, owner)
    try:
        return load(
            name=name,
            sources=[str(SOURCE_DIR / s) for s in sources],
            extra_include_paths=[str(SOURCE_DIR)],
            build_directory=str(build_dir),
            verbose=os.environ.get("EVDEPTH_KERNEL_VERBOSE", "") == "1",
            **kwargs,
        )
    except (RuntimeError, OSError, ImportError) as exc:
        raise KernelBuildError(
            f"building the evdepth kernel '{name}' in {build_dir} failed ({platform.system()}, "
            f"torch {torch.__version__}): {exc}. Set EVDEPTH_KERNEL_VERBOSE=1 to see the compiler output."
        ) from exc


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
