"""Decoding ``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage`` payloads to arrays.

Colour: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``rgb16``, ``bgr16``, ``mono16``,
``bayer_{rggb,bggr,gbrg,grbg}{8,16}`` (demosaiced by OpenCV, as ``cv_bridge`` does), 4:2:2
``yuv422`` / ``uyvy`` and ``yuv422_yuy2`` / ``yuyv`` (BT.601, as ``cv_bridge`` converts them), and
compressed JPEG/PNG.  Depth: ``32FC1`` (metres) and ``16UC1`` (millimetres, REP 118), raw or as
``compressedDepth`` PNG (``compressed_depth_image_transport``'s format: a 12-byte header, then a
16-bit PNG of millimetres, or for 32FC1 of quantised inverse depth, decoded as it decodes it:
:func:`decode_compressed`).  Rows may carry padding (``step`` > width x pixel size) and
16-bit data may be big-endian (``is_bigendian``).  Anything else raises
:class:`~reefscout.errors.UnsupportedFormatError` naming the encoding.
"""

from __future__ import annotations

import struct
from typing import Any

import cv2
import numpy as np

from ..errors import CorruptFileError, UnsupportedFormatError

__all__ = ["decode_compressed", "decode_depth", "decode_image", "header_of",
           "is_depth_encoding"]

