"""A posed RGB-D camera frame: the unit of data that flows through a mission step (DESIGN.md).

``Frame.image`` is what the camera measured, ``range_m``/``valid`` what the range sensor gave;
``pose`` and ``intrinsics`` place it in the world.  Rendered frames also carry
:class:`FrameTruth` (the true colour ``J`` of Eq. 4.1.1, per-pixel class and target masks), which
real frames do not have.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_array, check_ndim
from .camera import CameraIntrinsics, Pose
from .errors import DTypeError, ShapeError, ValueRangeError
from .pixels import range_validity, resample_range, to_float_image

__all__ = ["Frame", "FrameTruth", "range_validity"]




@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Ground truth of a rendered frame (all ``(H, W)`` or ``(H, W, 3)``).

    J : float32 true colour (reflectance) in [0, 1], Eq. (4.1.1)
    labels : int16 habitat class index per pixel, -1 where no mapped sea floor is seen
    target_mask : bool, True where a target of interest (sea fan) is seen
    water : dict of the water-type parameters used (``WaterType.to_dict()``)
    """

    J: np.ndarray
    labels: np.ndarray
    target_mask: np.ndarray
    water: dict[str, Any]


@dataclass(frozen=True, eq=False)
class Frame:
    """One RGB-D observation.

    image : (H, W, 3) float32 in [0, 1], as measured (linear sensor intensity)
    range_m : (H, W) float32 metres along each pixel's ray; 0 where invalid
    valid : (H, W) bool, True where ``range_m`` is a usable measurement
    pose : camera -> world :class:`Pose`, or None if unknown
    intrinsics : :class:`CameraIntrinsics` matching ``image``, or None if unknown
    timestamp_s : seconds since mission start
    truth : :class:`FrameTruth` for rendered frames, else None
    """

    image: np.ndarray
    range_m: np.ndarray
    valid: np.ndarray
    pose: Pose | None = None
    intrinsics: CameraIntrinsics | None = None
    timestamp_s: float = 0.0
    truth: FrameTruth | None = None

    def __post_init__(self) -> None:
        img = as_array(self.image, "image")
        check_ndim(img, "image", (3,), "an (H, W, 3) RGB image")
        if img.shape[2] != 3:
            raise ShapeError(f"image has shape {img.shape}; expected 3 colour channels")
        if img.dtype != np.float32:
            raise DTypeError(f"image has dtype {img.dtype}; expected float32 in [0, 1] "
                             "(use reefscout.io.to_float_image)")
        # min and max are NaN if any value is, and +-inf if any is: two passes check all
        if img.size and not (img.min() >= 0 and img.max() <= 1):
            raise ValueRangeError("image has values outside [0, 1] or NaN; expected float32 "
                                  "intensities in [0, 1]")
        if img.shape[0] == 0 or img.shape[1] == 0:
            raise ShapeError(f"image has shape {img.shape}; expected a non-empty image")
        r = as_array(self.range_m, "range_m")
        v = as_array(self.valid, "valid")
        if r.shape != img.shape[:2] or v.shape != img.shape[:2]:
            raise ShapeError(f"range map {r.shape} / validity mask {v.shape} do not match the "
                             f"image size {img.shape[:2]}; expected equal (H, W) (resample the "
                             "range map explicitly, e.g. reefscout.io.resample_range)")
        if r.dtype != np.float32 or v.dtype != np.bool_:
            raise DTypeError(f"range_m dtype {r.dtype} / valid dtype {v.dtype}; expected "
                             "float32 and bool (use reefscout.frame.range_validity)")
        try:
            ts = float(self.timestamp_s)
        except (TypeError, ValueError):
            ts = float("nan")
        if not np.isfinite(ts):
            raise ValueRangeError(f"timestamp_s={self.timestamp_s}; expected finite seconds "
                                  "since the mission's start")
        if self.intrinsics is not None and self.intrinsics.shape != img.shape[:2]:
            raise ShapeError(f"intrinsics are for {self.intrinsics.shape} images but the image "
                             f"is {img.shape[:2]}; expected matching sizes")
        if self.truth is not None:
            t = self.truth
            if (t.J.shape != img.shape or t.labels.shape != img.shape[:2]
                    or t.target_mask.shape != img.shape[:2]):
                raise ShapeError("frame truth arrays do not match the image size")

    @classmethod
    def from_arrays(cls, image: Any, range_m: Any, *, pose: Pose | None = None,
                    intrinsics: CameraIntrinsics | None = None, timestamp_s: float = 0.0,
                    resample: str | None = None) -> Frame:
        """Build a frame from a raw image (any dtype :func:`~reefscout.io.to_float_image`
        accepts) and a raw range map (NaN/inf/<=0 become invalid).  A size mismatch raises
        :class:`~reefscout.errors.ShapeError` unless ``resample="nearest"``."""
        img = to_float_image(image, rgb=True)
        r, valid = range_validity(range_m)
        if r.shape != img.shape[:2]:
            if resample is None:
                raise ShapeError(f"range map is {r.shape} but the image is {img.shape[:2]}; "
                                 "expected equal sizes (resample the range map explicitly: "
                                 "resample='nearest', or --resample on the command line)")
            r, valid = resample_range(r, valid, img.shape[:2], method=resample)
        return cls(img, r, valid, pose, intrinsics, float(timestamp_s))

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]

    def points_world(self) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates ``(N, 3)`` of every valid pixel, and their ``(N, 2)`` ``(u, v)``.

        Needs ``pose`` and ``intrinsics``."""
        if self.pose is None or self.intrinsics is None:
            raise ValueRangeError("frame has no pose/intrinsics; expected both to project "
                                  "pixels into the world")
        v, u = np.nonzero(self.valid)
        rays = self.intrinsics.rays(np.float64)[v, u]
        pts = self.pose.apply(rays * self.range_m[v, u, None].astype(np.float64))
        return pts, np.stack([u, v], axis=-1)
