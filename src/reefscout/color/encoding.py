"""The sRGB transfer function (IEC 61966-2-1), between the encoded values of a camera's 8-bit
JPEG/PNG and the linear intensities the image-formation model (Eq. 4.1.1) is written in.

The model ``I = J A(z) + B(z)`` adds light, so it holds for linear intensities.  A camera's
JPEG or PNG stores them through the sRGB curve (roughly ``I^(1/2.2)``), while reefscout's own
renderer writes linear values; ``reefscout color correct --encoding srgb`` linearises such an
image before the fit and encodes the corrected one back.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_array, check_finite, check_numeric
from ..errors import DTypeError

__all__ = ["ENCODINGS", "linear_to_srgb", "srgb_to_linear"]

#: what ``--encoding`` accepts: the image's values are linear intensities, or sRGB-encoded
ENCODINGS = ("linear", "srgb")


def _values(x, name: str) -> np.ndarray:
    a = as_array(x, name)
    check_numeric(a, name)
    if a.dtype.kind != "f":
        raise DTypeError(f"{name} has dtype {a.dtype}; expected floats in [0, 1] (an 8-bit "
                         "image: reefscout.io.images.to_float_image first)")
    a = a.astype(np.float32, copy=False)
    check_finite(a, name)
    return a


def srgb_to_linear(x) -> np.ndarray:
    """Encoded sRGB values in [0, 1] (any shape) to linear intensities, float32: ``x / 12.92``
    up to 0.04045, ``((x + 0.055) / 1.055) ** 2.4`` above.  Values outside [0, 1] are clipped
    first."""
    a = np.clip(_values(x, "image"), 0.0, 1.0)
    return np.where(a <= 0.04045, a / 12.92,
                    ((a + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(x) -> np.ndarray:
    """Linear intensities in [0, 1] (any shape) to encoded sRGB values, float32: the inverse of
    :func:`srgb_to_linear` (``12.92 x`` up to 0.0031308, ``1.055 x ** (1 / 2.4) - 0.055``
    above).  Values outside [0, 1] are clipped first."""
    a = np.clip(_values(x, "image"), 0.0, 1.0)
    return np.where(a <= 0.0031308, 12.92 * a,
                    1.055 * a ** (1 / 2.4) - 0.055).astype(np.float32)