# encoding -> (channels, numpy dtype, OpenCV conversion to RGB or None)
_COLOUR = {
    "rgb8": (3, np.uint8, None), "bgr8": (3, np.uint8, cv2.COLOR_BGR2RGB),
    "rgba8": (4, np.uint8, cv2.COLOR_RGBA2RGB), "bgra8": (4, np.uint8, cv2.COLOR_BGRA2RGB),
    "mono8": (1, np.uint8, cv2.COLOR_GRAY2RGB), "8uc1": (1, np.uint8, cv2.COLOR_GRAY2RGB),
    "8uc3": (3, np.uint8, cv2.COLOR_BGR2RGB),
    "rgb16": (3, np.uint16, None), "bgr16": (3, np.uint16, cv2.COLOR_BGR2RGB),
    "mono16": (1, np.uint16, cv2.COLOR_GRAY2RGB),
}
# ROS 4:2:2 names -> OpenCV codes (ROS's "yuv422" is UYVY, "yuv422_yuy2" YUYV: cv_bridge's map)
_YUV422 = {"yuv422": cv2.COLOR_YUV2RGB_UYVY, "uyvy": cv2.COLOR_YUV2RGB_UYVY,
           "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUY2, "yuyv": cv2.COLOR_YUV2RGB_YUY2}
# ROS Bayer names -> OpenCV codes (OpenCV names the pattern by the second row: cv_bridge's map)
_BAYER = {"rggb": cv2.COLOR_BayerBG2RGB, "bggr": cv2.COLOR_BayerRG2RGB,
          "gbrg": cv2.COLOR_BayerGR2RGB, "grbg": cv2.COLOR_BayerGB2RGB}


def header_of(raw: bytes | memoryview, cdr: bool) -> tuple[float, str]:
    """``(stamp in s, frame_id)`` of a serialised message that begins with a
    ``std_msgs/Header`` (``Image``, ``CompressedImage``), read from its first bytes without
    deserialising the rest.  ``cdr``: ROS 2 (CDR, either byte order, after its 4-byte
    encapsulation header) rather than ROS 1.  The stamp is ``sec + 1e-9 nanosec``, as
    :func:`~reefscout.field.bags.BagSource` computes it from a deserialised header.  Raises
    ``ValueError`` for bytes too short for the header they announce."""
    mv = memoryview(raw)
    try:
        if cdr:  # encapsulation: 0x00 0x01 little-endian CDR, 0x00 0x00 big-endian
            e = "<" if mv[1] & 1 else ">"
            sec, nsec, n = struct.unpack_from(e + "iII", mv, 4)
            if n < 1 or 16 + n > len(mv):
                raise ValueError(f"a header's frame_id of {n} bytes in a {len(mv)}-byte message")
            fid = bytes(mv[16:16 + n - 1])  # CDR strings carry their NUL
        else:  # uint32 seq, uint32 sec, uint32 nsec, uint32 length + frame_id
            _, sec, nsec, n = struct.unpack_from("<IIII", mv, 0)
            if 16 + n > len(mv):
                raise ValueError(f"a header's frame_id of {n} bytes in a {len(mv)}-byte message")
            fid = bytes(mv[16:16 + n])
        return float(sec) + 1e-9 * float(nsec), fid.decode("utf-8")
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise ValueError(f"no message header in {len(mv)} bytes ({exc})") from None


def is_depth_encoding(encoding: str) -> bool:
    return encoding.lower() in ("32fc1", "16uc1")


def _raw(msg: Any, channels: int, dtype: Any) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    row = w * channels * item
    buf = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h == 0 or w == 0:
        raise CorruptFileError(f"image message is {w}x{h}; expected a non-empty image")
    if step < row or buf.size < h * step:
        raise CorruptFileError(f"image message holds {buf.size} bytes for {w}x{h} "
                               f"{msg.encoding} with step {step}; expected at least "
                               f"{h * max(step, row)} (a truncated message)")
    rows = buf[:h * step].reshape(h, step)[:, :row]
    dt = np.dtype(dtype).newbyteorder(">" if getattr(msg, "is_bigendian", 0) else "<")
    arr = np.ascontiguousarray(rows).view(dt).reshape(h, w, channels)
    return arr.astype(np.dtype(dtype), copy=False)


def decode_image(msg: Any) -> np.ndarray:
    """``(H, W, 3)`` uint8 or uint16 RGB of a ``sensor_msgs/Image``."""
    enc = str(msg.encoding).lower()
    if enc.startswith("bayer_"):
        pattern, bits = enc[6:10], enc[10:]
        if pattern not in _BAYER or bits not in ("8", "16"):
            raise UnsupportedFormatError(f"image encoding {msg.encoding!r}; expected a Bayer "
                                         "pattern rggb, bggr, gbrg or grbg with 8 or 16 bits")
        mosaic = _raw(msg, 1, np.uint8 if bits == "8" else np.uint16)[..., 0]
        return cv2.cvtColor(mosaic, _BAYER[pattern])
    if enc in _YUV422:
        if int(msg.width) % 2:
            raise CorruptFileError(f"{msg.encoding} image of odd width {msg.width}: 4:2:2 "
                                   "pairs its pixels")
        return cv2.cvtColor(_raw(msg, 2, np.uint8), _YUV422[enc])
    if enc not in _COLOUR:
        raise UnsupportedFormatError(
            f"image encoding {msg.encoding!r} is not a colour encoding reefscout reads; "
            f"expected one of {', '.join(sorted([*_COLOUR, *_YUV422]))} or bayer_*")
    ch, dt, conv = _COLOUR[enc]
    arr = _raw(msg, ch, dt)
    if conv is None:
        return arr
    return cv2.cvtColor(arr[..., 0] if ch == 1 else arr, conv)


def decode_depth(msg: Any) -> np.ndarray:
    """``(H, W)`` float32 metres of a depth ``sensor_msgs/Image`` (0/NaN stay invalid)."""
    enc = str(msg.encoding).lower()
    if enc == "32fc1":
        return _raw(msg, 1, np.float32)[..., 0].astype(np.float32)
    if enc in ("16uc1", "mono16"):
        return _raw(msg, 1, np.uint16)[..., 0].astype(np.float32) / 1000.0
    raise UnsupportedFormatError(f"depth encoding {msg.encoding!r}; expected 32FC1 (metres) or "
                                 "16UC1 (millimetres)")


def decode_compressed(msg: Any, *, depth: bool = False) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage``: ``(H, W, 3)`` RGB (uint8/uint16), or with ``depth``
    ``(H, W)`` float32 metres (``16UC1; compressedDepth png`` or ``32FC1; compressedDepth
    png``).

    ``compressedDepth`` is ``compressed_depth_image_transport``'s: a 12-byte header (the
    compression's ``int32`` and two ``float32`` quantisation parameters ``A``, ``B``), then a
    16-bit PNG.  16UC1: millimetres.  32FC1: inverse depth ``v = A / d + B`` quantised, and
    ``d = A / (v - B)`` in float32 as the transport computes it (``v = 0``: no depth, NaN);
    its defaults (``depth_max`` 10 m, ``depth_quantization`` 100) resolve ~6 mm at 8 m."""
    fmt = str(msg.format).lower()
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if depth:
        enc = "32fc1" if "32fc1" in fmt else "16uc1" if "16uc1" in fmt else None
        if "compresseddepth" not in fmt or enc is None:
            raise UnsupportedFormatError(f"compressed depth format {msg.format!r}; expected "
                                         "'16UC1; compressedDepth png' or '32FC1; "
                                         "compressedDepth png'")
        if "rvl" in fmt:
            raise UnsupportedFormatError(f"compressed depth format {msg.format!r}: RVL is not "
                                         "read; record the depth with the transport's PNG "
                                         "format, or as a raw Image")
        if data.size < 12:
            raise CorruptFileError(f"compressed depth image ({msg.format!r}) holds {data.size} "
                                   "bytes, less than its 12-byte header")
        img = cv2.imdecode(data[12:], cv2.IMREAD_UNCHANGED)
        if img is None or img.dtype != np.uint16 or img.ndim != 2:
            raise CorruptFileError(f"compressed depth image ({msg.format!r}) could not be "
                                   "decoded as a 16-bit one-channel PNG")
        if enc == "16uc1":
            return img.astype(np.float32) / 1000.0
        a, b = np.frombuffer(data[4:12].tobytes(), "<f4")
        out = np.full(img.shape, np.nan, np.float32)
        ok = img > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            out[ok] = a / (img[ok].astype(np.float32) - b)
        return out
    if not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise UnsupportedFormatError(f"compressed image format {msg.format!r}; expected JPEG or "
                                     "PNG")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise CorruptFileError(f"compressed image ({msg.format!r}, {data.size} bytes) could not "
                               "be decoded: the payload is corrupt")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
