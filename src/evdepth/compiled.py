"""Just-in-time builds of the project's C++ extensions with ``torch.utils.cpp_extension.load``.

One home for what every compiled part shares (the CM kernel, ``backends/kernel/loader.py``, and the
synthetic world's renderer, ``sim/compiled_render.py``):

- the cache root (:func:`cache_dir`): env ``EVDEPTH_KERNEL_CACHE`` if set, else
  ``<repo root>/.cache/evdepth/kernels`` when this package lives in a source checkout (a ``pyproject.toml``
  two folders above this file's package), else ``$XDG_CACHE_HOME/evdepth/kernels`` (default ``~/.cache``);
- the build-folder tag (:func:`version_tag`, :func:`build_fingerprint`, :func:`folder_name`): torch and
  Python versions, and a digest of the compiler flags plus, where they target the build machine
  (``-march=native``), of this CPU's identity, so that a cache shared between machines or environments never
  hands one a binary built for another;
- stale build locks (:func:`remove_stale_lock`): torch serialises builds with a ``lock`` file in the build
  folder and waits for it to disappear, so a build killed half-way would block every later one. Before
  building we write ``owner.txt`` (host and pid of the builder); a ``lock`` whose owner process on this host
  is gone, or that is older than ``EVDEPTH_KERNEL_LOCK_STALE_MINUTES`` (default 30, far longer than a build),
  is removed;
- clear errors: :class:`ToolchainMissing` (no compiler or ninja: the extension cannot be built here at all)
  and :class:`CompiledBuildError` (a build that was tried and failed). ``EVDEPTH_KERNEL_VERBOSE=1`` shows the
  compiler output.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import shutil
import socket
import sys
import time
import types
from collections.abc import Callable, Sequence
from pathlib import Path

import torch

CACHE_ENV = "EVDEPTH_KERNEL_CACHE"
STALE_LOCK_ENV = "EVDEPTH_KERNEL_LOCK_STALE_MINUTES"
VERBOSE_ENV = "EVDEPTH_KERNEL_VERBOSE"
DEFAULT_STALE_LOCK_MINUTES = 30.0

# src/evdepth/compiled.py -> the checkout's root (where pyproject.toml is) in a source tree.
_REPO_ROOT = Path(__file__).resolve().parents[2]


class CompiledBuildError(RuntimeError):
    """A C++ extension could not be built; the message says what is missing and how to fix it."""


class ToolchainMissing(CompiledBuildError):
    """No C++ compiler, ninja or CUDA setup here: the extension cannot be built on this machine at all (as
    opposed to a build that was tried and failed, which is a bug to report)."""


def cache_dir() -> Path:
    """Root folder of the build cache (see the module docstring for the resolution order)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser().resolve()
    if (_REPO_ROOT / "pyproject.toml").is_file():
        return _REPO_ROOT / ".cache" / "evdepth" / "kernels"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "evdepth" / "kernels"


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


def build_fingerprint(cflags: Sequence[str], identity: Callable[[], str] = cpu_identity) -> str:
    """Digest (12 hex digits) of the compiler flags, plus ``identity()`` (this CPU) if any flag targets the
    build machine (``native``)."""
    parts = [" ".join(cflags)]
    if any("native" in flag for flag in cflags):
        parts.append(identity())
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:12]


def version_tag() -> str:
    """``torch<version>-py<major><minor>``: binaries of one torch and Python build only."""
    return f"torch{torch.__version__}-py{sys.version_info.major}{sys.version_info.minor}"


def folder_name(tag: str) -> str:
    """``tag`` with every character outside ``[A-Za-z0-9_.-]`` replaced by ``_`` (a safe folder name)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", tag)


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


def check_toolchain(fallback: str) -> None:
    """Raise :class:`ToolchainMissing` unless a C++ compiler (env ``CXX``, default ``c++``) and ninja are
    here; ``fallback`` completes the compiler message with the caller's alternative (e.g. another backend)."""
    compiler = os.environ.get("CXX", "c++")
    if shutil.which(compiler) is None:
        raise ToolchainMissing(
            f"no C++ compiler found: looked for '{compiler}' (env CXX, default 'c++') on PATH. "
            "Install one (Debian/Ubuntu: apt-get install g++; conda: conda install gxx) or set CXX to the "
            f"compiler's path; or {fallback}."
        )
    from torch.utils.cpp_extension import is_ninja_available

    if not is_ninja_available():
        raise ToolchainMissing("the 'ninja' build tool is missing: pip install ninja")


def build(
    name: str, sources: Sequence[Path], build_dir: Path, include_dir: Path, **kwargs: object
) -> types.ModuleType:
    """Compile (or load the cached build of) extension ``name`` from ``sources`` in ``build_dir``.

    The caller checks the toolchain first (:func:`check_toolchain`); ``kwargs`` go to
    ``torch.utils.cpp_extension.load`` (flags). A failed build raises :class:`CompiledBuildError`.
    """
    from torch.utils.cpp_extension import load

    build_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_lock(build_dir)
    owner = build_dir / "owner.txt"
    tmp = owner.with_name(f"owner.txt.{os.getpid()}.tmp")
    tmp.write_text(f"{socket.gethostname()} {os.getpid()}\n")
    os.replace(tmp, owner)
    try:
        return load(
            name=name,
            sources=[str(s) for s in sources],
            extra_include_paths=[str(include_dir)],
            build_directory=str(build_dir),
            verbose=os.environ.get(VERBOSE_ENV, "") == "1",
            **kwargs,
        )
    except (RuntimeError, OSError, ImportError) as exc:
        raise CompiledBuildError(
            f"building the evdepth C++ extension '{name}' in {build_dir} failed ({platform.system()}, "
            f"torch {torch.__version__}): {exc}. Set {VERBOSE_ENV}=1 to see the compiler output."
        ) from exc
