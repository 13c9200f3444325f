"""Label rasters (e.g. TagLab exports): colour- or index-coded class maps as integer arrays."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import CorruptFileError, ShapeError
from .files import check_file

__all__ = ["LabelRaster", "load_label_raster", "taglab_class_names"]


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
    flat = code.ravel()
    uniq, inv, counts = (_count_colours(flat) if flat.size >= 1 << 20 else
                         np.unique(flat, return_inverse=True, return_counts=True))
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


def _count_colours(code: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(code, return_inverse=True, return_counts=True)`` for 24-bit colour codes,
    by counting into a table of all 2**24 colours instead of sorting: the same three arrays,
    0.2 s instead of 2.3 s for a 10 MP map, but ~270 MB of tables whatever the size, so
    :func:`load_label_raster` counts only from 1 MP up."""
    counts = np.bincount(code, minlength=1 << 24)
    uniq = np.flatnonzero(counts)
    lut = np.zeros(1 << 24, dtype=np.intp)
    lut[uniq] = np.arange(len(uniq))
    return uniq.astype(code.dtype), lut[code], counts[uniq]


def taglab_class_names(project: str | Path, raster: LabelRaster, *,
                       background: str = "background", tol: float = 24.0) -> list[str]:
    """Names of a colour-coded label raster's classes from its TagLab project (``.json``):
    each index's colour is matched to the nearest class colour the project defines (its
    ``labels`` and its annotations' ``class color``), within ``tol`` in RGB; colours that
    match none (the background TagLab exports as black) are named ``background``."""
    import json

    p = check_file(project, "TagLab project")
    try:
        doc = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptFileError(f"{p} is not a TagLab project (JSON): {exc}") from None
    if not isinstance(doc, dict) or "labels" not in doc:
        raise CorruptFileError(f"{p} has no 'labels'; expected a TagLab project file")
    if raster.colours is None:
        raise ShapeError("the label raster holds class indices, not colours; TagLab names "
                         "are matched by colour")
    table: dict[tuple, str] = {}
    for name, lab in (doc.get("labels") or {}).items():
        if isinstance(lab, dict) and isinstance(lab.get("fill"), list):
            table.setdefault(tuple(int(v) for v in lab["fill"][:3]), str(lab.get("name", name)))
    for im in doc.get("images") or []:
        ann = im.get("annotations") or [] if isinstance(im, dict) else []
        if isinstance(ann, dict):  # newer projects: {"regions": [...], "points": [...]}
            ann = [a for v in ann.values() if isinstance(v, list) for a in v]
        for a in ann:
            if isinstance(a, dict) and isinstance(a.get("class color"), list) \
                    and a.get("class name"):
                table[tuple(int(v) for v in a["class color"][:3])] = str(a["class name"])
    if not table:
        raise CorruptFileError(f"{p} defines no class colours")
    ref = np.array(list(table), float)
    names = list(table.values())
    out = []
    for c in raster.colours.astype(float):
        d = np.linalg.norm(ref - c, axis=1)
        out.append(names[int(np.argmin(d))] if d.min() <= tol else background)
    return out
