"""Poses over time from a vehicle's navigation, interpolated to image stamps.

A :class:`PoseTrack` holds ``N`` stamped rigid transforms (camera or body -> world, as
:class:`~reefscout.camera.Pose` does) and gives the pose at any time inside its span: position
linearly, orientation by spherical linear interpolation (SLERP, as :class:`scipy.spatial.transform.
Slerp` does).  A stamp farther than ``tolerance_s`` from the nearest navigation sample, or
outside the track, has no pose (``None``): the readers count such images and report them; they
are never given a guessed pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._validate import as_array, positive_float
from ..camera import Pose
from ..errors import ShapeError, ValueRangeError

__all__ = ["PoseTrack", "TrackReport"]


@dataclass
class TrackReport:
    """What was dropped while building a track: ``duplicates`` (samples sharing a stamp with
    the one before; the first is kept) and ``non_finite`` (samples with NaN/inf)."""

    duplicates: int = 0
    non_finite: int = 0
    notes: list[str] = field(default_factory=list)


class PoseTrack:
    """Stamped poses, interpolated between samples.

    Parameters
    ----------
    t_s : (N,) seconds, strictly increasing after duplicates are dropped (a stamp going back
        in time raises :class:`~reefscout.errors.ValueRangeError` naming the sample)
    positions_m : (N, 3) translations in metres
    quaternions_xyzw : (N, 4) orientations as unit quaternions (x, y, z, w), the ROS order
    tolerance_s : the largest gap to the nearest sample at which a pose is still given
    name : what the track came from, for messages
    """

    def __init__(self, t_s: Any, positions_m: Any, quaternions_xyzw: Any, *,
                 tolerance_s: float = 0.1, name: str = "navigation") -> None:
        t = as_array(t_s, "t_s").astype(np.float64).reshape(-1)
        p = as_array(positions_m, "positions_m").astype(np.float64)
        q = as_array(quaternions_xyzw, "quaternions_xyzw").astype(np.float64)
        if p.shape != (len(t), 3) or q.shape != (len(t), 4):
            raise ShapeError(f"{name}: {len(t)} stamps, positions {p.shape}, quaternions "
                             f"{q.shape}; expected (N,), (N, 3), (N, 4)")
        self.name = name
        self.tolerance_s = positive_float(tolerance_s, "tolerance_s", allow_zero=True)
        self.report = TrackReport()
        finite = np.isfinite(t) & np.isfinite(p).all(1) & np.isfinite(q).all(1)
        norm = np.linalg.norm(np.where(finite[:, None], q, 1.0), axis=1)
        finite &= norm > 1e-9
        self.report.non_finite = int((~finite).sum())
        t, p, q = t[finite], p[finite], q[finite] / norm[finite, None]
        if len(t) == 0:
            raise ValueRangeError(f"{name}: no finite pose samples (NaN or zero quaternions "
                                  "everywhere); expected at least one")
        dt = np.diff(t)
        back = np.flatnonzero(dt < 0)
        if back.size:
            i = int(back[0]) + 1
            raise ValueRangeError(f"{name}: time goes backwards at sample {i} ({t[i]:.6f} s "
                                  f"after {t[i - 1]:.6f} s); expected stamps in order "
                                  "(re-record or sort the log)")
        keep = np.concatenate([[True], dt > 0])
        self.report.duplicates = int((~keep).sum())
        self.t_s, self.positions_m, self.quaternions_xyzw = t[keep], p[keep], q[keep]
        self._rot = Rotation.from_quat(self.quaternions_xyzw)

    @classmethod
    def from_poses(cls, t_s: Any, poses: list[Pose], **kw: Any) -> PoseTrack:
        """A track from :class:`~reefscout.camera.Pose` objects."""
        if not poses:
            raise ValueRangeError("no poses given; expected at least one")
        q = Rotation.from_matrix(np.stack([p.rotation for p in poses])).as_quat()
        return cls(t_s, np.stack([p.translation for p in poses]), q, **kw)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def span_s(self) -> tuple[float, float]:
        return float(self.t_s[0]), float(self.t_s[-1])

    def _bracket(self, t: float) -> tuple[int, float] | None:
        """``(i, gap)``: ``t_s[i - 1] < t <= t_s[i]`` (``i = 0``: ``t`` is the first stamp)
        and the seconds from ``t`` to the nearer of the two; None outside the track's span."""
        ts = self.t_s
        if not ts[0] <= t <= ts[-1]:
            return None
        i = int(np.searchsorted(ts, t))
        return i, (0.0 if i == 0 else float(min(t - ts[i - 1], ts[i] - t)))

    def gap_s(self, t: float) -> float:
        """Seconds from ``t`` to the nearest sample (inf outside the track's span)."""
        b = self._bracket(float(t))
        return float("inf") if b is None else b[1]

    def at(self, t: float) -> Pose | None:
        """The pose at ``t`` seconds, or ``None`` if ``t`` is outside the track or farther
        than ``tolerance_s`` from its nearest sample.

        Position as :func:`numpy.interp` gives it (a sample's own stamp returns the sample),
        orientation by SLERP along the shorter arc between the two samples around ``t``, as
        :class:`scipy.spatial.transform.Slerp` does (tested against it), written out for two
        quaternions: scipy's per-call set-up cost 8x the rest of a frame's placing."""
        t = float(t)
        ts = self.t_s
        if len(ts) == 1:
            if abs(t - ts[0]) > self.tolerance_s:
                return None
            return Pose(self._rot[0].as_matrix(), self.positions_m[0])
        b = self._bracket(t)
        if b is None or b[1] > self.tolerance_s:
            return None
        i = b[0]
        if ts[i] == t:  # a sample's own stamp: the sample
            pos, q = self.positions_m[i].copy(), self.quaternions_xyzw[i]
        else:  # between samples i - 1 and i
            t0, t1 = ts[i - 1], ts[i]
            p0, p1 = self.positions_m[i - 1], self.positions_m[i]
            pos = (p1 - p0) / (t1 - t0) * (t - t0) + p0  # numpy.interp's formula
            q = _slerp(self.quaternions_xyzw[i - 1], self.quaternions_xyzw[i],
                       (t - t0) / (t1 - t0))
        return Pose(_orthonormal(_quat_matrix(q)), pos)


def _slerp(q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
    """Unit quaternion ``f`` of the way from ``q0`` to ``q1`` (x, y, z, w) on the shorter arc."""
    d = float(q0 @ q1)
    if d < 0:
        q1, d = -q1, -d
    if d > 1 - 1e-12:  # (nearly) the same orientation: the chord is the arc
        q = q0 + f * (q1 - q0)
    else:
        theta = np.arccos(d)
        s = np.sin(theta)
        q = np.sin((1 - f) * theta) / s * q0 + np.sin(f * theta) / s * q1
    return q / np.linalg.norm(q)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _orthonormal(R: np.ndarray) -> np.ndarray:
    """Re-orthonormalise a rotation matrix (SVD) so that :class:`Pose`'s check holds exactly
    after float rounding."""
    u, _, vt = np.linalg.svd(R)
    return u @ vt
