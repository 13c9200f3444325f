"""Small validation helpers used at public boundaries (constructors, loaders).

They raise :mod:`reefscout.errors` types with messages naming the argument, what it was, and what
was expected, so no bare numpy traceback ever reaches a user.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import ConfigError, DTypeError, ShapeError, ValueRangeError


def as_array(x: Any, name: str) -> np.ndarray:
    """``np.asarray`` that turns ragged/odd input into an :class:`InputError`."""
    if isinstance(x, np.ndarray):
        arr = x
    else:
        try:
            arr = np.asarray(x)
        except (ValueError, TypeError) as exc:
            raise ShapeError(f"{name} could not be read as an array ({exc}); expected a "
                             "rectangular numeric array") from None
    if arr.dtype == object:
        raise DTypeError(f"{name} has dtype object (ragged or mixed input); expected a "
                         "rectangular numeric array")
    return arr


def check_numeric(arr: np.ndarray, name: str, *, allow_bool: bool = False) -> None:
    kind = arr.dtype.kind
    ok = "iuf" + ("b" if allow_bool else "")
    if kind not in ok:
        raise DTypeError(f"{name} has dtype {arr.dtype}; expected a real numeric dtype "
                         "(unsigned/signed integer or float)")


def check_ndim(arr: np.ndarray, name: str, ndims: Sequence[int], what: str) -> None:
    if arr.ndim not in ndims:
        raise ShapeError(f"{name} has shape {arr.shape} ({arr.ndim}-D); expected {what}")


def check_finite(arr: np.ndarray, name: str) -> None:
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        n = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueRangeError(f"{name} contains {n} NaN/inf value(s); expected finite numbers")


def positive_float(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float > 0 (or >= 0), else raise :class:`ConfigError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r} is not a number; expected a positive real") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}={value!r}; expected a finite number {bound}")
    return v


def positive_int(value: Any, name: str, *, allow_zero: bool = False) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ConfigError(f"{name}={value!r} is not an integer; expected an integer "
                              f"{'>= 0' if allow_zero else '>= 1'}")
    v = int(value)
    if v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(f"{name}={v}; expected an integer {'>= 0' if allow_zero else '>= 1'}")
    return v


def generator(value: Any, name: str = "rng") -> np.random.Generator:
    """Return ``value`` if it is a :class:`numpy.random.Generator`, else raise
    :class:`ConfigError` (a seed or the legacy ``RandomState`` would fail later, deep inside)."""
    if not isinstance(value, np.random.Generator):
        raise ConfigError(f"{name}={value!r}; expected a numpy.random.Generator, e.g. "
                          "numpy.random.default_rng(seed)")
    return value


def field_of_view(value: Any, name: str = "hfov_deg") -> float:
    """A pinhole camera's horizontal field of view in degrees, strictly between 0 and 180,
    else :class:`ConfigError` naming ``name``."""
    v = positive_float(value, name)
    if v >= 180:
        raise ConfigError(f"{name}={v}; expected a pinhole's field of view, 0 to 180 degrees")
    return v


def probability(value: Any, name: str) -> float:
    v = positive_float(value, name, allow_zero=True)
    if v > 1:
        raise ConfigError(f"{name}={value!r}; expected a probability in [0, 1]")
    return v


def fraction(value: Any, name: str, *, none: str | None = None) -> float | None:
    """Return ``value`` as a float in (0, 1], else raise :class:`ConfigError`; ``none``: what
    None means, if None is allowed (said in the error)."""
    if value is None and none is not None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 < value <= 1:
        alt = f", or None {none}" if none is not None else ""
        raise ConfigError(f"{name}={value!r}; expected a fraction in (0, 1]{alt}")
    return float(value)


#: the widest image reefscout renders or resizes to (px): 8192 x 6144 is 50 MP a frame
MAX_IMAGE_WIDTH = 8192


def image_width(value: Any, name: str) -> int:
    """``value`` as a width in pixels, 16 to :data:`MAX_IMAGE_WIDTH` (a huge one ran out of
    memory deep in OpenCV or torch), else :class:`ConfigError`."""
    v = positive_int(value, name)
    if not 16 <= v <= MAX_IMAGE_WIDTH:
        raise ConfigError(f"{name}={v}; expected 16 to {MAX_IMAGE_WIDTH} pixels")
    return v


def class_indices(value: Any, name: str, *, what: str = "a 2-D (H, W) label raster",
                  negative: bool = False) -> np.ndarray:
    """``value`` as a non-empty 2-D array of integer (or boolean) class indices, else
    :class:`ShapeError` / :class:`DTypeError` / :class:`ValueRangeError` naming ``name``;
    negative indices are refused unless ``negative``."""
    arr = as_array(value, name)
    check_ndim(arr, name, (2,), what)
    if arr.dtype.kind not in "iub":
        raise DTypeError(f"{name} has dtype {arr.dtype}; expected integer class indices")
    if arr.size == 0:
        raise ShapeError(f"{name} has shape {arr.shape}; expected a non-empty raster")
    if not negative and int(arr.min()) < 0:
        raise ValueRangeError(f"{name} has smallest value {int(arr.min())}; expected class "
                              "indices 0, 1, 2, ...")
    return arr
