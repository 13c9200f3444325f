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


def load_label_raster(path: str | Path, *, min_fraction: float = 1e-4) -> LabelRaster:
    """Read a label image.

    Single-channel files give their values directly.  RGB files are mapped colour -> index in
    order of colour value (the darkest, usually the background, is 0).  Colours covering less
    than ``min_fraction`` of the pixels (anti-aliased edge pixels in exported maps) are merged
    into the nearest frequent colour in RGB.
    """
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
    uniq, inv, counts = np.unique(code.ravel(), return_inverse=True, return_counts=True)
    colours = np.stack([(uniq >> 16) & 255, (uniq >> 8) & 255, uniq & 255], axis=1)
    keep = counts >= min_fraction * code.size
    keep[np.argmax(counts)] = True
    if keep.sum() > 250:
        raise ShapeError(f"{p} has {int(keep.sum())} frequent colours; expected a label map "
                         "with few classes (is this a photograph?)")
    kept = np.flatnonzero(keep)
    # nearest kept colour for every colour (kept ones map to themselves)
    dist = ((colours[:, None, :].astype(np.int64) - colours[None, kept, :]) ** 2).sum(-1)
    remap = np.argmin(dist, axis=1)
    return LabelRaster(remap[inv].reshape(code.shape).astype(np.int32),
                       colours[kept].astype(np.uint8))
