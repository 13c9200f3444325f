"""Label rasters (e.g. TagLab exports): colour- or index-coded class maps as integer arrays."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import CorruptFileError, ShapeError
from .files import check_file

__all__ = ["LabelRaster", "load_label_raster"]


@dataclass(frozen=True, eq=False)
class LabelRaster:
    """``labels``: (H, W) int32 class index, row 0 at the top of the image file;
    ``colours``: (K, 3) uint8 RGB of each index for colour-coded files (index 0 is black,
    the background, when present), else None."""

    labels: np.ndarray
    colours: np.ndarray | None

    @property
    def n_classes(self) -> int:
        return int(self.labels.max()) + 1


def load_label_raster(path: str | Path) -> LabelRaster:
    """Read a label image: single-channel files give their values directly; RGB files are
    mapped colour -> index in order of first appearance by colour value (black first)."""
    p = check_file(path, "label raster")
    arr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise CorruptFileError(f"{p} could not be decoded as an image")
    if arr.ndim == 2:
        return LabelRaster(arr.astype(np.int32), None)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ShapeError(f"{p} has shape {arr.shape}; expected a grey or RGB label image")
    rgb = arr[..., 2::-1] if arr.shape[2] == 3 else arr[..., [2, 1, 0]]
    if rgb.dtype != np.uint8:
        raise ShapeError(f"{p} is a {rgb.dtype} colour image; expected 8-bit colour labels")
    code = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) \
        | rgb[..., 2].astype(np.int32)
    uniq, inv = np.unique(code, return_inverse=True)
    if len(uniq) > 1000:
        raise ShapeError(f"{p} has {len(uniq)} distinct colours; expected a label map with few "
                         "classes (is this a photograph?)")
    colours = np.stack([(uniq >> 16) & 255, (uniq >> 8) & 255, uniq & 255], axis=1)
    return LabelRaster(inv.reshape(code.shape).astype(np.int32), colours.astype(np.uint8))
