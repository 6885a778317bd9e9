"""Building the kernel ops: cache location, stale-lock cleanup, clear errors, OpenMP flags, and a compile-only
check of the CUDA source with nvcc (CI has nvcc but a CPU build of torch)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest
import torch

from evdepth.backends.kernel import KernelToolchainMissing, loader


def test_cache_dir_defaults_to_the_repository_and_follows_the_env(monkeypatch, tmp_path):
    monkeypatch.delenv(loader.CACHE_ENV, raising=False)
    repo_root = Path(loader.__file__).resolve().parents[2]
    assert loader.kernel_cache_dir() == repo_root / ".cache" / "evdepth" / "kernels"
    monkeypatch.setenv(loader.CACHE_ENV, str(tmp_path / "kcache"))
    assert loader.kernel_cache_dir() == (tmp_path / "kcache").resolve()
    build = loader.build_directory(loader.CPU_NAME)
    assert build.parent == (tmp_path / "kcache" / loader.CPU_NAME).resolve()
    assert f"py{sys.version_info.major}{sys.version_info.minor}" in build.name


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_lock_of_a_dead_builder_is_removed(tmp_path):
    lock = tmp_path / "lock"
    lock.touch()
    (tmp_path / "owner.txt").write_text(f"{socket.gethostname()} {_dead_pid()}\n")
    assert loader.remove_stale_lock(tmp_path, stale_minutes=60.0)
    assert not lock.exists()


def test_lock_of_a_live_builder_is_kept_until_too_old(tmp_path):
    lock = tmp_path / "lock"
    lock.touch()
    (tmp_path / "owner.txt").write_text(f"{socket.gethostname()} {os.getpid()}\n")
    assert not loader.remove_stale_lock(tmp_path, stale_minutes=60.0)
    assert lock.exists()
    old = time.time() - 2 * 3600
    os.utime(lock, (old, old))
    assert loader.remove_stale_lock(tmp_path, stale_minutes=60.0)
    assert not lock.exists()


def test_missing_compiler_gives_a_clear_error(monkeypatch):
    monkeypatch.setenv("CXX", "no-such-compiler-xyz")
    with pytest.raises(KernelToolchainMissing, match="no C\\+\\+ compiler found.*no-such-compiler-xyz.*CXX"):
        loader._check_compiler()


def test_cuda_build_refused_cleanly_without_cuda():
    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    reason = loader.cuda_unavailable_reason()
    assert reason is not None
    with pytest.raises(KernelToolchainMissing, match="cannot build the CUDA CM op"):
        loader.cuda_extension.__wrapped__()


def test_cpu_build_uses_openmp():
    try:
        loader.cpu_extension()
    except KernelToolchainMissing as exc:
        pytest.skip(f"the kernel CPU op cannot be built here: {exc}")
    ninja = (loader.build_directory(loader.CPU_NAME) / "build.ninja").read_text()
    cflags = next(line for line in ninja.splitlines() if line.startswith("cflags"))
    ldflags = next(line for line in ninja.splitlines() if line.startswith("ldflags"))
    assert "-fopenmp" in cflags and "-O3" in cflags and "-fopenmp" in ldflags
    # No contraction (determinism of vectorised loops), then the ISA flags: -march=native unless overridden.
    assert "-ffp-contract=off" in cflags
    for flag in loader.isa_cflags():
        assert flag in cflags


def test_build_folder_names_the_flags_and_the_cpu(monkeypatch):
    """A shared cache never hands one CPU a binary built for another, nor one set of flags another's build."""
    monkeypatch.delenv(loader.CFLAGS_ENV, raising=False)
    assert loader.isa_cflags() == ["-march=native"]
    native = loader.build_directory(loader.CPU_NAME)
    monkeypatch.setattr(loader, "cpu_identity", lambda: "another CPU")
    assert loader.build_directory(loader.CPU_NAME) != native  # -march=native: the CPU is part of the name
    monkeypatch.setenv(loader.CFLAGS_ENV, "-mavx2 -mfma")
    assert loader.cpu_cflags()[-2:] == ["-mavx2", "-mfma"] and "-march=native" not in loader.cpu_cflags()
    portable = loader.build_directory(loader.CPU_NAME)
    monkeypatch.setattr(loader, "cpu_identity", lambda: "a third CPU")
    assert loader.build_directory(loader.CPU_NAME) == portable != native  # explicit ISA: the CPU is not
    monkeypatch.setenv(loader.CFLAGS_ENV, "")
    assert loader.isa_cflags() == [] and loader.build_directory(loader.CPU_NAME) != portable


def _nvcc() -> str | None:
    found = shutil.which("nvcc")
    if found:
        return found
    for candidate in ("/usr/local/bin/nvcc", "/usr/local/cuda/bin/nvcc"):
        if Path(candidate).is_file():
            return candidate
    return None


@pytest.mark.slow
def test_cuda_source_compiles_with_nvcc(tmp_path):
    """Compile (not run) cm_cuda.cu to an object file against torch's headers, so that an error in the CUDA
    code fails CI even where torch is a CPU build. A CPU torch lacks one generated header
    (c10/cuda/impl/cuda_cmake_macros.h); a stand-in with the content a CUDA build ships is provided."""
    nvcc = _nvcc()
    if nvcc is None:
        pytest.skip("nvcc not found (PATH, /usr/local/bin, /usr/local/cuda/bin): CUDA compile check skipped")
    from torch.utils.cpp_extension import include_paths

    shim = tmp_path / "include"
    macros = shim / "c10" / "cuda" / "impl" / "cuda_cmake_macros.h"
    macros.parent.mkdir(parents=True)
    macros.write_text("#pragma once\n#define C10_CUDA_BUILD_SHARED_LIBS\n")
    cmd = [
        nvcc,
        "-c",
        str(loader.SOURCE_DIR / "cm_cuda.cu"),
        "-o",
        str(tmp_path / "cm_cuda.o"),
        "-std=c++20",
        *loader.CUDA_FLAGS,
        "-Xcompiler",
        "-fPIC",
        "-D__CUDA_NO_HALF_OPERATORS__",
        "-D__CUDA_NO_HALF_CONVERSIONS__",
        "-D__CUDA_NO_HALF2_OPERATORS__",
        "-DTORCH_API_INCLUDE_EXTENSION_H",
        f"-DTORCH_EXTENSION_NAME={loader.CUDA_NAME}",
        *[f"-I{p}" for p in include_paths()],
        f"-I{shim}",
        f"-I{sysconfig.get_paths()['include']}",
        f"-I{loader.SOURCE_DIR}",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, f"nvcc failed:\n{result.stderr[-4000:]}"
    assert (tmp_path / "cm_cuda.o").stat().st_size > 0
