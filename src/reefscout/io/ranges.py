"""Range maps: per-pixel distance from the camera in metres, with an explicit validity mask.

Formats: ``.npy`` (float, metres), ``.tif``/``.tiff`` (float32 metres; integer TIFFs are read as
millimetres), ``.png`` (16-bit, millimetres; 8-bit PNGs are refused as ambiguous).  NaN, inf,
zero and negative values become invalid (mask False, value 0), never NaN in the output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import CorruptFileError, DTypeError, ShapeError, UnsupportedFormatError
from ..pixels import range_validity, resample_range
from .files import check_file

__all__ = ["RANGE_SUFFIXES", "load_range", "resample_range", "save_range"]

RANGE_SUFFIXES = (".npy", ".tif", ".tiff", ".png")


def load_range(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Load a range map: ``(range_m float32 (H, W), valid bool (H, W))``."""
    p = check_file(path, "range map")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as exc:
            raise CorruptFileError(f"{p} could not be read as .npy ({exc})") from None
        if arr.dtype.kind not in "fiu":
            raise DTypeError(f"{p} holds dtype {arr.dtype}; expected float metres")
        scale = 1.0
    elif suffix in (".tif", ".tiff"):
        from .images import _read_tiff

        arr = _read_tiff(p)
        scale = 1.0 if arr.dtype.kind == "f" else 1e-3
    elif suffix == ".png":
        arr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise CorruptFileError(f"{p} could not be decoded as PNG")
        if arr.dtype != np.uint16:
            raise DTypeError(f"{p} is a {arr.dtype} PNG; expected a 16-bit PNG of range in "
                             "millimetres (8 bits cannot hold a range map)")
        scale = 1e-3
    else:
        raise UnsupportedFormatError(f"{p}: unsupported range-map format {suffix!r}; expected "
                                     f"one of {RANGE_SUFFIXES}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise ShapeError(f"{p} holds an array of shape {arr.shape}; expected a single-channel "
                         "(H, W) range map")
    if arr.size == 0:
        raise ShapeError(f"{p} holds an empty range map")
    r = arr.astype(np.float32) * np.float32(scale) if scale != 1.0 else arr
    return range_validity(r, str(p))




def save_range(path: str | Path, range_m: Any, valid: Any | None = None) -> Path:
    """Write a range map (invalid pixels as 0): ``.npy``/``.tif`` float32 m, ``.png`` uint16 mm."""
    r, v = range_validity(range_m)
    if valid is not None:
        v &= np.asarray(valid, dtype=bool)
        r[~v] = 0.0
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        np.save(p, r)
    elif suffix in (".tif", ".tiff"):
        import tifffile

        tifffile.imwrite(p, r)
    elif suffix == ".png":
        mm = np.round(r * 1000.0)
        if mm.max(initial=0) > 65535:
            raise ShapeError(f"range up to {r.max():.1f} m does not fit a 16-bit PNG in mm "
                             "(max 65.5 m); use .tif or .npy")
        cv2.imwrite(str(p), mm.astype(np.uint16))
    else:
        raise UnsupportedFormatError(f"{p}: cannot write range maps as {suffix!r}; expected "
                                     f"{RANGE_SUFFIXES}")
    return p
