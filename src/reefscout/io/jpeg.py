"""JPEG encoding to a byte budget: an image query over the acoustic link is ~50 kB (App. B.2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .._validate import positive_int
from ..errors import ConfigError, CorruptFileError
from .images import to_float_image

__all__ = ["EncodedJpeg", "decode_jpeg", "encode_jpeg"]


@dataclass(frozen=True)
class EncodedJpeg:
    """An encoded image: ``data`` bytes at JPEG ``quality`` after resizing by ``scale``."""

    data: bytes
    quality: int
    scale: float
    shape: tuple[int, int]

    @property
    def n_bytes(self) -> int:
        return len(self.data)

    @property
    def n_bits(self) -> int:
        return 8 * len(self.data)


def encode_jpeg(image: Any, max_bytes: int = 50_000, *, min_quality: int = 10,
                max_quality: int = 95, min_scale: float = 0.05) -> EncodedJpeg:
    """Encode ``image`` (float [0, 1] or uint8/16, (H, W[, 3])) as the best JPEG that fits in
    ``max_bytes``.

    ``max_quality`` if it fits, else binary-searches the quality in ``[min_quality,
    max_quality)`` at full resolution; if even ``min_quality`` is too large, shrinks the image
    by factors of 0.8 (area interpolation) until it fits.  Raises
    :class:`~reefscout.errors.ConfigError` if it cannot fit at ``min_scale``.
    """
    max_bytes = positive_int(max_bytes, "max_bytes")
    if not 1 <= min_quality <= max_quality <= 100:
        raise ConfigError(f"quality range [{min_quality}, {max_quality}]; expected "
                          "1 <= min_quality <= max_quality <= 100")
    img = to_float_image(image, rgb=False)
    u8 = np.round(img * 255).astype(np.uint8)
    if u8.ndim == 3:
        u8 = u8[..., ::-1]  # RGB -> BGR for OpenCV
    scale = 1.0
    while True:
        if scale < 1.0:
            h = max(1, round(u8.shape[0] * scale))
            w = max(1, round(u8.shape[1] * scale))
            cur = cv2.resize(u8, (w, h), interpolation=cv2.INTER_AREA)
        else:
            cur = u8
        # the best case first: a frame that fits at max_quality (most small frames) takes one
        # encoding instead of the search's seven
        data = _encode(cur, max_quality)
        if len(data) <= max_bytes:
            return EncodedJpeg(data, max_quality, scale, cur.shape[:2])
        best = None
        lo, hi = min_quality, max_quality - 1
        while lo <= hi:
            q = (lo + hi) // 2
            data = _encode(cur, q)
            if len(data) <= max_bytes:
                best = (data, q)
                lo = q + 1
            else:
                hi = q - 1
        if best is not None:
            return EncodedJpeg(best[0], best[1], scale, cur.shape[:2])
        scale *= 0.8
        if scale < min_scale:
            raise ConfigError(f"cannot encode a {img.shape[1]}x{img.shape[0]} image in "
                              f"{max_bytes} bytes even at {min_scale:.0%} scale; expected a "
                              "larger byte budget")


def decode_jpeg(data: bytes) -> np.ndarray:
    """Decode JPEG bytes to float32 (H, W, 3) in [0, 1]."""
    if not data:
        raise CorruptFileError("JPEG data is empty")
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise CorruptFileError("bytes could not be decoded as JPEG")
    return to_float_image(arr[..., ::-1].copy())


def _encode(bgr: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV failure
        raise CorruptFileError("OpenCV failed to encode the image as JPEG")
    return buf.tobytes()
