"""A bag's navigation, read once: where the camera was at any image stamp.

:class:`BagNavigation` takes the messages of the pose topic (``nav_msgs/Odometry``,
``geometry_msgs/PoseStamped`` or ``PoseWithCovarianceStamped``) or of ``/tf``, with
``/tf_static``, an optional altitude (``sensor_msgs/Range``) and optional GNSS fixes
(``sensor_msgs/NavSatFix``), and gives the camera -> world pose at a stamp
(:meth:`~BagNavigation.camera_pose`, interpolated by :class:`~reefscout.field.poses.PoseTrack`
within a tolerance), the altitude there, and the survey's geographic frame.

Frames: the world is the pose topic's, ENU by REP 103, or NED where the poses' frame (or the
TF tree's root) ends in ``_ned``, as REP 103 names such frames, or with ``world_frame="ned"``:
NED poses are turned into ENU (``x_e = y_n``, ``y_e = x_n``, ``z_e = -z_n``), and a NED
world's body is taken as FRD (x forward, y right, z down).  The body -> camera transform comes
from ``/tf_static`` when it links the two frames, else from ``mount``: ``"optical"`` (the pose
is the camera's optical frame) or ``"down"`` (the body's camera looks straight down, image top
forward).  :class:`~reefscout.field.bags.BagSource` reads the messages and owns the report.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from ..camera import Pose
from ..errors import CorruptFileError, InputError
from .geo import GeoFrame
from .poses import PoseTrack

__all__ = ["FIX_RMS_M", "R_BODY_CAM_DOWN", "BagNavigation", "stamp_of", "unstamped_note"]

ODOM = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
POSE_TYPES = (ODOM, POSE, POSE_COV)
NAVSAT = "sensor_msgs/msg/NavSatFix"
#: largest RMS misfit (m) of the navigation to its GNSS fixes, up to a shift, to be placed by them
FIX_RMS_M = 10.0

# body (REP 103: x forward, y left, z up) -> camera looking down, image top forward
R_BODY_CAM_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# NED -> ENU (a rotation: x and y swapped, z flipped), and FLU -> FRD body axes
_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def stamp_of(msg: Any) -> float:
    """A message's ``header.stamp`` in seconds."""
    st = msg.header.stamp
    return float(st.sec) + 1e-9 * float(st.nanosec)


def unstamped_note(topic: str, n: int) -> str:
    """The report's note on ``n`` messages of ``topic`` whose header stamp was zero."""
    return (f"{topic}: {n} messages with no header stamp (0); their recording time used "
            "instead")


def _pose_of(p: Any) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([p.position.x, p.position.y, p.position.z], dtype=np.float64),
            np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w],
                     dtype=np.float64))


def _tf_of(t: Any) -> tuple[np.ndarray, np.ndarray]:
    tr, q = t.transform.translation, t.transform.rotation
    return (np.array([tr.x, tr.y, tr.z], dtype=np.float64),
            np.array([q.x, q.y, q.z, q.w], dtype=np.float64))


def _as_pose(pos: np.ndarray, q: np.ndarray) -> Pose:
    from scipy.spatial.transform import Rotation

    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9 or not np.all(np.isfinite(pos)):
        raise CorruptFileError("a static transform has NaN or a zero quaternion")
    R = Rotation.from_quat(q / n).as_matrix()
    u, _, vt = np.linalg.svd(R)
    return Pose(u @ vt, pos)


def _ned_to_enu_quat(q: np.ndarray) -> np.ndarray:
    """``(x, y, z, w)`` of a body's orientation in a NED world -> in ENU (the world side
    only: the body's own axes are kept)."""
    from scipy.spatial.transform import Rotation

    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n == 0.0:
        return q  # (not a rotation: the pose track drops and counts it)
    return Rotation.from_matrix(_NED_ENU @ Rotation.from_quat(q / n).as_matrix()).as_quat()


