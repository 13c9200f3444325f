"""Camera trajectories: timed positions and headings of a downward-looking camera."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_array, check_finite
from .camera import Pose
from .errors import ShapeError, ValueRangeError

__all__ = ["Trajectory"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """``N`` samples of a camera path.

    t_s : (N,) float64 seconds, non-decreasing
    xyz_m : (N, 3) float64 camera centre in world metres (z up, negative under water)
    yaw_rad : (N,) float64 heading of the image x axis, radians from east
    """

    t_s: np.ndarray
    xyz_m: np.ndarray
    yaw_rad: np.ndarray

    def __post_init__(self) -> None:
        t = as_array(self.t_s, "t_s").astype(np.float64).reshape(-1)
        xyz = as_array(self.xyz_m, "xyz_m").astype(np.float64)
        yaw = as_array(self.yaw_rad, "yaw_rad").astype(np.float64).reshape(-1)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ShapeError(f"xyz_m has shape {xyz.shape}; expected (N, 3)")
        if not (len(t) == len(xyz) == len(yaw)):
            raise ShapeError(f"t_s, xyz_m and yaw_rad have lengths {len(t)}, {len(xyz)}, "
                             f"{len(yaw)}; expected the same N")
        for a, n in ((t, "t_s"), (xyz, "xyz_m"), (yaw, "yaw_rad")):
            check_finite(a, n)
        if np.any(np.diff(t) < 0):
            raise ValueRangeError("t_s decreases; expected non-decreasing timestamps")
        for a, n in ((t, "t_s"), (xyz, "xyz_m"), (yaw, "yaw_rad")):
            a.setflags(write=False)
            object.__setattr__(self, n, a)

    def __len__(self) -> int:
        return len(self.t_s)

    def pose(self, i: int) -> Pose:
        x, y, z = self.xyz_m[i]
        return Pose.look_down(x, y, z, self.yaw_rad[i])

    def poses(self) -> list[Pose]:
        return [self.pose(i) for i in range(len(self))]

    @property
    def length_m(self) -> float:
        """Path length in the horizontal plane."""
        return float(np.sum(np.linalg.norm(np.diff(self.xyz_m[:, :2], axis=0), axis=1)))
