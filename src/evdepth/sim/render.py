"""Renderer of the synthetic world: log intensity, z-depth and surface ids for one camera pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.sim.camera import RayGrid
from evdepth.sim.compiled_render import CompiledRenderer
from evdepth.sim.config import SimConfig
from evdepth.sim.scene import Hit, Scene, cast_rays, cast_rays_unchecked, surface_coordinates
from evdepth.sim.textures import MipTexture


@dataclass
class Frame:
    """One render. ``log_intensity`` (H, W) float64 at pixel resolution (averaged over the s x s samples in
    linear intensity); ``hit`` holds depth / surface ids / rays on the (s H, s W) sample grid."""

    log_intensity: np.ndarray
    hit: Hit


class Renderer:
    """Renders a :class:`Scene` textured with one tileable texture through a pinhole camera.

    Intensity of a sample = albedo(surface) * exp(-log_contrast * contrast(surface) * (1 - texture(s, t))),
    in (0, 1]: the texture value sets the log reflectance, so a texture gradient gives the same
    log-intensity gradient (hence event rate) in dark and bright parts; an untextured surface (contrast 0)
    shows its albedo. The texture is sampled trilinearly at the mip level of the sample's footprint on the
    surface.

    ``cfg.renderer`` picks the implementation of :meth:`render`: ``numpy`` (below) or ``compiled``
    (:mod:`evdepth.sim.compiled_render`, built here on first use), which computes the same frame within
    float32 rounding. :meth:`depth` (ground truth) always casts with numpy.
    """

    def __init__(
        self, scene: Scene, texture: MipTexture, K: np.ndarray, height: int, width: int, cfg: SimConfig
    ) -> None:
        self.scene = scene
        self.texture = texture
        self.height, self.width = height, width
        self.grid = RayGrid.for_image(K, height, width, cfg.supersample)
        self.focal = float(K[0, 0])
        self.log_contrast = np.float32(cfg.log_contrast)
        self.log_eps = np.float32(cfg.log_eps)
        self.lod_bias = np.float32(cfg.mip_bias - np.log2(cfg.texel))
        self.min_cos = np.float32(cfg.min_cos_incidence)
        self.compiled = (
            CompiledRenderer(
                scene,
                texture,
                self.grid,
                height,
                width,
                self.focal,
                self.log_contrast,
                self.log_eps,
                self.lod_bias,
                self.min_cos,
            )
            if cfg.renderer == "compiled"
            else None
        )

    def render(self, pose: np.ndarray) -> Frame:
        """Render at camera-to-world ``pose`` (4, 4).

        Call it inside ``np.errstate(divide="ignore", invalid="ignore")``: rays parallel to a plane give
        harmless infinities (the context is not entered per frame because that is costly).
        """
        if self.compiled is not None:
            return Frame(*self.compiled.render(pose))
        rotation, origin = pose[:3, :3], pose[:3, 3]
        hit = cast_rays_unchecked(self.scene, rotation, origin, self.grid)
        s, t, footprint, cos, albedo, contrast = surface_coordinates(
            self.scene, hit, origin, self.focal, self.grid
        )
        # Footprint on the surface in level-0 texels, along the major axis of the pixel's ellipse.
        lod = np.log2(footprint / np.maximum(cos, self.min_cos)) + self.lod_bias
        value = self.texture.sample(s, t, lod)
        intensity = albedo * np.exp(self.log_contrast * contrast * (value - 1))
        k = self.grid.supersample
        if k > 1:
            intensity = intensity.reshape(self.height, k, self.width, k).mean(axis=(1, 3))
        return Frame(np.log(intensity + self.log_eps).astype(np.float64), hit)

    def depth(self, pose: np.ndarray, grid: RayGrid) -> np.ndarray:
        """(rows, cols) float32 z-depth [m] along the rays of ``grid`` (0 where a ray hits nothing)."""
        hit = cast_rays(self.scene, pose[:3, :3], pose[:3, 3], grid)
        return np.where(np.isfinite(hit.depth) & (hit.depth > 0), hit.depth, 0).astype(np.float32)
