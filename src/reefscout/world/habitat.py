"""Habitat classes and their layout as layered, thresholded Gaussian random fields.

Classes are painted bottom to top: the first class is the background (it fills whatever the
others leave), and each later class ``k`` claims, among the cells still free, those where its own
Gaussian random field (correlation length ``length_m``, :mod:`.fields`) is largest, exactly
``round(proportion_k * N)`` of them.  Area fractions therefore match the configuration to within
one raster cell, and the topmost class is a plain thresholded Gaussian field (whose indicator
correlation has a closed form, :func:`.fields.indicator_correlation`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from .._validate import positive_float, probability
from ..errors import ConfigError
from .fields import gaussian_random_field

__all__ = ["HabitatClass", "layer_habitats"]


@dataclass(frozen=True)
class HabitatClass:
    """One habitat (semantic) class of a synthetic reef.

    name : str
    proportion : area fraction in [0, 1]; the first class of a world takes the remainder and its
        value is ignored
    length_m : correlation length of its patch field in metres (patch size ~ 2-3 x this)
    relief_m : mean height above the surrounding sea floor (reef heads stand up, sand is 0)
    target_concentration : probability that a cell wholly of this class holds a target of
        interest, the ``theta_k`` of Sec. 2.3.4 / 6.4.2
    texture : name of its appearance preset in :mod:`.textures`
    """

    name: str
    proportion: float
    length_m: float
    relief_m: float = 0.0
    target_concentration: float = 0.0
    texture: str = ""

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ConfigError(f"HabitatClass.name={self.name!r}; expected a non-empty string")
        object.__setattr__(self, "proportion", probability(self.proportion,
                                                           f"{self.name}.proportion"))
        object.__setattr__(self, "length_m", positive_float(self.length_m, f"{self.name}.length_m"))
        object.__setattr__(self, "relief_m", float(self.relief_m))
        object.__setattr__(self, "target_concentration",
                           probability(self.target_concentration,
                                       f"{self.name}.target_concentration"))
        if not self.texture:
            object.__setattr__(self, "texture", self.name)


def validate_classes(classes: Sequence[HabitatClass]) -> tuple[HabitatClass, ...]:
    classes = tuple(classes)
    if not classes:
        raise ConfigError("a world needs at least one habitat class")
    if len(classes) > 250:
        raise ConfigError(f"{len(classes)} habitat classes; expected at most 250")
    names = [c.name for c in classes]
    if len(set(names)) != len(names):
        raise ConfigError(f"habitat class names {names} repeat; expected unique names")
    upper = sum(c.proportion for c in classes[1:])
    if upper > 1 + 1e-9:
        raise ConfigError(f"proportions of the non-background classes sum to {upper:.3f}; "
                          "expected at most 1 (the first class fills the rest)")
    return classes


def layer_habitats(classes: Sequence[HabitatClass], shape: tuple[int, int], spacing_m: float,
                   rng: np.random.Generator, *, field_spacing_m: float | None = None
                   ) -> np.ndarray:
    """Label raster ``(rows, cols)`` uint8 of class indices for a raster of ``spacing_m`` cells.

    Each class's field is drawn on a grid of ``field_spacing_m`` (default: a quarter of the
    smallest correlation length, at least ``spacing_m``) and interpolated bilinearly, so
    boundaries are smooth at any raster resolution.
    """
    classes = validate_classes(classes)
    rows, cols = shape
    n = rows * cols
    if field_spacing_m is None:
        field_spacing_m = max(spacing_m, min(c.length_m for c in classes) / 4)
    labels = np.zeros(shape, dtype=np.uint8)
    free = np.ones(n, dtype=bool)
    gens = rng.spawn(len(classes))
    for k in range(len(classes) - 1, 0, -1):
        count = round(classes[k].proportion * n)
        if count == 0:
            continue
        g = smooth_field(shape, spacing_m, classes[k].length_m, gens[k], field_spacing_m)
        g = g.reshape(-1)
        idx = np.flatnonzero(free)
        count = min(count, idx.size)
        chosen = idx[np.argpartition(-g[idx], count - 1)[:count]]
        labels.reshape(-1)[chosen] = k
        free[chosen] = False
    return labels


def smooth_field(shape: tuple[int, int], spacing_m: float, length_m: float,
                 rng: np.random.Generator, field_spacing_m: float) -> np.ndarray:
    """A unit-variance Gaussian field on the ``shape`` raster, drawn on a coarser grid of
    ``field_spacing_m`` and bilinearly interpolated (float32)."""
    rows, cols = shape
    ratio = spacing_m / field_spacing_m
    if ratio >= 1:
        return gaussian_random_field(shape, spacing_m, length_m, rng).astype(np.float32)
    crows = max(2, int(np.ceil(rows * ratio)) + 1)
    ccols = max(2, int(np.ceil(cols * ratio)) + 1)
    coarse = gaussian_random_field((crows, ccols), field_spacing_m, length_m, rng)
    # fine cell centre (i + 0.5) * spacing -> coarse index (i + 0.5) * ratio - 0.5
    yy = ((np.arange(rows) + 0.5) * ratio - 0.5).astype(np.float32)
    xx = ((np.arange(cols) + 0.5) * ratio - 0.5).astype(np.float32)
    mx, my = np.meshgrid(xx, yy)
    return cv2.remap(coarse.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def class_fractions(fine_labels: np.ndarray, factor: int, n_classes: int) -> np.ndarray:
    """Per-cell area fraction of each class: ``(rows, cols, n_classes)`` float32 from a fine
    raster whose cells are ``factor x factor`` sub-cells of each cell."""
    fr, fc = fine_labels.shape
    rows, cols = fr // factor, fc // factor
    blocks = fine_labels[: rows * factor, : cols * factor].reshape(rows, factor, cols, factor)
    out = np.empty((rows, cols, n_classes), dtype=np.float32)
    for k in range(n_classes):
        out[..., k] = (blocks == k).mean(axis=(1, 3))
    return out
