"""Procedural tileable surface textures and their band-limited (trilinear mip-mapped) sampling.

A texture is an (N, N) float32 image with values in [0, 1] that tiles seamlessly; texel (i, j) covers
[j, j + 1) x [i, i + 1) in texel coordinates (s, t) = (u, v) / texel, with u, v in metres on the surface.
Sampling filters with a mip pyramid of 2 x 2 box averages and blends two levels, so that the texture is
band-limited to the pixel footprint and ESIM sees no aliasing (no flicker as the camera moves).
"""

from __future__ import annotations

import cv2
import numpy as np

TEXTURE_FAMILIES = ("noise", "checker", "stripes", "blobs")


def noise_texture(
    n: int, texel: float, beta: float, min_wavelength: float, max_wavelength: float, rng: np.random.Generator
) -> np.ndarray:
    """Fractal noise: white noise shaped to amplitude spectrum |k|^-beta within [1/max_wl, 1/min_wl].

    The band edges roll off smoothly (cosine ramps one octave wide), values are mapped through a logistic
    close to the normal CDF so that the histogram spans [0, 1] evenly.
    """
    ky = np.fft.fftfreq(n, d=texel)[:, None]
    kx = np.fft.rfftfreq(n, d=texel)[None, :]
    k = np.sqrt(kx * kx + ky * ky)
    k[0, 0] = 1.0 / (n * texel)  # placeholder for the mean, which the window removes
    log_k = np.log2(k)
    # Cosine ramps over one octave: 0 below k_lo / 2 and above 2 k_hi, 1 inside [k_lo, k_hi].
    low = np.clip(log_k - np.log2(1.0 / max_wavelength) + 1, 0, 1)
    high = np.clip(np.log2(1.0 / min_wavelength) + 1 - log_k, 0, 1)
    envelope = np.sin(0.5 * np.pi * low) ** 2 * np.sin(0.5 * np.pi * high) ** 2 * k**-beta
    envelope[0, 0] = 0.0
    # The spectrum of white Gaussian noise is white complex Gaussian noise: draw it directly.
    spectrum = rng.standard_normal(k.shape) + 1j * rng.standard_normal(k.shape)
    field = np.fft.irfft2((spectrum * envelope).astype(np.complex64), s=(n, n))
    std = field.std()
    if std == 0:
        return np.full((n, n), 0.5, np.float32)
    return (1.0 / (1.0 + np.exp(-1.7 * field / std))).astype(np.float32)


def _soft_square_wave(n: int, periods: int, width: float) -> np.ndarray:
    """(n,) +-1 square wave with ``periods`` periods in n texels, box-filtered over ``width`` texels (>= 1).

    Exact: the box average is a difference of the wave's integral (a triangle wave) at the box ends.
    """
    period = n / periods
    width = min(max(width, 1.0), period / 2)
    centres = np.arange(n, dtype=np.float64) + 0.5

    def integral(x: np.ndarray) -> np.ndarray:
        return period / 2 - np.abs(np.mod(x, period) - period / 2)

    return (integral(centres + width / 2) - integral(centres - width / 2)) / width


def _tiling_periods(n: int, texel: float, period: float) -> int:
    """Number of whole periods in the tile closest to the requested period [m] (at least 1)."""
    return max(1, round(n * texel / period))


def checker_texture(n: int, texel: float, square: float, edge: float) -> np.ndarray:
    """Checkerboard of squares of side ~``square`` m, edges box-filtered over ``edge`` m (>= a texel)."""
    wave = _soft_square_wave(n, _tiling_periods(n, texel, 2 * square), edge / texel)
    return (0.5 + 0.5 * np.outer(wave, wave)).astype(np.float32)


def stripes_texture(n: int, texel: float, period: float, edge: float) -> np.ndarray:
    """Square-wave stripes (along texel rows) of period ~``period`` m, edges box-filtered over ``edge`` m."""
    wave = _soft_square_wave(n, _tiling_periods(n, texel, period), edge / texel)
    return np.broadcast_to(0.5 + 0.5 * wave[None, :], (n, n)).astype(np.float32)


