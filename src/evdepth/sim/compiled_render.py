"""The compiled renderer (``SimConfig.renderer = "compiled"``): ``render_cpu.cpp``, built just in time.

The C++ source next to this file computes the numpy renderer's whole per-sample chain (ray casting, surface
coordinates, trilinear mip sampling, intensity, log; see the source's header) in one pass per sample, rows
split over torch's intra-op threads (``torch.set_num_threads``; the app's ``threads``). It is compiled with
``torch.utils.cpp_extension.load`` on the first compiled renderer and cached by :mod:`evdepth.compiled`
(cache root, one build folder per torch and Python version and flags digest, with this CPU's identity since
the flags are ``-march=native``). Flags: ``-O3 -fopenmp -ffp-contract=off -march=native`` and
``-fno-trapping-math -fno-math-errno -mprefer-vector-width=512``: no contraction, so that its float32
arithmetic rounds as numpy's does; no floating-point traps or errno, which lets the compiler vectorise the
branch-free loops (selects, sqrt) without changing any result; full AVX-512 vectors where the CPU has them
(faster than GCC's default 256-bit ones: docs/benchmarks.md §2).
"""

from __future__ import annotations

import functools
import types
from pathlib import Path

import numpy as np
import torch

from evdepth import compiled
from evdepth.sim.camera import RayGrid
from evdepth.sim.scene import Hit, Scene
from evdepth.sim.textures import MipTexture

NAME = "evdepth_render_cpu"
SOURCE_DIR = Path(__file__).resolve().parent
SOURCES = ("render_cpu.cpp",)
CFLAGS = (
    "-O3",
    "-fopenmp",
    "-ffp-contract=off",
    "-fno-trapping-math",
    "-fno-math-errno",
    "-march=native",
    "-mprefer-vector-width=512",
)
LDFLAGS = ("-fopenmp",)
_FIELD = "SimConfig field 'renderer' = 'compiled'"
_FALLBACK = "set the SimConfig field renderer to 'numpy' (e.g. dataset.sim.renderer=numpy)"


def build_directory() -> Path:
    """Build folder of the renderer for this torch, Python, flag set and CPU."""
    tag = f"{compiled.version_tag()}-{compiled.build_fingerprint(CFLAGS)}"
    return compiled.cache_dir() / NAME / compiled.folder_name(tag)


@functools.cache
def extension() -> types.ModuleType:
    """The compiled renderer module (class ``CompiledScene``), built on first call.

    Raises :class:`~evdepth.compiled.ToolchainMissing` (no compiler or ninja) or
    :class:`~evdepth.compiled.CompiledBuildError` (a failed build), naming the config field and the fix.
    """
    try:
        compiled.check_toolchain(_FALLBACK)
        return compiled.build(
            NAME,
            [SOURCE_DIR / s for s in SOURCES],
            build_directory(),
            SOURCE_DIR,
            extra_cflags=list(CFLAGS),
            extra_ldflags=list(LDFLAGS),
        )
    except compiled.CompiledBuildError as exc:
        raise type(exc)(f"{_FIELD}: {exc}") from exc


class CompiledRenderer:
    """The scene, texture and camera of one :class:`~evdepth.sim.render.Renderer` held in C++.

    Args:
        scene, texture, grid: the renderer's scene, mip texture and ray grid (s H x s W samples).
        height, width: image size [px]; focal: fx = fy [px].
        log_contrast, log_eps, lod_bias, min_cos: the renderer's float32 shading constants.
    """

    def __init__(
        self,
        scene: Scene,
        texture: MipTexture,
        grid: RayGrid,
        height: int,
        width: int,
        focal: float,
        log_contrast: np.float32,
        log_eps: np.float32,
        lod_bias: np.float32,
        min_cos: np.float32,
    ) -> None:
        k = grid.supersample
        f64 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float64))  # noqa: E731
        f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
        # numpy's cos and sin of each yaw, computed per box as scene.py's _cast_box does, so that both
        # renderers start from equal float64 values.
        cos_sin = np.array([(np.cos(yaw), np.sin(yaw)) for yaw in scene.box_yaw]).reshape(-1, 2)
        self._scene = extension().CompiledScene(
            f32(grid.X),
            f32(grid.Y),
            f64(scene.room),
            f64(scene.box_centre.reshape(-1, 3)),
            f64(scene.box_half.reshape(-1, 3)),
            f64(cos_sin),
            f64(scene.pole_centre.reshape(-1, 2)),
            f64(scene.pole_radius.reshape(-1)),
            f64(scene.pole_tops.reshape(-1)),
            f64(scene.pole_map.reshape(-1, 4)),
            f64(scene.corners.reshape(-1, 8, 3)),
            f32(scene.surface_table),
            f32(texture.atlas),
            f32(texture.level_columns),
            texture.size,
            height,
            width,
            k,
            float(np.float32(1.0 / (focal * k))),
            float(log_contrast),
            float(log_eps),
            float(lod_bias),
            float(min_cos),
            float(scene.texel),
        )

    def render(self, pose: np.ndarray) -> tuple[np.ndarray, Hit]:
        """(log intensity (H, W) float64, the :class:`Hit` on the sample grid) at camera-to-world ``pose``
        (4, 4)."""
        pose_t = torch.from_numpy(np.ascontiguousarray(pose, dtype=np.float64))
        log_intensity, depth, surface, dx, dy, dz = self._scene.render(pose_t)
        return log_intensity.numpy(), Hit(depth.numpy(), surface.numpy(), dx.numpy(), dy.numpy(), dz.numpy())
