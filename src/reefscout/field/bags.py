"""Posed RGB-D frames from ROS bags: ROS 1 ``.bag``, ROS 2 folders (``.db3`` or ``.mcap``
storage), read through ``rosbags``' :class:`~rosbags.highlevel.AnyReader` (no ROS install).

What is read (topics auto-detected by message type where there is one candidate, else chosen by
option; an error lists what the bag holds):

* images: ``sensor_msgs/Image`` or ``CompressedImage`` (:mod:`reefscout.field.ros_images`);
* depth: a ``sensor_msgs/Image`` in 32FC1 (m) or 16UC1 (mm), a z-depth by REP 118 (converted
  to range along each ray, :meth:`~reefscout.camera.CameraIntrinsics.z_to_range`; ``depth_kind=
  "range"`` if it already is one), matched to the image with the nearest header stamp within
  ``sync_s``; or, with no depth, an altitude (``sensor_msgs/Range``) and a flat sea floor;
* ``sensor_msgs/CameraInfo`` for intrinsics and distortion (undistorted with OpenCV), or
  ``hfov_deg`` for an ideal pinhole;
* poses: ``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped`` or ``PoseWithCovarianceStamped``,
  or the ``/tf`` + ``/tf_static`` tree to the image's frame, ENU or NED, with the body ->
  camera transform from ``/tf_static`` or ``mount``; optional ``sensor_msgs/NavSatFix`` fixes
  that place a survey navigated in metres on the globe
  (:mod:`reefscout.field.bag_navigation`).

Poses are interpolated to each image's header stamp (:class:`~reefscout.field.poses.PoseTrack`)
within ``tolerance_s``.  Images without a pose or a depth match are counted in
:attr:`BagSource.report` and skipped, never used with a guess.  The bag is streamed: one pass
over the navigation topics (small), one over the camera topics; images are decoded only when
they become frames.  World frame: the pose topics' (ENU by REP 103: x east, y north, z up).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import field_of_view, positive_int
from ..camera import CameraIntrinsics, Pose
from ..errors import ConfigError, CorruptFileError, InputError, MissingFileError
from ..frame import Frame
from .bag_direct import describe as describe_storage
from .bag_direct import messages as direct_messages
from .bag_navigation import (
    NAVSAT,
    POSE_TYPES,
    R_BODY_CAM_DOWN,
    TF,
    BagNavigation,
    unstamped_note,
)
from .camera_model import CameraModel, posed_frame
from .geo import GeoFrame
from .records import FrameRecord, UndecodableMessage
from .ros_images import (
    decode_compressed,
    decode_depth,
    decode_image,
    header_of,
    is_depth_encoding,
)
from .unpack import unpacked_bag

__all__ = ["R_BODY_CAM_DOWN", "BagSource", "ReadReport", "open_bag", "split_bag_files"]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
INFO = "sensor_msgs/msg/CameraInfo"
RANGE = "sensor_msgs/msg/Range"


@dataclass
class ReadReport:
    """Counts of what a reader saw, used and skipped (and why)."""

    images: int = 0
    frames: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    t0_s: float | None = None

    def skip(self, why: str, note: str | None = None) -> None:
        """Count one thing skipped for ``why``; ``note`` says which (the first 20 kept)."""
        self.skipped[why] = self.skipped.get(why, 0) + 1
        if note is not None and len(self.notes) < 20:
            self.notes.append(note)

    def unframe(self, why: str, note: str | None = None) -> None:
        """A placed frame that could not be decoded after all: a skip, no longer a frame."""
        self.frames -= 1
        self.skip(why, note)

    def summary(self) -> str:
        s = f"{self.frames} frames from {self.images} images"
        if self.skipped:
            s += "; skipped: " + ", ".join(f"{n} {why}" for why, n in sorted(self.skipped.items()))
        return s

    def to_dict(self) -> dict[str, Any]:
        return {"images": self.images, "frames": self.frames, "skipped": dict(self.skipped),
                "notes": list(self.notes), "t0_s": self.t0_s}


def split_bag_files(path: str | Path) -> list[Path]:
    """The ROS 1 ``.bag`` files of a folder that holds a recording split into several
    (``rosbag record --split``: ``dive_0.bag``, ``dive_1.bag``, ...), in name order; empty for
    any other path (a ROS 2 bag folder has a ``metadata.yaml``)."""
    p = Path(path)
    if not p.is_dir() or (p / "metadata.yaml").exists():
        return []
    return sorted(f for f in p.iterdir() if f.suffix.lower() == ".bag" and f.is_file())


@contextmanager
def open_bag(path: str | Path) -> Iterator[Any]:
    """``with open_bag(path) as reader``: an open :class:`rosbags.highlevel.AnyReader`, with
    clear errors for a missing, truncated or corrupt bag.  ``path``: a ROS 1 ``.bag``, a ROS 2
    bag folder, or a folder of the ROS 1 bags of one split recording (read as one bag, their
    messages merged in time order)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    p = Path(path)
    if not p.exists():
        raise MissingFileError(f"bag {p} does not exist")
    if p.is_file() and p.suffix.lower() in (".db3", ".mcap") and (p.parent / "metadata.yaml"
                                                                  ).exists():
        p = p.parent  # a ROS 2 bag's storage file: open its folder
    if p.is_file() and p.suffix.lower() != ".bag":
        raise InputError(f"{p} is not a ROS 1 .bag file; a ROS 2 bag is the folder holding "
                         "metadata.yaml and the .db3/.mcap storage")
    paths = split_bag_files(p) or [p]
    for f in paths:
        if f.is_file() and f.stat().st_size == 0:
            raise CorruptFileError(f"bag {f} is empty")
    reader = AnyReader(paths)
    try:
        reader.open()
    except (AnyReaderError, Exception) as exc:  # rosbags raises several types for bad files
        raise CorruptFileError(f"bag {p} could not be opened: {exc} (truncated or corrupt?)"
                               ) from None
    try:
        yield reader
    finally:
        reader.close()


