"""Colour-correction quality measures."""

from __future__ import annotations

import numpy as np

from .._validate import as_array
from ..errors import ShapeError

__all__ = ["gray_angular_error_deg", "mae", "patch_angular_errors", "psnr", "rgb_angle_deg"]


def gray_angular_error_deg(rgb: np.ndarray) -> np.ndarray:
    """Angle between colours and the gray axis, Eq. (4.3.1): ``acos(sum_c J_c / sqrt(3 sum_c
    J_c^2))`` in degrees.  ``rgb``: (..., 3) -> (...); black gives 0."""
    x = as_array(rgb, "rgb").astype(np.float64)
    if x.shape[-1] != 3:
        raise ShapeError(f"rgb has shape {x.shape}; expected (..., 3)")
    num = x.sum(-1)
    den = np.sqrt(3 * (x**2).sum(-1))
    cos = np.where(den > 0, num / np.where(den > 0, den, 1), 1.0)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def patch_angular_errors(image: np.ndarray, patches: list[np.ndarray]) -> np.ndarray:
    """Eq. (4.3.1) on the mean colour of each gray patch (as Sea-thru / Table 4.1 do)."""
    img = as_array(image, "image")
    out = []
    for m in patches:
        if m.shape != img.shape[:2]:
            raise ShapeError(f"patch mask {m.shape} does not match the image {img.shape[:2]}")
        out.append(float(gray_angular_error_deg(img[m].mean(0))))
    return np.array(out)


def rgb_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between the colours of ``a`` and ``b`` (``(..., 3)`` each, pixel by
    pixel): the per-pixel colour error against a true image; 0 where either is black."""
    x = as_array(a, "a").astype(np.float64)
    y = as_array(b, "b").astype(np.float64)
    if x.shape != y.shape or x.shape[-1:] != (3,):
        raise ShapeError(f"colours of shapes {x.shape} and {y.shape}; expected equal (..., 3)")
    na, nb = np.linalg.norm(x, axis=-1), np.linalg.norm(y, axis=-1)
    ok = (na > 1e-6) & (nb > 1e-6)
    c = np.where(ok, (x * y).sum(-1) / np.where(ok, na * nb, 1.0), 1.0)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def mae(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean absolute error over (masked) pixels and channels."""
    d = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))
    return float(d[mask].mean() if mask is not None else d.mean())


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio in dB for images in [0, 1]."""
    d = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2
    m = float(d[mask].mean() if mask is not None else d.mean())
    return float("inf") if m == 0 else float(10 * np.log10(1.0 / m))
