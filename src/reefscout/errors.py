"""User-facing error types.

Every error raised because of what a *caller* gave us (a file, an array, a parameter) is an
:class:`InputError`.  Messages say what was wrong *and* what was expected, e.g.::

    ShapeError: range map has shape (480, 641) but the image is (480, 640); expected equal
    sizes (pass resample='nearest' to resample the range map explicitly)

``InputError`` subclasses ``ValueError`` so code that already catches ``ValueError`` keeps
working.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "CorruptFileError",
    "DTypeError",
    "EmptyFileError",
    "ImplausibleRangeWarning",
    "InputError",
    "MissingFileError",
    "ReefscoutError",
    "ShapeError",
    "UnsupportedFormatError",
    "ValueRangeError",
]


class ReefscoutError(Exception):
    """Base class of every exception reefscout raises on purpose."""


class InputError(ReefscoutError, ValueError):
    """Something the caller passed in is unusable; the message says what and what was expected."""


class ShapeError(InputError):
    """An array has the wrong number of dimensions or a size that does not match."""


class DTypeError(InputError):
    """An array has a dtype we cannot interpret (e.g. complex, object, int8 image)."""


class ValueRangeError(InputError):
    """Values are outside their valid range (NaN, negative, above 1, ...)."""


class ConfigError(InputError):
    """An impossible parameter or configuration (e.g. a negative cell size)."""


class UnsupportedFormatError(InputError):
    """A file extension or encoding we do not read."""


class EmptyFileError(InputError):
    """A file exists but holds no bytes or no data."""


class CorruptFileError(InputError):
    """A file could not be decoded, or its contents contradict its sidecar metadata."""


class MissingFileError(InputError, FileNotFoundError):
    """A path that should name a file names nothing (or a directory)."""


class ImplausibleRangeWarning(UserWarning):
    """A range map that is valid but unlikely to be in metres (beyond the range light travels
    through water, below 5 cm everywhere) or valid on few of its pixels; a warning, not an
    error, because such a map may still be what the caller meant."""
