"""What a real camera does to an image that our renderer does not: blur, sensor noise, a
different exposure curve, JPEG compression, and a background other than the station's.

Each effect is drawn per image with its own probability, so a training set holds clean renders
and degraded ones side by side. The labels stay exact: nothing here moves a pixel of an item
(blur softens its edge by a pixel or two, well inside a polygon's tolerance).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import imageio.v3 as iio
import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class SensorEffects:
    p_blur: float = 0.3
    blur_sigma_px: tuple[float, float] = (0.5, 1.6)
    p_motion_blur: float = 0.15  # a belt or a moving base smears along one direction
    motion_blur_px: tuple[int, int] = (3, 9)
    p_noise: float = 0.5
    noise_sigma: tuple[float, float] = (2.0, 10.0)  # read noise, in 8-bit levels
    p_gamma: float = 0.5
    gamma: tuple[float, float] = (0.7, 1.4)
    p_jpeg: float = 0.4  # photos users bring are JPEGs
    jpeg_quality: tuple[int, int] = (35, 95)
    p_background: float = 0.25  # the station's floor and belt swapped for a random pattern


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smooth colour fields, stripes or speckle: no station's surfaces, nothing item-like."""
    kind = rng.integers(3)
    if kind == 0:  # low-frequency colour field, like a floor or a wall in soft light
        coarse = rng.uniform(0, 255, (h // 32 + 2, w // 32 + 2, 3))
        img = ndimage.zoom(coarse, (h / coarse.shape[0], w / coarse.shape[1], 1), order=3)
    elif kind == 1:  # stripes or planks at a random angle and pitch
        yy, xx = np.mgrid[0:h, 0:w]
        a, pitch = rng.uniform(0, np.pi), rng.uniform(8, 80)
        phase = np.sin((xx * np.cos(a) + yy * np.sin(a)) * 2 * np.pi / pitch)
        c0, c1 = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
        img = c0 + (phase[..., None] > 0) * (c1 - c0)
    else:  # speckle, like gravel, carpet or asphalt
        base = rng.uniform(40, 220, 3)
        grain = ndimage.gaussian_filter(rng.normal(0, 1, (h, w)), rng.uniform(0.6, 3.0))
        img = base + 40 * (grain / (grain.std() + 1e-9))[..., None]
    return np.clip(img[:h, :w], 0, 255)


def apply(rgb: np.ndarray, seg: np.ndarray, rng: np.random.Generator, fx=SensorEffects()):
    """`rgb` (H, W, 3) uint8, `seg` (H, W) item ids with -1 for everything else. A new image."""
    img = rgb.astype(np.float32)
    h, w = seg.shape
    if rng.random() < fx.p_background:
        bg = seg < 0
        img[bg] = _background(rng, h, w)[bg]
    if rng.random() < fx.p_blur:
        s = rng.uniform(*fx.blur_sigma_px)
        img = ndimage.gaussian_filter(img, (s, s, 0))
    if rng.random() < fx.p_motion_blur:
        n = int(rng.integers(fx.motion_blur_px[0], fx.motion_blur_px[1] + 1))
        k = np.zeros((n, n), np.float32)
        k[n // 2] = 1.0 / n
        k = ndimage.rotate(k, rng.uniform(0, 180), reshape=False, order=1)
        k /= k.sum()
        img = np.stack([ndimage.convolve(img[..., c], k, mode="nearest") for c in range(3)], -1)
    if rng.random() < fx.p_gamma:
        img = 255.0 * (np.clip(img, 0, 255) / 255.0) ** rng.uniform(*fx.gamma)
    if rng.random() < fx.p_noise:
        img = img + rng.normal(0, rng.uniform(*fx.noise_sigma), img.shape)
    out = np.clip(img, 0, 255).round().astype(np.uint8)
    if rng.random() < fx.p_jpeg:
        q = int(rng.integers(fx.jpeg_quality[0], fx.jpeg_quality[1] + 1))
        buf = io.BytesIO()
        iio.imwrite(buf, out, extension=".jpg", quality=q)
        out = iio.imread(buf.getvalue(), extension=".jpg")
    return out
