"""Renderer of the synthetic world: log intensity, z-depth and surface ids for one camera pose."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np

from evdepth.sim.camera import RayGrid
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
    """

    def __init__(
        self,
        scene: Scene,
        texture: MipTexture,
        K: np.ndarray,
        height: int,
        width: int,
        cfg: SimConfig,
        threads: int = 1,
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
        # Bands of whole pixel rows rendered side by side (threads > 1): every sample is computed as in
        # one piece, so the frame is bit-identical; numpy releases the GIL inside its array loops.
        k = cfg.supersample
        edges = np.linspace(0, height, max(1, min(threads, height)) + 1).round().astype(int)
        self._bands = [
            (int(a), int(b), RayGrid(self.grid.X, self.grid.Y[a * k : b * k], k))
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
        self._pool = ThreadPoolExecutor(len(self._bands)) if len(self._bands) > 1 else None

    def render(self, pose: np.ndarray) -> Frame:
        """Render at camera-to-world ``pose`` (4, 4).

        Call it inside ``np.errstate(divide="ignore", invalid="ignore")``: rays parallel to a plane give
        harmless infinities (the context is not entered per frame because that is costly).
        """
        if self._pool is None:
            return self._render_rows(pose, self.height, self.grid)
        parts = [f.result() for f in [self._pool.submit(self._render_band, pose, b) for b in self._bands]]
        hits = [part.hit for part in parts]
        hit = Hit(*(np.concatenate([getattr(h, f.name) for h in hits]) for f in fields(Hit)))
        return Frame(np.concatenate([part.log_intensity for part in parts]), hit)

    def _render_band(self, pose: np.ndarray, band: tuple[int, int, RayGrid]) -> Frame:
        # A worker thread does not share the caller's floating-point error state.
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._render_rows(pose, band[1] - band[0], band[2])

    def _render_rows(self, pose: np.ndarray, rows: int, grid: RayGrid) -> Frame:
        """The frame of ``rows`` pixel rows whose samples are the rays of ``grid``."""
        rotation, origin = pose[:3, :3], pose[:3, 3]
        hit = cast_rays_unchecked(self.scene, rotation, origin, grid)
        s, t, footprint, cos, albedo, contrast = surface_coordinates(
            self.scene, hit, origin, self.focal, grid
        )
        # Footprint on the surface in level-0 texels, along the major axis of the pixel's ellipse.
        lod = np.log2(footprint / np.maximum(cos, self.min_cos)) + self.lod_bias
        value = self.texture.sample(s, t, lod)
        intensity = albedo * np.exp(self.log_contrast * contrast * (value - 1))
        k = grid.supersample
        if k > 1:
            intensity = intensity.reshape(rows, k, self.width, k).mean(axis=(1, 3))
        return Frame(np.log(intensity + self.log_eps).astype(np.float64), hit)

    def depth(self, pose: np.ndarray, grid: RayGrid) -> np.ndarray:
        """(rows, cols) float32 z-depth [m] along the rays of ``grid`` (0 where a ray hits nothing)."""
        hit = cast_rays(self.scene, pose[:3, :3], pose[:3, 3], grid)
        return np.where(np.isfinite(hit.depth) & (hit.depth > 0), hit.depth, 0).astype(np.float32)
