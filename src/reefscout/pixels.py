"""Pixel arrays in the project's conventions, with no file I/O: images as float32 in [0, 1]
and range maps as ``(range_m float32 (H, W), valid bool (H, W))`` in metres.

The lowest layer of image handling: :mod:`reefscout.frame` builds frames from these and
:mod:`reefscout.io` reads and writes files with them.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ._validate import as_array, check_ndim, check_numeric
from .errors import DTypeError, ShapeError, UnsupportedFormatError, ValueRangeError

__all__ = ["range_validity", "resample_range", "to_float_image"]


def to_float_image(image: Any, *, rgb: bool = True, name: str = "image") -> np.ndarray:
    """Convert an image array to float32 in [0, 1].

    Accepts ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)`` arrays of uint8 (/255),
    uint16 (/65535) or float (must already lie in [0, 1], finite).  With ``rgb=True`` grey is
    replicated to 3 channels and alpha dropped; the result is always a new array.
    """
    arr = as_array(image, name)
    if arr.ndim == 3 and arr.shape[2] in (1, 3, 4):
        if arr.shape[2] == 1:
            arr = arr[..., 0]
        elif arr.shape[2] == 4:
            arr = arr[..., :3]
    elif arr.ndim != 2:
        raise ShapeError(f"{name} has shape {arr.shape}; expected (H, W) grey or (H, W, 3) "
                         "RGB (an alpha channel is allowed and dropped)")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ShapeError(f"{name} has shape {arr.shape}; expected a non-empty image")
    if arr.dtype == np.uint8:
        out = arr.astype(np.float32) / np.float32(255)
    elif arr.dtype == np.uint16:
        out = arr.astype(np.float32) / np.float32(65535)
    elif arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise ValueRangeError(f"{name} contains NaN or inf; expected finite intensities")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < -1e-6 or hi > 1 + 1e-6:
            raise ValueRangeError(f"{name} has float values in [{lo:.4g}, {hi:.4g}]; expected "
                                  "[0, 1] (scale it, or pass an integer image)")
        out = np.clip(arr, 0, 1).astype(np.float32)
    else:
        raise DTypeError(f"{name} has dtype {arr.dtype}; expected uint8, uint16 or float in "
                         "[0, 1]")
    if rgb and out.ndim == 2:
        out = np.repeat(out[..., None], 3, axis=2)
    return out


def range_validity(range_m: Any, name: str = "range_m") -> tuple[np.ndarray, np.ndarray]:
    """Split a range map into ``(range_m float32 (H, W), valid bool (H, W))``.

    NaN, +-inf, zero and negative ranges are *invalid*: their mask entry is False and their
    value is set to 0 so that no NaN propagates through arithmetic.  The caller's array is not
    modified.
    """
    r = as_array(range_m, name)
    check_numeric(r, name)
    check_ndim(r, name, (2,), "a 2-D (H, W) range map in metres")
    with np.errstate(over="ignore"):  # ranges beyond float32 (> 3e38 m) become inf: invalid
        r = r.astype(np.float32, copy=True)
    valid = np.isfinite(r) & (r > 0)
    r[~valid] = 0.0
    return r, valid


def resample_range(range_m: np.ndarray, valid: np.ndarray, shape: tuple[int, int],
                   method: str = "nearest") -> tuple[np.ndarray, np.ndarray]:
    """Resample a range map and its mask to ``shape`` (H, W).

    Only ``"nearest"`` is offered: interpolating range across an object edge invents surfaces
    that do not exist.  Invalid pixels stay invalid.
    """
    if method != "nearest":
        raise UnsupportedFormatError(f"resample method {method!r}; expected 'nearest'")
    h, w = int(shape[0]), int(shape[1])
    if h <= 0 or w <= 0:
        raise ShapeError(f"target shape {shape}; expected positive (H, W)")
    r = cv2.resize(range_m.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
    v = cv2.resize(valid.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    r[~v] = 0.0
    return r, v
