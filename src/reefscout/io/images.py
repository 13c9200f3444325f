"""Reading and writing images with validation.

Supported: PNG, JPEG, TIFF (8- or 16-bit integer, or float32 in [0, 1]), RGB, RGBA (alpha is
dropped) or grey; camera raw files (DNG, CR2, NEF, ARW, ...) through the optional ``rawpy``
extra (``pip install reefscout[raw]``), developed linearly without auto-brightening.
Everything is returned as float32 in [0, 1], ``(H, W, 3)`` (or ``(H, W)`` grey with
``rgb=False``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import (
    CorruptFileError,
    InputError,
    UnsupportedFormatError,
    ValueRangeError,
)
from ..pixels import to_float_image
from .files import check_file

__all__ = ["IMAGE_SUFFIXES", "RAW_SUFFIXES", "image_files", "load_image", "save_image",
           "to_float_image"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")
RAW_SUFFIXES = (".dng", ".cr2", ".cr3", ".nef", ".arw", ".raf", ".orf", ".rw2", ".pef", ".srw")


def image_files(paths: list[Path], what: str = "images") -> list[Path]:
    """The image files among ``paths``: each file as given, each folder's files with an
    :data:`IMAGE_SUFFIXES` suffix in name order; a path that does not exist, or none at all,
    raises :class:`~reefscout.errors.InputError` naming ``what`` was looked for."""
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(f"{p} does not exist")
    if not files:
        raise InputError(f"no {what} given (PNG/JPEG/TIFF files or folders of them)")
    return files


def load_image(path: str | Path, *, rgb: bool = True) -> np.ndarray:
    """Load an image file as float32 in [0, 1]; see the module docstring for formats."""
    p = check_file(path, "image")
    suffix = p.suffix.lower()
    if suffix in (".tif", ".tiff"):
        arr = _read_tiff(p)
    elif suffix in (".png", ".jpg", ".jpeg"):
        arr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise CorruptFileError(f"{p} could not be decoded as {suffix[1:].upper()}; the file "
                                   "is corrupt or not an image")
        arr = _bgr_to_rgb(arr)
    elif suffix in RAW_SUFFIXES:
        arr = _read_raw(p)
    else:
        raise UnsupportedFormatError(f"{p}: unsupported image format {suffix!r}; expected one "
                                     f"of {IMAGE_SUFFIXES + RAW_SUFFIXES}")
    return to_float_image(arr, rgb=rgb, name=str(p))


def save_image(path: str | Path, image: Any, *, bits: int = 8) -> Path:
    """Write a float [0, 1] (or uint8/uint16) image as PNG/JPEG (8 bit) or PNG/TIFF (16 bit)."""
    p = Path(path)
    img = to_float_image(image, rgb=False)
    if bits not in (8, 16):
        raise ValueRangeError(f"bits={bits}; expected 8 or 16")
    suffix = p.suffix.lower()
    if bits == 16 and suffix in (".jpg", ".jpeg"):
        raise UnsupportedFormatError("JPEG cannot hold 16-bit images; use .png or .tif")
    if suffix not in IMAGE_SUFFIXES:
        raise UnsupportedFormatError(f"{p}: cannot write {suffix!r}; expected {IMAGE_SUFFIXES}")
    dtype, scale = (np.uint8, 255) if bits == 8 else (np.uint16, 65535)
    q = np.round(img * scale).astype(dtype)
    p.parent.mkdir(parents=True, exist_ok=True)
    if suffix in (".tif", ".tiff"):
        import tifffile

        tifffile.imwrite(p, q)
    else:
        if not cv2.imwrite(str(p), _bgr_to_rgb(q)):
            raise CorruptFileError(f"could not write {p}")
    return p


def _bgr_to_rgb(arr: np.ndarray) -> np.ndarray:
    if arr.ndim == 3 and arr.shape[2] == 3:
        return arr[..., ::-1].copy()
    if arr.ndim == 3 and arr.shape[2] == 4:
        return arr[..., [2, 1, 0, 3]].copy()
    return arr


def _read_tiff(p: Path) -> np.ndarray:
    """TIFF via tifffile; compressions it lacks a codec for (e.g. LZW without imagecodecs) fall
    back to OpenCV's libtiff."""
    import tifffile

    try:
        arr = np.asarray(tifffile.imread(p))
    except Exception as exc:  # tifffile raises many types on bad input
        cv = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if cv is None:
            raise CorruptFileError(f"{p} could not be read as TIFF ({type(exc).__name__}: "
                                   f"{exc})") from None
        return _bgr_to_rgb(cv)
    if arr.size == 0:
        raise CorruptFileError(f"{p} holds no image data; the TIFF is corrupt or empty")
    if arr.ndim == 3 and arr.shape[0] in (3, 4) and arr.shape[2] not in (3, 4):
        arr = np.moveaxis(arr, 0, -1)  # planar configuration
    return arr


def _read_raw(p: Path) -> np.ndarray:
    try:
        import rawpy
    except ImportError:
        raise UnsupportedFormatError(f"{p} is a camera raw file; install the optional extra "
                                     "`pip install reefscout[raw]` (rawpy) to read it") from None
    try:
        with rawpy.imread(str(p)) as raw:
            return raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
                                   use_camera_wb=True)
    except Exception as exc:
        raise CorruptFileError(f"{p} could not be decoded as a raw camera file ({exc})"
                               ) from None
