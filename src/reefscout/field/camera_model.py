"""A calibrated camera from the field: pinhole intrinsics plus lens distortion.

Read from a ROS ``camera_info`` YAML (what ``camera_calibration`` writes), an OpenCV
``FileStorage`` YAML/XML (``camera_matrix``/``distortion_coefficients``, or ``K``/``D``), or a
``sensor_msgs/CameraInfo`` message.  Images are undistorted with OpenCV (``plumb_bob`` /
``rational_polynomial``: :func:`cv2.initUndistortRectifyMap`; ``equidistant``: the fisheye
model) onto the same pinhole intrinsics, so that every downstream part sees the
:class:`~reefscout.camera.CameraIntrinsics` it expects.  Range and depth maps are remapped with
nearest-neighbour sampling (a range is never blended across an edge).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..camera import CameraIntrinsics, Pose
from ..errors import ConfigError, CorruptFileError, UnsupportedFormatError
from ..frame import Frame
from ..io.files import check_file

__all__ = ["CameraModel", "flat_floor_range", "load_camera_file"]

_MODELS = ("plumb_bob", "rational_polynomial", "equidistant", "none")


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics and distortion of one camera.

    intrinsics : the pinhole model in pixels for ``width x height`` images
    distortion : (n,) coefficients in OpenCV order (k1, k2, p1, p2[, k3, ...]; fisheye: k1..k4)
    model : ``plumb_bob``, ``rational_polynomial``, ``equidistant`` or ``none``
    """

    intrinsics: CameraIntrinsics
    distortion: np.ndarray
    model: str = "plumb_bob"

    def __post_init__(self) -> None:
        d = np.asarray(self.distortion, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(d)):
            raise ConfigError("distortion coefficients contain NaN/inf")
        model = str(self.model).lower()
        if model not in _MODELS:
            raise UnsupportedFormatError(f"distortion model {self.model!r}; expected one of "
                                         f"{', '.join(_MODELS)}")
        if model == "equidistant" and d.size != 4:
            raise ConfigError(f"equidistant (fisheye) distortion has {d.size} coefficients; "
                              "expected 4 (k1..k4)")
        object.__setattr__(self, "distortion", d)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "_maps", {})

    @property
    def distorted(self) -> bool:
        return self.model != "none" and bool(np.any(self.distortion != 0))

    @classmethod
    def pinhole(cls, intrinsics: CameraIntrinsics) -> CameraModel:
        return cls(intrinsics, np.zeros(0), "none")

    @classmethod
    def from_camera_info(cls, msg: Any) -> CameraModel:
        """From a ``sensor_msgs/CameraInfo`` message (ROS 1 ``K``/``D`` or ROS 2 ``k``/``d``).

        ``K`` is for the full sensor; a driver that bins (``binning_x``, ``binning_y`` > 1)
        or crops (a non-zero ``roi``) publishes smaller images, whose camera is the one
        ``image_geometry`` derives: ``fx / b_x``, ``(cx - roi.x_offset) / b_x`` (likewise in
        y), ``(roi.width or width) // b_x`` pixels wide; the distortion coefficients act on
        normalised coordinates and stay as they are."""
        K = np.asarray(_field(msg, "k", "K"), dtype=np.float64).reshape(3, 3).copy()
        D = np.asarray(_field(msg, "d", "D"), dtype=np.float64)
        model = str(getattr(msg, "distortion_model", "") or ("plumb_bob" if D.size else "none"))
        bx = max(int(getattr(msg, "binning_x", 0) or 0), 1)
        by = max(int(getattr(msg, "binning_y", 0) or 0), 1)
        roi = getattr(msg, "roi", None)
        ox, oy, rw, rh = ((int(roi.x_offset), int(roi.y_offset), int(roi.width),
                           int(roi.height)) if roi is not None else (0, 0, 0, 0))
        w, h = (rw or int(msg.width)), (rh or int(msg.height))
        if ox + w > int(msg.width) or oy + h > int(msg.height):
            raise CorruptFileError(f"camera info's roi ({ox}, {oy}, {w} x {h}) reaches past its "
                                   f"{msg.width} x {msg.height} sensor")
        K[0, 0], K[0, 2] = K[0, 0] / bx, (K[0, 2] - ox) / bx
        K[1, 1], K[1, 2] = K[1, 1] / by, (K[1, 2] - oy) / by
        return cls(_intrinsics(w // bx, h // by, K), D, model)

    def undistort(self, image: np.ndarray, *, nearest: bool = False) -> np.ndarray:
        """``image`` (H, W[, C]) resampled onto the undistorted pinhole image (same size and
        intrinsics).  ``nearest`` for range/depth maps and masks."""
        if not self.distorted:
            return image
        h, w = image.shape[:2]
        if (h, w) != self.intrinsics.shape:
            raise ConfigError(f"image is {(h, w)} but the camera calibration is for "
                              f"{self.intrinsics.shape}")
        maps = self._maps  # type: ignore[attr-defined]
        if "xy" not in maps:
            K = self.intrinsics.K
            if self.model == "equidistant":
                m1, m2 = cv2.fisheye.initUndistortRectifyMap(
                    K, self.distortion, np.eye(3), K, (w, h), cv2.CV_32FC1)
            else:
                m1, m2 = cv2.initUndistortRectifyMap(K, self.distortion, None, K, (w, h),
                                                     cv2.CV_32FC1)
            maps["xy"] = (m1, m2)
        m1, m2 = maps["xy"]
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return cv2.remap(image, m1, m2, interp, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def to_dict(self) -> dict[str, Any]:
        return {"intrinsics": self.intrinsics.to_dict(), "distortion": self.distortion.tolist(),
                "model": self.model}


def _field(msg: Any, *names: str) -> Any:
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise CorruptFileError(f"camera info has none of the fields {names}")


def _intrinsics(width: int, height: int, K: np.ndarray) -> CameraIntrinsics:
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConfigError(f"camera matrix has fx={K[0, 0]}, fy={K[1, 1]}; expected a calibrated "
                          "camera (positive focal lengths)")
    return CameraIntrinsics(width, height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                            float(K[1, 2]))


def load_camera_file(path: str | Path) -> CameraModel:
    """A :class:`CameraModel` from a ROS ``camera_info`` YAML or an OpenCV FileStorage
    YAML/XML file."""
    p = check_file(path, "camera calibration")
    if p.suffix.lower() not in (".yaml", ".yml", ".xml", ".json"):
        raise UnsupportedFormatError(f"{p}: camera calibrations are .yaml/.yml (ROS "
                                     "camera_info or OpenCV), .xml (OpenCV) or .json")
    text = p.read_text(errors="replace")
    if p.suffix.lower() != ".xml" and "%YAML" not in text[:20]:
        return _from_ros_yaml(p, text)
    return _from_opencv(p)


def _from_ros_yaml(p: Path, text: str) -> CameraModel:
    from ruamel.yaml import YAML, YAMLError

    try:
        d = YAML(typ="safe").load(text)
    except YAMLError as exc:
        raise CorruptFileError(f"{p} is not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(d, dict):
        raise CorruptFileError(f"{p} holds no mapping; expected a camera_info YAML")
    try:
        K = _matrix(d["camera_matrix"])
        w, h = int(d["image_width"]), int(d["image_height"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CorruptFileError(f"{p} lacks {exc} or has it malformed; expected image_width, "
                               "image_height, camera_matrix (and distortion_coefficients)"
                               ) from None
    D = _matrix(d["distortion_coefficients"]).reshape(-1) if "distortion_coefficients" in d \
        else np.zeros(0)
    model = d.get("distortion_model") or ("plumb_bob" if D.size else "none")
    return CameraModel(_intrinsics(w, h, K.reshape(3, 3)), D, model)


def _matrix(m: Any) -> np.ndarray:
    if isinstance(m, dict):
        return np.asarray(m["data"], dtype=np.float64).reshape(int(m["rows"]), int(m["cols"]))
    return np.asarray(m, dtype=np.float64)


def _from_opencv(p: Path) -> CameraModel:
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise CorruptFileError(f"{p} could not be opened by OpenCV's FileStorage")

        def node(*names: str):
            for n in names:
                nd = fs.getNode(n)
                if not nd.empty():
                    return nd
            return None

        K = node("camera_matrix", "K", "cameraMatrix")
        if K is None:
            raise CorruptFileError(f"{p} has no camera_matrix (or K); expected an OpenCV "
                                   "calibration")
        K = K.mat()
        D = node("distortion_coefficients", "D", "distCoeffs", "dist_coeffs")
        D = np.zeros(0) if D is None else D.mat().reshape(-1)
        w, h = node("image_width", "width"), node("image_height", "height")
        if w is None or h is None:
            raise CorruptFileError(f"{p} has no image_width/image_height; expected the image "
                                   "size the calibration is for")
        model = node("distortion_model")
        model = model.string() if model is not None else ("plumb_bob" if D.size else "none")
        return CameraModel(_intrinsics(int(w.real()), int(h.real()), K), D, model)
    finally:
        fs.release()


@functools.lru_cache(maxsize=8)
def _rays64(K: CameraIntrinsics) -> np.ndarray:
    r = K.rays(np.float64)
    r.setflags(write=False)
    return r


def flat_floor_range(K: CameraIntrinsics, rotation: np.ndarray, altitude_m: float
                     ) -> np.ndarray:
    """``(H, W)`` float32 range (m) from a camera ``altitude_m`` above a flat, level floor:
    ``h / d_down`` for each pixel's world ray with downward component ``d_down`` (0, invalid,
    for rays at or above the horizon).  The rays are cached per camera."""
    down = -(_rays64(K) @ np.asarray(rotation).T)[..., 2]
    with np.errstate(divide="ignore"):
        return np.where(down > 1e-3, altitude_m / np.maximum(down, 1e-3), 0.0
                        ).astype(np.float32)


def posed_frame(camera: CameraModel, rgb: np.ndarray, depth: np.ndarray | None, pose: Pose,
                timestamp_s: float, *, depth_kind: str, resample: str | None,
                altitude_m: float | None = None) -> Frame:
    """The readers' last step: undistort ``rgb``; undistort a ``depth`` map of the image's size
    (nearest) and, for ``depth_kind="z"``, turn it into range along each ray (one of another
    size is left to ``resample``); with no depth, the flat floor ``altitude_m`` below
    (:func:`flat_floor_range`).  Returns the posed :class:`~reefscout.frame.Frame`."""
    rgb = camera.undistort(rgb)
    K = camera.intrinsics
    if depth is None:
        r = flat_floor_range(K, pose.rotation, altitude_m)
    else:
        r = depth
        if r.shape == rgb.shape[:2]:
            r = camera.undistort(r, nearest=True)
            if depth_kind == "z":
                r = K.z_to_range(r)
    return Frame.from_arrays(rgb, r, pose=pose, intrinsics=K, timestamp_s=timestamp_s,
                             resample=resample)