def _header(payload, cdr: bool) -> tuple[float, str]:
    """:func:`header_of` on a payload's first bytes (on all of it where they are too few)."""
    try:
        return header_of(payload.head, cdr)
    except ValueError:
        if len(payload.head) == payload.size:
            raise
        return header_of(payload.read(), cdr)


def _guarded(messages: Iterator, path: Path, report: ReadReport | None = None,
             what: str = "") -> Iterator:
    """``messages`` with a storage error part-way (a truncated recording, a chunk that does
    not decompress) turned into a :class:`~reefscout.errors.CorruptFileError` that says how
    far the bag was read (``report``'s images) or what was being read (``what``)."""
    it = iter(messages)
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:
            where = (f"broke off after {report.images} images" if report is not None
                     else f"could not be read ({what})")
            raise CorruptFileError(f"bag {path} {where} ({exc.__class__.__name__}: {exc}); "
                                   "it is truncated or corrupt") from None
        yield item


class BagSource:
    """Frames of one camera from a ROS bag; iterate for :class:`~reefscout.frame.Frame`\\ s.

    Parameters
    ----------
    path : a ROS 1 ``.bag`` file or a ROS 2 bag folder
    image_topic, depth_topic, info_topic, pose_topic, altitude_topic : topic names (auto by
        message type when ``None``; ``pose_topic="/tf"`` for the transform tree)
    camera_frame : the camera's TF frame (default: the images' ``header.frame_id``)
    hfov_deg : horizontal field of view for an ideal pinhole when there is no CameraInfo
    depth_kind : ``"z"`` (REP 118 depth images) or ``"range"``
    mount : body -> camera when no static transform links them: ``"optical"`` or ``"down"``
    tolerance_s : largest gap to a navigation sample at which a pose is still interpolated
    sync_s : largest stamp difference between an image and its depth image
    stride : use every ``stride``-th image; max_frames : stop after this many frames
    resample : ``"nearest"`` to resample a depth image of another size onto the image
    """

    def __init__(self, path: str | Path, *, image_topic: str | None = None,
                 depth_topic: str | None = None, info_topic: str | None = None,
                 pose_topic: str | None = None, altitude_topic: str | None = None,
                 camera_frame: str | None = None, hfov_deg: float | None = None,
                 depth_kind: str = "z", mount: str = "optical", tolerance_s: float = 0.1,
                 sync_s: float = 0.02, stride: int = 1, max_frames: int | None = None,
                 resample: str | None = None, world_frame: str | None = None,
                 fix_topic: str | None = None) -> None:
        self.path = Path(path)
        if depth_kind not in ("z", "range"):
            raise ConfigError(f"depth_kind={depth_kind!r}; expected 'z' or 'range'")
        if world_frame not in (None, "enu", "ned"):
            raise ConfigError(f"world_frame={world_frame!r}; expected 'enu' or 'ned' (or None: "
                              "NED where the poses' frame ends in _ned, else ENU)")
        self.world_frame = world_frame
        if mount not in ("optical", "down"):
            raise ConfigError(f"mount={mount!r}; expected 'optical' or 'down'")
        stride = positive_int(stride, "stride")
        if max_frames is not None:
            max_frames = positive_int(max_frames, "max_frames")
        self.depth_kind, self.mount = depth_kind, mount
        self.tolerance_s, self.sync_s = float(tolerance_s), float(sync_s)
        self.stride, self.max_frames = stride, max_frames
        if hfov_deg is not None:  # checked now, not at the first frame's intrinsics
            hfov_deg = field_of_view(hfov_deg)
        self.hfov_deg, self.resample = hfov_deg, resample
        self.camera_frame = camera_frame
        self.geo = GeoFrame.local()
        self.report = ReadReport()
        # a bag compressed file by file: decompressed once, here, not at every opening
        self._unpacked = unpacked_bag(self.path)
        self._bag_path = Path(self._unpacked.name) if self._unpacked else self.path
        with open_bag(self._bag_path) as reader:
            self.topic_types = {c.topic: c.msgtype for c in reader.connections}
            self.topic_counts = {t: i.msgcount for t, i in reader.topics.items()}
            self.image_topic = self._choose(image_topic, (IMAGE, COMPRESSED), "image",
                                            reader, want_depth=False)
            self.depth_topic = self._choose(depth_topic, (IMAGE, COMPRESSED), "depth", reader,
                                            want_depth=True, required=False)
            self.info_topic = self._choose(info_topic, (INFO,), "camera info", reader,
                                           required=False, near=self.image_topic)
            if pose_topic is None and not self._of_types(POSE_TYPES) and TF in \
                    self.topic_types.values():
                pose_topic = "/tf"
            self.pose_topic = pose_topic if pose_topic == "/tf" else self._choose(
                pose_topic, POSE_TYPES, "pose", reader)
            self.fix_topic = self._choose(fix_topic, (NAVSAT,), "fix", reader, required=False)
            self.altitude_topic = None
            if self.depth_topic is None:
                self.altitude_topic = self._choose(altitude_topic, (RANGE,), "altitude", reader,
                                                   required=False)
                if self.altitude_topic is None:
                    raise InputError(
                        f"{self.path} has no depth image topic and no altitude "
                        "(sensor_msgs/Range) topic; expected one of them for range"
                        + self._holds())
            if self.info_topic is None and hfov_deg is None:
                raise InputError(f"{self.path} has no sensor_msgs/CameraInfo topic and no "
                                 "hfov_deg was given; expected one of them for the camera "
                                 "intrinsics (--hfov on the command line)" + self._holds())
            self._camera = None
            if self.info_topic is not None:  # intrinsics are taken as constant over the bag
                self._camera = CameraModel.from_camera_info(self._first(reader, self.info_topic))
            self._read_navigation(reader)

    # -- topics -------------------------------------------------------------------------------
    def _holds(self) -> str:
        lines = [f"  {t}  {ty}  ({self.topic_counts.get(t, 0)} messages)"
                 for t, ty in sorted(self.topic_types.items())]
        return "; the bag holds:\n" + "\n".join(lines)

    def _of_types(self, types: tuple[str, ...]) -> list[str]:
        return sorted(t for t, ty in self.topic_types.items() if ty in types)

    def _first(self, reader, topic: str) -> Any:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in _guarded(direct_messages(reader, conns), self.path,
                                     what=f"the first {topic} message"):
            return reader.deserialize(raw, conn.msgtype)
        return None

    def _is_depth_topic(self, reader, topic: str) -> bool:
        ty = self.topic_types[topic]
        if ty == COMPRESSED:
            msg = self._first(reader, topic)
            return msg is not None and "compresseddepth" in str(msg.format).lower()
        msg = self._first(reader, topic)
        return msg is not None and is_depth_encoding(str(msg.encoding))

    def _choose(self, given: str | None, types: tuple[str, ...], what: str, reader, *,
                required: bool = True, want_depth: bool | None = None,
                near: str | None = None) -> str | None:
        if given is not None:
            if given not in self.topic_types:
                raise InputError(f"{what} topic {given!r} is not in {self.path}" + self._holds())
            if self.topic_types[given] not in types:
                raise InputError(f"{what} topic {given!r} is {self.topic_types[given]}; "
                                 f"expected {' or '.join(types)}")
            return given
        cands = [t for t in self._of_types(types) if self.topic_counts.get(t, 0) > 0]
        if want_depth is not None:
            cands = [t for t in cands if self._is_depth_topic(reader, t) == want_depth]
        if near is not None and len(cands) > 1:  # the camera info beside the image topic
            ns = near.rsplit("/", 1)[0]
            same = [t for t in cands if t.rsplit("/", 1)[0] == ns]
            cands = same or cands
        if len(cands) == 1:
            return cands[0]
        if not cands:
            if required:
                raise InputError(f"{self.path} has no {what} topic ({' or '.join(types)})"
                                 + self._holds())
            return None
        raise InputError(f"{self.path} has several {what} topics ({', '.join(cands)}); choose "
                         f"one by option (--{what.replace(' ', '-')}-topic)")

    # -- navigation ---------------------------------------------------------------------------
    def _read_navigation(self, reader) -> None:
        """Read the pose (and altitude, and fix) topics once: they are small beside the
        images (:class:`~reefscout.field.bag_navigation.BagNavigation`)."""
        want = {self.pose_topic, "/tf_static"} | ({"/tf"} if self.pose_topic == "/tf" else set())
        want |= {t for t in (self.altitude_topic, self.fix_topic) if t}
        conns = [c for c in reader.connections if c.topic in want]
        self._nav = BagNavigation(
            _guarded(direct_messages(reader, conns), self.path,
                     what="the navigation: " + ", ".join(sorted(want))),
            reader.deserialize, pose_topic=self.pose_topic, altitude_topic=self.altitude_topic,
            fix_topic=self.fix_topic, world_frame=self.world_frame, mount=self.mount,
            tolerance_s=self.tolerance_s, notes=self.report.notes)
        self.geo = self._nav.geo

    def camera_pose(self, t: float, camera_frame: str) -> Pose | None:
        """Camera -> world at ``t``, or ``None`` outside the navigation's tolerance."""
        return self._nav.camera_pose(t, camera_frame)

    # -- frames -------------------------------------------------------------------------------
    def info(self) -> dict[str, Any]:
        """Topics, counts, rates and the time span (for ``reefscout survey info``)."""
        with open_bag(self._bag_path) as reader:
            span = (reader.start_time * 1e-9, reader.end_time * 1e-9)
            storage = describe_storage(reader)
        if self._unpacked is not None:
            storage += " (compressed file by file: decompressed once, to a temporary copy)"
        topics = {}
        for t, ty in sorted(self.topic_types.items()):
            n = self.topic_counts.get(t, 0)
            dur = max(span[1] - span[0], 1e-9)
            topics[t] = {"type": ty, "messages": n, "rate_hz": round(n / dur, 3)}
        nav = self._nav.track
        extent = None
        if nav is not None:
            lo, hi = nav.positions_m.min(0), nav.positions_m.max(0)
            extent = {"x_m": [float(lo[0]), float(hi[0])], "y_m": [float(lo[1]), float(hi[1])],
                      "z_m": [float(lo[2]), float(hi[2])]}
        return {"source": str(self.path), "kind": "ROS bag", "storage": storage,
                "start_s": span[0], "end_s": span[1],
                "duration_s": span[1] - span[0], "topics": topics,
                "chosen": {"image": self.image_topic, "depth": self.depth_topic,
                           "camera_info": self.info_topic, "pose": self.pose_topic,
                           "altitude": self.altitude_topic, "fix": self.fix_topic},
                "extent": extent, "notes": list(self.report.notes)}

    def positions_m(self) -> np.ndarray:
        """``(N, 3)`` navigation positions (m), for the survey's extent."""
        try:
            return self._nav.positions_m()
        except InputError as exc:
            raise InputError(f"{self.path}: {exc}") from None

    def __len__(self) -> int:
        """Images on the image topic after ``stride`` (an upper bound on the frames)."""
        n = -(-self.topic_counts.get(self.image_topic, 0) // self.stride)
        return n if self.max_frames is None else min(n, int(self.max_frames))

    def __iter__(self) -> Iterator[Frame]:
        """Decoded frames: :meth:`records`, each decoded (a payload that cannot be
        deserialised is counted in :attr:`report` and skipped)."""
        for rec in self.records():
            try:
                yield rec.frame()
            except UndecodableMessage as exc:
                self.report.unframe("undecodable messages", str(exc))

    def records(self) -> Iterator[FrameRecord]:
        """The bag's images, placed (stamp, pose, matched depth) and not decoded: each
        :class:`~reefscout.field.records.FrameRecord` keeps its serialised messages and
        decodes them in :meth:`~reefscout.field.records.FrameRecord.frame`.  Only the image
        and depth topics are read, and of each message only its header."""
        self.report = ReadReport(notes=list(self.report.notes))
        with open_bag(self._bag_path) as reader:
            topics = {self.image_topic, self.depth_topic} - {None}
            conns = [c for c in reader.connections if c.topic in topics]
            cdr = bool(reader.is2)
            # the bag's own type store (a closed reader empties its own): records decode later
            store = reader.typestore
            des = store.deserialize_cdr if cdr else store.deserialize_ros1
            unstamped: dict[str, int] = {}  # topic -> messages with a zero header stamp
            try:
                yield from self._placed(reader, conns, cdr, des, unstamped)
            finally:
                for topic, n in sorted(unstamped.items()):
                    self.report.notes.append(unstamped_note(topic, n))

    def _placed(self, reader, conns, cdr: bool, des, unstamped: dict[str, int]
                ) -> Iterator[FrameRecord]:
        """:meth:`records`' pass over the image and depth topics."""
        pending: list[tuple[float, tuple, str]] = []  # images waiting for their depth
        depths: list[tuple[float, tuple]] = []
        n_img = 0
        last_t = -np.inf
        for conn, t_ns, raw in _guarded(direct_messages(reader, conns, lazy=True),
                                        self.path, self.report):
            try:
                t, fid = _header(raw, cdr)
            except ValueError as exc:  # not even a header: a message no type can read
                self.report.skip("undecodable messages", f"{conn.topic}: {exc}")
                continue
            if t == 0.0:  # a driver that does not stamp: the recording time instead
                t = t_ns * 1e-9
                unstamped[conn.topic] = unstamped.get(conn.topic, 0) + 1
            if conn.topic == self.depth_topic:
                depths.append((t, (raw, conn.msgtype)))
            else:
                self.report.images += 1
                n_img += 1
                if (n_img - 1) % self.stride:
                    continue
                if t < last_t:
                    self.report.skip("images stamped before the previous one")
                    continue
                if t == last_t:
                    self.report.skip("images with a duplicate stamp")
                    continue
                last_t = t
                pending.append((t, (raw, conn.msgtype), fid.strip("/")))
            for out in self._ready(pending, depths, des, final=False):
                yield out
                if self.max_frames is not None and self.report.frames >= self.max_frames:
                    return
        for out in self._ready(pending, depths, des, final=True):
            yield out
            if self.max_frames is not None and self.report.frames >= self.max_frames:
                return

    def _ready(self, pending: list, depths: list, des, *, final: bool
               ) -> Iterator[FrameRecord]:
        """Records for the pending images whose depth is matched (or can no longer be)."""
        newest = depths[-1][0] if depths else -np.inf
        while pending:
            t, img, fid = pending[0]
            depth = None
            if self.depth_topic is not None:
                if depths:
                    j = int(np.argmin([abs(d[0] - t) for d in depths]))
                    if abs(depths[j][0] - t) <= self.sync_s:
                        depth = depths[j][1]
                if depth is None and not final and newest <= t + self.sync_s:
                    return  # its depth may still come
            pending.pop(0)
            # depth images far older than what is pending can no longer match: drop them
            horizon = (pending[0][0] if pending else t) - self.sync_s
            while depths and depths[0][0] < horizon and len(depths) > 1:
                depths.pop(0)
            if self.depth_topic is not None and depth is None:
                self.report.skip("images without a depth image within sync_s")
                continue
            rec = self._record(t, img, fid, depth, des)
            if rec is not None:
                self.report.frames += 1
                yield rec

    def _record(self, t: float, img: tuple, fid: str, depth: tuple | None, des
                ) -> FrameRecord | None:
        """Place one image (pose, and altitude where there is no depth), or count why not."""
        pose = self.camera_pose(t, self.camera_frame or fid)
        if pose is None:
            self.report.skip("images without a pose within tolerance_s")
            return None
        altitude = None
        if depth is None:
            altitude = self._nav.altitude_at(t)
            if altitude is None:
                self.report.skip("images without an altitude within tolerance_s")
                return None
        if self.report.t0_s is None:
            self.report.t0_s = t
        ts = t - self.report.t0_s
        camera = self._camera
        return FrameRecord(ts, pose, camera.intrinsics if camera is not None else None,
                           f"{self.image_topic} @ {t:.6f}",
                           functools.partial(self._decode, t, ts, img, depth, des, pose, camera,
                                             altitude))

    def _decode(self, t: float, ts: float, img: tuple, depth: tuple | None, des, pose: Pose,
                camera: CameraModel | None, altitude: float | None) -> Frame:
        try:
            raw = img[0].read(), (depth[0].read() if depth is not None else None)
        except OSError as exc:  # a chunk that fails its checks, or a bag changed since
            raise CorruptFileError(f"{self.path}: the {self.image_topic} message at {t:.3f} s "
                                   f"could not be read ({exc}): the bag is corrupt, or was "
                                   "changed after it was opened") from None
        try:
            msg = des(raw[0], img[1])
            dmsg = des(raw[1], depth[1]) if depth is not None else None
        except Exception as exc:  # a message the type system cannot read
            raise UndecodableMessage(f"{self.image_topic} at {t:.3f} s: {exc}") from None
        rgb = decode_compressed(msg) if hasattr(msg, "format") else decode_image(msg)
        if camera is None:
            h, w = rgb.shape[:2]
            camera = CameraModel.pinhole(CameraIntrinsics.from_fov(w, h, self.hfov_deg))
        if rgb.shape[:2] != camera.intrinsics.shape:
            raise CorruptFileError(f"image at {t:.3f} s is {rgb.shape[:2]} but CameraInfo is for "
                                   f"{camera.intrinsics.shape}")
        d = None
        if dmsg is not None:
            d = decode_compressed(dmsg, depth=True) if hasattr(dmsg, "format") \
                else decode_depth(dmsg)
            if d.shape != rgb.shape[:2] and self.resample is None:
                raise InputError(f"depth image is {d.shape} but the image is {rgb.shape[:2]}; "
                                 "expected registered depth (or resample='nearest', "
                                 "--resample nearest)")
        return posed_frame(camera, rgb, d, pose, ts, depth_kind=self.depth_kind,
                           resample=self.resample, altitude_m=altitude)
