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

__all__ = ["range_validity", "range_warnings", "resample_range", "to_float_image"]


def to_float_image(image: Any, *, rgb: bool = True, name: str = "image",
                   copy: bool = True) -> np.ndarray:
    """Convert an image array to float32 in [0, 1].

    Accepts ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)`` arrays of uint8 (/255),
    uint16 (/65535) or float (must already lie in [0, 1], finite).  With ``rgb=True`` grey is
    replicated to 3 channels and alpha dropped; the result is a new array, except with
    ``copy=False`` for a float32 input that needs no change (for callers that only read it).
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
        out = arr.astype(np.float32)
        out /= np.float32(255)
    elif arr.dtype == np.uint16:
        out = arr.astype(np.float32)
        out /= np.float32(65535)
    elif arr.dtype.kind == "f":
        lo, hi = float(arr.min()), float(arr.max())  # NaN propagates to both
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise ValueRangeError(f"{name} contains NaN or inf; expected finite intensities")
        if lo < -1e-6 or hi > 1 + 1e-6:
            raise ValueRangeError(f"{name} has float values in [{lo:.4g}, {hi:.4g}]; expected "
                                  "[0, 1] (scale it, or pass an integer image)")
        if not copy and arr.dtype == np.float32 and lo >= 0 and hi <= 1 \
                and arr.flags.c_contiguous:
            return arr if (arr.ndim == 3 or not rgb) else np.repeat(arr[..., None], 3, axis=2)
        out = arr.astype(np.float32)  # a new array, clipped in place
        if lo < 0 or hi > 1:
            np.clip(out, 0, 1, out=out)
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


#: beyond this a range map is implausible for imaging through water (light is gone by ~30 m)
MAX_PLAUSIBLE_RANGE_M = 100.0


def range_warnings(range_m: np.ndarray, valid: np.ndarray, name: str = "range map") -> list[str]:
    """Plausibility warnings for a range map in metres (``range_validity``'s output): ranges
    beyond :data:`MAX_PLAUSIBLE_RANGE_M` (millimetres given as metres?), all below 5 cm
    (kilometres? a normalised depth?), or fewer than 10 % valid pixels."""
    out = []
    if not valid.any():
        return [f"{name} has no valid pixel"]
    r = range_m[valid]
    hi = float(r.max())
    if hi > MAX_PLAUSIBLE_RANGE_M:  # the median only for the message (DeepSeeColor.fit's path)
        out.append(f"{name} reaches {hi:.4g} m (median {float(np.median(r)):.4g} m), beyond the "
                   f"{MAX_PLAUSIBLE_RANGE_M:g} m light travels through water: millimetres "
                   "read as metres? (16-bit PNGs are read as mm; other formats as m)")
    elif hi < 0.05:
        out.append(f"{name} is below 5 cm everywhere (max {hi:.3g} m): a normalised or "
                   "inverse depth rather than metres?")
    frac = float(valid.mean())
    if frac < 0.1:
        out.append(f"{name} is valid on {frac:.1%} of its pixels only")
    return out
