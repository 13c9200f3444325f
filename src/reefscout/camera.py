"""Pinhole camera intrinsics and SE(3) poses.

Frames:

* **world**: x east, y north, z up, in metres; z = 0 is the sea surface (so the sea floor has
  negative z and ``depth_m = -z``).
* **camera** (OpenCV convention): x right, y down (in the image), z forward along the optical
  axis.

A :class:`Pose` maps camera coordinates to world coordinates, ``p_world = R @ p_cam + t``; ``t``
is the camera centre in the world.  The default camera looks straight down
(:meth:`Pose.look_down`): camera z = world -z, camera x = world x, camera y = world -y when the
heading (yaw) is 0.

*Range* (what attenuation depends on, Eq. 4.1.4) is the Euclidean distance from the camera
centre to the imaged point along the pixel's ray, not the z-depth; :meth:`CameraIntrinsics.rays`
gives the unit rays that convert between them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validate import as_array, check_finite, field_of_view, positive_float, positive_int
from .errors import ConfigError, ShapeError

__all__ = ["CameraIntrinsics", "Pose"]


_EYE3 = np.eye(3)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for an image of ``width x height`` pixels.

    Pixel ``(u, v)`` = (column, row); the centre of the top-left pixel is ``(0, 0)``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "width", positive_int(self.width, "width"))
        object.__setattr__(self, "height", positive_int(self.height, "height"))
        for name in ("fx", "fy"):
            object.__setattr__(self, name, positive_float(getattr(self, name), name))
        for name in ("cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ConfigError(f"{name}={v}; expected a finite principal point in pixels")
            object.__setattr__(self, name, v)

    @classmethod
    def from_fov(cls, width: int = 640, height: int = 480, hfov_deg: float = 60.0
                 ) -> CameraIntrinsics:
        """Square pixels, centred principal point, horizontal field of view ``hfov_deg``."""
        hfov = field_of_view(hfov_deg)
        width = positive_int(width, "width")
        height = positive_int(height, "height")
        f = 0.5 * width / math.tan(math.radians(hfov) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``: the image array shape."""
        return (self.height, self.width)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the image resized by ``factor`` (e.g. 0.5 halves each side)."""
        factor = positive_float(factor, "factor")
        w = max(1, round(self.width * factor))
        h = max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(w, h, self.fx * sx, self.fy * sy,
                                (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def rays(self, dtype: Any = np.float32) -> np.ndarray:
        """``(height, width, 3)`` unit ray directions in the camera frame, one per pixel."""
        u = (np.arange(self.width, dtype=np.float64) - self.cx) / self.fx
        v = (np.arange(self.height, dtype=np.float64) - self.cy) / self.fy
        d = np.empty((self.height, self.width, 3))
        d[..., 0] = u[None, :]
        d[..., 1] = v[:, None]
        d[..., 2] = 1.0
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d.astype(dtype)

    def z_to_range(self, z_m: Any) -> np.ndarray:
        """Range along each pixel's ray ``(height, width)`` from z-depth ``z_m (height,
        width)`` (the distance along the optical axis, what stereo and learned depth give):
        ``range = z * |(u - cx) / fx, (v - cy) / fy, 1|``.  Non-finite or non-positive depths
        stay as they are (invalid)."""
        z = as_array(z_m, "z_m").astype(np.float32, copy=False)  # the division makes a new one
        if z.shape != self.shape:
            raise ShapeError(f"depth map is {z.shape} but the intrinsics are for {self.shape}")
        return z / _ray_z(self)

    def backproject(self, uv: Any, range_m: Any) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` of pixels ``uv (..., 2)`` at ``range_m (...)``."""
        uv = as_array(uv, "uv").astype(np.float64)
        r = as_array(range_m, "range_m").astype(np.float64)
        if uv.shape[-1] != 2:
            raise ShapeError(f"uv has shape {uv.shape}; expected (..., 2) pixel coordinates")
        d = np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy,
                      np.ones(uv.shape[:-1])], axis=-1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d * r[..., None]

    def project(self, points_cam: Any) -> np.ndarray:
        """Pixel coordinates ``(..., 2)`` of camera-frame points ``(..., 3)`` (z > 0)."""
        p = as_array(points_cam, "points_cam").astype(np.float64)
        if p.shape[-1] != 3:
            raise ShapeError(f"points_cam has shape {p.shape}; expected (..., 3)")
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        return np.stack([u, v], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CameraIntrinsics:
        try:
            return cls(**{k: d[k] for k in ("width", "height", "fx", "fy", "cx", "cy")})
        except KeyError as exc:
            raise ConfigError(f"camera intrinsics {d!r} lack {exc}; expected width, height, "
                              "fx, fy, cx, cy") from None


@functools.lru_cache(maxsize=8)
def _ray_z(K: CameraIntrinsics) -> np.ndarray:
    """The optical-axis component of every pixel's unit ray (read-only, cached per camera: a
    stream converts every depth image of one camera with it)."""
    rz = K.rays(np.float32)[..., 2].copy()
    rz.setflags(write=False)
    return rz


# The rotation taking camera axes to world axes for a camera looking straight down, heading 0.
_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class Pose:
    """A rigid transform camera -> world: ``p_world = rotation @ p_cam + translation``.

    ``rotation``: (3, 3) orthonormal with determinant +1; ``translation``: (3,) metres.
    """

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R = as_array(self.rotation, "rotation").astype(np.float64)
        t = as_array(self.translation, "translation").astype(np.float64).reshape(-1)
        if R.shape != (3, 3):
            raise ShapeError(f"rotation has shape {R.shape}; expected (3, 3)")
        if t.shape != (3,):
            raise ShapeError(f"translation has shape {t.shape}; expected (3,)")
        check_finite(R, "rotation")
        check_finite(t, "translation")
        # np.allclose(R @ R.T, I, atol=1e-6) and det(R) > 0, written out (3x cheaper per pose)
        if (np.abs(R @ R.T - _EYE3) > 1e-6 + 1e-5 * _EYE3).any() or np.linalg.det(R) < 0:
            raise ConfigError("rotation is not a proper rotation matrix (R R^T != I or det < 0);"
                              " expected an orthonormal matrix with determinant +1")
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)

    @classmethod
    def look_down(cls, x: float, y: float, z: float, yaw_rad: float = 0.0) -> Pose:
        """Downward-looking camera at world ``(x, y, z)``; ``yaw_rad`` turns the image x axis
        counter-clockwise from east."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return cls(Rz @ _DOWN, np.array([x, y, z], dtype=np.float64))

    @classmethod
    def from_matrix(cls, T: Any) -> Pose:
        T = as_array(T, "T").astype(np.float64)
        if T.shape != (4, 4):
            raise ShapeError(f"T has shape {T.shape}; expected a (4, 4) homogeneous matrix")
        return cls(T[:3, :3], T[:3, 3])

    def as_matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def inverse(self) -> Pose:
        Rt = self.rotation.T
        return Pose(Rt, -Rt @ self.translation)

    def __matmul__(self, other: Pose) -> Pose:
        """Composition: ``(a @ b).apply(p) == a.apply(b.apply(p))``."""
        return Pose(self.rotation @ other.rotation,
                    self.rotation @ other.translation + self.translation)

    def apply(self, points: Any) -> np.ndarray:
        """Transform ``(..., 3)`` points from this pose's source frame to its target frame."""
        p = as_array(points, "points")
        if p.shape[-1] != 3:
            raise ShapeError(f"points has shape {p.shape}; expected (..., 3)")
        dtype = p.dtype if p.dtype.kind == "f" else np.float64
        return p.astype(dtype, copy=False) @ self.rotation.T.astype(dtype) \
            + self.translation.astype(dtype)

    @property
    def yaw_rad(self) -> float:
        """Heading of the camera's image x axis in the world x-y plane (radians from east)."""
        ax = self.rotation[:, 0]
        return math.atan2(ax[1], ax[0])

    def to_dict(self) -> dict[str, Any]:
        return {"rotation": self.rotation.tolist(), "translation": self.translation.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Pose:
        try:
            return cls(np.array(d["rotation"]), np.array(d["translation"]))
        except KeyError as exc:
            raise ConfigError(f"pose {d!r} lacks {exc}; expected rotation and translation"
                              ) from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Pose):
            return NotImplemented
        return bool(np.array_equal(self.rotation, other.rotation)
                    and np.array_equal(self.translation, other.translation))

    __hash__ = None  # type: ignore[assignment]
