"""Procedural, periodic colour textures for each habitat class (the true reflectance ``J``).

Each class has a :class:`TextureSpec`: a two-colour palette, a characteristic feature size, an
anisotropy (seagrass blades are long and thin) and fine grain.  A tile of ``tile_px x tile_px``
pixels of ``pixel_m`` metres is drawn by filtering white noise in the Fourier domain, so it is
periodic and can be looked up at any world coordinate with wrap-around.  Classes differ in hue,
brightness, contrast and spatial frequency, which is what the unsupervised visual words of the
semantic model can pick up; within-class variation across the site comes from the world's
``tint`` field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["TEXTURES", "TextureSpec", "make_tile"]


@dataclass(frozen=True)
class TextureSpec:
    """Appearance of one class.

    low, high : RGB reflectance in [0, 1] at the two ends of the palette
    feature_m : characteristic blob size in metres
    anisotropy : elongation of features along ``angle_deg`` (1 = isotropic)
    contrast : steepness of the palette mapping (higher = more two-tone)
    grain : amplitude of pixel-scale luminance noise
    ripple_m, ripple_amp : sand ripples (sinusoidal luminance), 0 for none
    """

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    feature_m: float
    anisotropy: float = 1.0
    angle_deg: float = 0.0
    contrast: float = 1.5
    grain: float = 0.04
    ripple_m: float = 0.0
    ripple_amp: float = 0.0
    lattice_m: float = 0.0


TEXTURES: dict[str, TextureSpec] = {
    "sand": TextureSpec((0.70, 0.64, 0.50), (0.90, 0.85, 0.70), 0.03, contrast=1.0, grain=0.05,
                        ripple_m=0.128, ripple_amp=0.06),
    "seagrass": TextureSpec((0.08, 0.25, 0.06), (0.36, 0.58, 0.16), 0.015, anisotropy=8.0,
                            angle_deg=70.0, contrast=2.2, grain=0.03),
    "reef": TextureSpec((0.30, 0.18, 0.12), (0.78, 0.48, 0.26), 0.06, contrast=2.5, grain=0.08),
    "rock": TextureSpec((0.26, 0.26, 0.27), (0.55, 0.53, 0.50), 0.10, contrast=1.4, grain=0.06),
    "anomaly": TextureSpec((0.85, 0.85, 0.92), (0.92, 0.30, 0.62), 0.04, anisotropy=3.0,
                           angle_deg=20.0, contrast=3.0, grain=0.03),
    # further habitats for worlds with many classes (fusion environment #2)
    "algae": TextureSpec((0.33, 0.36, 0.08), (0.62, 0.64, 0.24), 0.02, anisotropy=2.0,
                         angle_deg=-30.0, contrast=1.8, grain=0.04),
    "sponge": TextureSpec((0.72, 0.42, 0.04), (0.96, 0.78, 0.22), 0.05, contrast=2.2,
                          grain=0.05),
    "softcoral": TextureSpec((0.34, 0.14, 0.40), (0.70, 0.46, 0.76), 0.03, anisotropy=4.0,
                             angle_deg=45.0, contrast=2.0, grain=0.03),
    "rubble": TextureSpec((0.58, 0.58, 0.56), (0.96, 0.96, 0.93), 0.04, contrast=2.8,
                          grain=0.10),
    "silt": TextureSpec((0.14, 0.17, 0.21), (0.30, 0.33, 0.37), 0.05, contrast=0.8,
                        grain=0.03),
    "redalgae": TextureSpec((0.45, 0.07, 0.07), (0.82, 0.32, 0.26), 0.02, contrast=2.0,
                            grain=0.04),
    "kelp": TextureSpec((0.14, 0.11, 0.03), (0.36, 0.30, 0.10), 0.02, anisotropy=10.0,
                        angle_deg=10.0, contrast=2.4, grain=0.03),
    "fan": TextureSpec((0.40, 0.08, 0.50), (0.78, 0.38, 0.85), 0.01, contrast=2.0, grain=0.02,
                       lattice_m=0.02),
}


def texture_spec(name: str) -> TextureSpec:
    try:
        return TEXTURES[name]
    except KeyError:
        raise ConfigError(f"unknown texture {name!r}; expected one of {sorted(TEXTURES)}"
                          ) from None


def make_tile(spec: TextureSpec, rng: np.random.Generator, *, tile_px: int = 512,
              pixel_m: float = 0.005) -> np.ndarray:
    """A periodic ``(tile_px, tile_px, 3)`` float32 reflectance tile in [0, 1]."""
    n = tile_px
    f = np.fft.fftfreq(n, d=pixel_m)  # cycles per metre
    fy, fx = np.meshgrid(f, f, indexing="ij")
    th = np.deg2rad(spec.angle_deg)
    # rotate so that features are elongated along angle_deg
    along = fx * np.cos(th) + fy * np.sin(th)
    across = -fx * np.sin(th) + fy * np.cos(th)
    sigma_f = 1.0 / (2 * np.pi * spec.feature_m)
    gain = np.exp(-0.5 * ((along * spec.anisotropy) ** 2 + across**2) / sigma_f**2)
    noise = np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) * gain).real
    noise /= noise.std() + 1e-12
    t = 0.5 + 0.5 * np.tanh(spec.contrast * noise / 2)
    low, high = np.asarray(spec.low), np.asarray(spec.high)
    rgb = low + (high - low) * t[..., None]
    lum = 1 + spec.grain * rng.standard_normal((n, n))
    coords = np.arange(n) * pixel_m
    if spec.ripple_m > 0 and spec.ripple_amp > 0:
        cycles = max(1, round(n * pixel_m / spec.ripple_m))  # keep the tile periodic
        lum = lum + spec.ripple_amp * np.sin(2 * np.pi * cycles * coords / (n * pixel_m))[None, :]
    if spec.lattice_m > 0:
        cycles = max(1, round(n * pixel_m / spec.lattice_m))
        s = np.sin(np.pi * cycles * coords / (n * pixel_m)) ** 2
        lum = lum * (0.55 + 0.45 * np.maximum(s[None, :], s[:, None]))
    rgb *= lum[..., None]
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)