def blobs_texture(
    n: int,
    texel: float,
    density: float,
    radius_min: float,
    radius_max: float,
    edge: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sparse discs of random radius and brightness on a uniform mid-grey background (tileable).

    Disc edges ramp linearly over ``edge`` m (at least a texel); later discs paint over earlier ones.
    """
    ramp = max(edge / texel, 1.0)
    image = np.full((n, n), 0.5)
    area = (n * texel) ** 2
    count = int(rng.poisson(density * area))
    centres = rng.uniform(0, n, size=(count, 2))
    radii = rng.uniform(radius_min, radius_max, size=count) / texel
    values = np.where(rng.random(count) < 0.5, rng.uniform(0.0, 0.2, count), rng.uniform(0.8, 1.0, count))
    for (cy, cx), r, value in zip(centres, radii, values, strict=True):
        half = int(np.ceil(r + ramp / 2)) + 1
        rows = np.arange(int(cy) - half, int(cy) + half + 1)
        cols = np.arange(int(cx) - half, int(cx) + half + 1)
        dist = np.hypot(rows[:, None] + 0.5 - cy, cols[None, :] + 0.5 - cx)
        alpha = np.clip((r - dist) / ramp + 0.5, 0.0, 1.0)
        block = np.ix_(rows % n, cols % n)
        image[block] = image[block] * (1 - alpha) + value * alpha
    return image.astype(np.float32)


def make_texture(family: str, cfg, rng: np.random.Generator) -> np.ndarray:
    """The (N, N) texture of a family, with parameters from a :class:`~evdepth.sim.config.SimConfig`."""
    n, texel = cfg.texture_size, cfg.texel
    if family == "noise":
        return noise_texture(
            n, texel, cfg.noise_beta, cfg.noise_min_wavelength, cfg.noise_max_wavelength, rng
        )
    if family == "checker":
        return checker_texture(n, texel, cfg.checker_size, cfg.edge_width)
    if family == "stripes":
        return stripes_texture(n, texel, cfg.stripe_period, cfg.edge_width)
    if family == "blobs":
        return blobs_texture(
            n, texel, cfg.blob_density, cfg.blob_radius_min, cfg.blob_radius_max, cfg.edge_width, rng
        )
    raise ValueError(f"unknown texture family {family!r}; expected one of {TEXTURE_FAMILIES}")


class MipTexture:
    """Mip pyramid of a tileable (N, N) texture, N a power of two, for trilinear sampling.

    Level l has N / 2^l texels per side, each the mean of 2 x 2 texels of level l - 1; levels go down to
    4 x 4. All levels sit side by side in one atlas image, each padded by one wrapped texel on every side so
    that bilinear interpolation (OpenCV ``remap``) never reads across levels. OpenCV 5 (5.1 checked)
    interpolates float images with float weights (two lerps along x, one along y, fused multiply-adds), which
    the compiled renderer reproduces; older releases quantise the weights to 1/32 texel.
    """

    def __init__(self, image: np.ndarray) -> None:
        n = int(image.shape[0])
        if image.shape != (n, n) or n < 8 or n & (n - 1):
            raise ValueError(f"texture must be square with a power-of-two side >= 8, got {image.shape}")
        self.size = n
        levels = [np.asarray(image, dtype=np.float64)]
        while levels[-1].shape[0] > 4:
            a = levels[-1]
            levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
        self.n_levels = len(levels)
        # One wrapped texel on every side, so coordinates in [-0.5, size - 0.5) never need a modulo.
        padded = [np.pad(level, 1, mode="wrap") for level in levels]
        self.atlas = np.zeros((n + 2, sum(p.shape[1] for p in padded)), np.float32)
        offsets = np.cumsum([0] + [p.shape[1] for p in padded[:-1]])
        for p, x0 in zip(padded, offsets, strict=True):
            self.atlas[: p.shape[0], x0 : x0 + p.shape[1]] = p
        self._offset = (offsets + 1).astype(np.float32)  # atlas column of texel 0 of each level
        self._inv_size = np.float32(1.0 / n)

    @property
    def level_columns(self) -> np.ndarray:
        """(n_levels,) float32 atlas column of texel 0 of each level (the atlas layout, for compiled code)."""
        return self._offset

    def _bilinear(self, s: np.ndarray, t: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Bilinear sample of per-sample mip ``level`` (int32) at wrapped level-0 coordinates in [0, N)."""
        # Texel centres of level l sit at (i + 0.5) 2^l in level-0 coordinates.
        sl = np.ldexp(s, -level)
        sl += self._offset.take(level) - np.float32(0.5)
        tl = np.ldexp(t, -level)
        tl += np.float32(0.5)
        return cv2.remap(self.atlas, sl, tl, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def sample(self, s: np.ndarray, t: np.ndarray, lod: np.ndarray) -> np.ndarray:
        """Trilinear sample at level-0 texel coordinates (s, t) (float32 (rows, cols) arrays).

        ``lod`` is the continuous mip level, log2 of the footprint in level-0 texels; clamped to the pyramid.
        """
        lod = np.clip(lod, 0, self.n_levels - 1).astype(np.float32, copy=False)
        level_f = np.minimum(np.floor(lod), np.float32(self.n_levels - 2))
        frac = lod - level_f
        level = level_f.astype(np.int32)
        size = np.float32(self.size)
        s = s - np.floor(s * self._inv_size) * size  # wrap into the tile [0, N)
        t = t - np.floor(t * self._inv_size) * size
        fine = self._bilinear(s, t, level)
        coarse = self._bilinear(s, t, level + 1)
        return fine + frac * (coarse - fine)