class BagNavigation:
    """The navigation of a bag: ``messages`` ``(connection, t_ns, raw)`` of ``pose_topic``
    (or ``"/tf"``), ``/tf_static`` and the optional ``altitude_topic`` and ``fix_topic``,
    deserialised by ``deserialize(raw, msgtype)``; notes go to ``notes`` (the reader's
    report).  ``tolerance_s``: the largest gap to a sample for an interpolated pose or
    altitude.  Raises :class:`~reefscout.errors.InputError` for a pose or altitude topic
    without messages.

    Attributes: ``geo`` (:class:`~reefscout.field.geo.GeoFrame`: placed by the fixes, else
    local), ``ned`` (whether the poses were NED), ``track`` (the pose topic's
    :class:`~reefscout.field.poses.PoseTrack`, ``None`` with ``/tf``)."""

    def __init__(self, messages: Iterable[tuple[Any, int, Any]],
                 deserialize: Callable[[Any, str], Any], *, pose_topic: str,
                 altitude_topic: str | None = None, fix_topic: str | None = None,
                 world_frame: str | None = None, mount: str = "optical",
                 tolerance_s: float = 0.1, notes: list[str] | None = None) -> None:
        self.pose_topic, self.altitude_topic = pose_topic, altitude_topic
        self.fix_topic = fix_topic
        self.mount, self.tolerance_s = mount, float(tolerance_s)
        self.notes = [] if notes is None else notes
        self.geo = GeoFrame.local()
        static: dict[str, tuple[str, Pose]] = {}
        dyn: dict[str, tuple[str, list]] = {}
        samples: list[tuple[float, np.ndarray, np.ndarray]] = []
        alt: list[tuple[float, float]] = []
        fixes: list[tuple[float, float, float]] = []
        self._body_frame = None
        world = None  # the pose messages' frame
        unstamped: dict[str, int] = {}

        def stamp(m: Any, topic: str, t_ns: int) -> float:  # (0: the recording time)
            s = stamp_of(m)
            if s == 0.0:
                unstamped[topic] = unstamped.get(topic, 0) + 1
                return t_ns * 1e-9
            return s

        for conn, t_ns, raw in messages:
            msg = deserialize(raw, conn.msgtype)
            if conn.msgtype == TF:
                for t in msg.transforms:
                    pos, q = _tf_of(t)
                    child, parent = t.child_frame_id.strip("/"), t.header.frame_id.strip("/")
                    if conn.topic == "/tf_static":
                        static[child] = (parent, _as_pose(pos, q))
                    elif conn.topic == "/tf":
                        dyn.setdefault(child, (parent, []))[1].append(
                            (stamp(t, "/tf", t_ns), pos, q))
            elif conn.topic == altitude_topic:
                alt.append((stamp(msg, conn.topic, t_ns), float(msg.range)))
            elif conn.topic == fix_topic:  # (status -1: no fix)
                la, lo = float(msg.latitude), float(msg.longitude)
                if msg.status.status >= 0 and abs(la) <= 90.0 and abs(lo) <= 180.0:
                    fixes.append((stamp(msg, conn.topic, t_ns), la, lo))  # (NaN fails too)
            else:
                p = msg.pose.pose if conn.msgtype in (ODOM, POSE_COV) else msg.pose
                pos, q = _pose_of(p)
                samples.append((stamp(msg, conn.topic, t_ns), pos, q))
                world = world or msg.header.frame_id.strip("/")
                if conn.msgtype == ODOM and msg.child_frame_id:
                    self._body_frame = msg.child_frame_id.strip("/")
        self.notes.extend(unstamped_note(t, n) for t, n in sorted(unstamped.items()))
        self._static = static
        self._tf_tracks = {c: (par, self._track(v, f"/tf {par} -> {c}"))
                           for c, (par, v) in dyn.items()}
        if pose_topic == "/tf":  # the tree's roots: parents that are no one's child
            kids = set(static) | set(self._tf_tracks)
            roots = {par for par, _ in [*static.values(), *self._tf_tracks.values()]} - kids
            world = next(iter(sorted(roots)), None)
        self.ned = world_frame == "ned" or (
            world_frame is None and bool(world) and world.lower().endswith("_ned"))
        if self.ned:
            self.notes.append(f"poses in a NED world ({world or 'world_frame=ned'}): turned "
                              "into ENU, the body taken as FRD")
        self.track = None
        if pose_topic != "/tf":
            if not samples:
                raise InputError(f"pose topic {pose_topic} has no messages")
            if self.ned:
                samples = [(t, _NED_ENU @ pos, _ned_to_enu_quat(q)) for t, pos, q in samples]
            self.track = self._track(samples, pose_topic)
        self._alt = None
        if altitude_topic:
            if not alt:
                raise InputError(f"altitude topic {altitude_topic} has no messages")
            a = np.array(alt)
            self._alt = a[np.argsort(a[:, 0], kind="stable")]
        if fix_topic:
            self._georeference(fixes)

    def _georeference(self, fixes: list[tuple[float, float, float]]) -> None:
        """The survey's geographic frame from its GNSS fixes (a vehicle's at the surface, or a
        USBL's): each fix paired with the navigation's position at its stamp, the local frame
        placed by their median offset (:meth:`~reefscout.field.geo.GeoFrame.from_fixes`).
        Not used, and said so in the notes, when no fix pairs with the navigation or the
        misfit's RMS exceeds :data:`FIX_RMS_M` (a navigation frame rotated from east/north,
        or drifting)."""
        name = self.fix_topic
        if self.track is None:
            self.notes.append(f"{name}: fixes are used with a pose topic, not /tf; not "
                              "georeferenced (give --origin)")
            return
        pairs = [(la, lo, p.translation[:2]) for t, la, lo in fixes
                 if (p := self.track.at(t)) is not None]
        if not pairs:
            self.notes.append(f"{name}: no fix ({len(fixes)} usable) within "
                              f"{self.tolerance_s} s of the navigation; not georeferenced "
                              "(give --origin)")
            return
        geo, rms = GeoFrame.from_fixes([p[0] for p in pairs], [p[1] for p in pairs],
                                       np.stack([p[2] for p in pairs]))
        if rms > FIX_RMS_M:
            self.notes.append(f"{name}: the navigation fits its {len(pairs)} fixes only to "
                              f"{rms:.1f} m RMS up to a shift (a frame not aligned east/north, "
                              "or drifting); not georeferenced (give --origin)")
            return
        self.geo = geo
        self.notes.append(f"georeferenced from {name}: {len(pairs)} fixes, misfit {rms:.2f} m "
                          f"RMS, {geo.crs}")

    def _track(self, samples: list, name: str) -> PoseTrack:
        t = np.array([s[0] for s in samples])
        tr = PoseTrack(t, np.stack([s[1] for s in samples]), np.stack([s[2] for s in samples]),
                       tolerance_s=self.tolerance_s, name=name)
        if tr.report.duplicates:
            self.notes.append(f"{name}: {tr.report.duplicates} samples with a duplicate stamp "
                              "dropped (the first kept)")
        if tr.report.non_finite:
            self.notes.append(f"{name}: {tr.report.non_finite} samples with NaN/inf dropped")
        return tr

    def _chain(self, frame: str, t: float, stop: str | None = None) -> Pose | None:
        """Transform ``frame`` -> root of the TF tree (or -> ``stop``) at ``t``; ``None`` if a
        dynamic link has no sample near ``t``."""
        T = Pose()
        seen = set()
        while frame != stop and frame not in seen:
            seen.add(frame)
            if frame in self._static:
                parent, P = self._static[frame]
            elif frame in self._tf_tracks:
                parent, tr = self._tf_tracks[frame]
                P = tr.at(t)
                if P is None:
                    return None
            else:
                break
            T = P @ T
            frame = parent
        if stop is not None and frame != stop:
            return None
        return T

    def _links(self, child: str, parent: str) -> bool:
        """Whether ``/tf_static`` links ``child`` up to ``parent``."""
        f, seen = child, set()
        while f in self._static and f not in seen:
            seen.add(f)
            f = self._static[f][0]
            if f == parent:
                return True
        return False

    def camera_pose(self, t: float, camera_frame: str) -> Pose | None:
        """Camera -> world (ENU) at ``t``, or ``None`` outside the navigation's tolerance."""
        if self.pose_topic == "/tf":
            if camera_frame not in self._static and camera_frame not in self._tf_tracks:
                known = sorted(set(self._static) | set(self._tf_tracks))
                raise InputError(f"the TF tree has no frame {camera_frame!r} (the images' "
                                 f"frame_id); frames: {known}; choose one with --camera-frame")
            T = self._chain(camera_frame, t)
            return Pose(_NED_ENU, np.zeros(3)) @ T if self.ned and T is not None else T
        body = self.track.at(t)
        if body is None:
            return None
        if self._body_frame and camera_frame and self._links(camera_frame, self._body_frame):
            return body @ self._chain(camera_frame, t, stop=self._body_frame)
        if self.mount == "down":  # (a NED world's body is FRD: y and z flipped)
            R = _FLU_FRD @ R_BODY_CAM_DOWN if self.ned else R_BODY_CAM_DOWN
            return body @ Pose(R, np.zeros(3))
        return body

    def altitude_at(self, t: float) -> float | None:
        """The altitude (m) interpolated to ``t``, or ``None`` without a sample within
        ``tolerance_s`` (or a non-positive one)."""
        a = self._alt
        if t < a[0, 0] - self.tolerance_s or t > a[-1, 0] + self.tolerance_s:
            return None
        i = int(np.searchsorted(a[:, 0], t))
        near = min(abs(a[min(i, len(a) - 1), 0] - t), abs(a[max(i - 1, 0), 0] - t))
        if near > self.tolerance_s:
            return None
        h = float(np.interp(t, a[:, 0], a[:, 1]))
        if not np.isfinite(h) or h <= 0:
            return None
        return h

    def positions_m(self) -> np.ndarray:
        """``(N, 3)`` navigation positions (m, ENU), for the survey's extent."""
        if self.track is not None:
            return self.track.positions_m
        tracks = [tr.positions_m for _, tr in self._tf_tracks.values()]
        if not tracks:
            raise InputError("the TF tree has no moving frame; expected the vehicle's pose on "
                             "/tf")
        return np.concatenate(tracks)
