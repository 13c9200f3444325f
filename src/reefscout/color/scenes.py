"""Test scenes with known truth for colour correction: any image as the true colour ``J``, a
range map of an oblique view over a flat floor, gray patches near and far, and the formation
model of a :class:`~reefscout.water.WaterType` with noise and quantisation."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ConfigError
from ..io.images import to_float_image
from ..water import WaterType, water_type

__all__ = ["Scene", "make_scene", "oblique_range"]


@dataclass(frozen=True, eq=False)
class Scene:
    """image (H, W, 3) measured; J truth; range_m (H, W); patches: list of (H, W) bool masks
    of gray patches; patch_range_m their mean range; water the truth parameters."""

    image: np.ndarray
    J: np.ndarray
    range_m: np.ndarray
    patches: list[np.ndarray]
    patch_range_m: np.ndarray
    water: WaterType


def oblique_range(shape: tuple[int, int], near_m: float = 1.0, far_m: float = 8.0,
                  power: float = 1.4) -> np.ndarray:
    """``(H, W)`` float32 range growing from ``near_m`` (bottom row) to ``far_m`` (top row),
    faster towards the top as for a camera looking obliquely at a floor, with a slight
    left-right tilt."""
    if not 0 < near_m < far_m:
        raise ConfigError(f"near_m={near_m}, far_m={far_m}; expected 0 < near < far")
    h, w = shape
    t = ((h - 1 - np.arange(h)) / max(1, h - 1)) ** power
    col = 1 + 0.05 * (np.arange(w) / max(1, w - 1) - 0.5)
    z = near_m + (far_m - near_m) * t[:, None] * col[None, :]
    return np.clip(z, near_m, None).astype(np.float32)


def make_scene(J: np.ndarray, water: WaterType | str = "hard", rng: np.random.Generator | None
               = None, *, shape: tuple[int, int] | None = None, near_m: float = 1.0,
               far_m: float = 8.0, gray_levels: tuple[float, ...] = (0.3, 0.5, 0.7),
               read_sigma: float = 0.003, bits: int = 8) -> Scene:
    """Build a scene: resize ``J`` to ``shape``, paint gray patches (one row near the bottom,
    one near the top, each at ``gray_levels``), form ``I = J A + B`` (Eq. 4.1.1), add read
    noise and quantise."""
    rng = rng if rng is not None else np.random.default_rng(0)
    J = to_float_image(J, rgb=True)
    if shape is not None:
        J = cv2.resize(J, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    J = J.copy()
    h, w = J.shape[:2]
    z = oblique_range((h, w), near_m, far_m)
    size = max(4, h // 14)
    patches, pr = [], []
    n = len(gray_levels)
    for row in (h - 2 * size, int(0.04 * h)):  # near (bottom) and far (top) rows
        for i, g in enumerate(gray_levels):
            c0 = int((i + 0.5) * w / n - size / 2)
            m = np.zeros((h, w), bool)
            m[row:row + size, c0:c0 + size] = True
            J[m] = g
            patches.append(m)
            pr.append(float(z[m].mean()))
    wt = water_type(water)
    I = wt.form_image(J.astype(np.float64), z.astype(np.float64))
    I = I + read_sigma * rng.standard_normal(I.shape)
    I = np.clip(I, 0, 1)
    if bits:
        q = 2**bits - 1
        I = np.round(I * q) / q
    return Scene(I.astype(np.float32), J.astype(np.float32), z, patches, np.array(pr), wt)
