"""Surveys and missions in Foxglove: an MCAP file with Foxglove schemas, or a live WebSocket.

:class:`FoxgloveLog` writes through ``foxglove-sdk`` on its own :class:`foxglove.Context`, to
an MCAP file (``path``), to a WebSocket server (``port``, loopback by default), or both.
Channels (all in the ``map`` frame, x east, y north, metres):

==================  =====================  =================================================
topic               schema                 what
==================  =====================  =================================================
``/camera/raw``     ``foxglove.CompressedImage`` each frame as measured (JPEG)
``/camera/color``   ``foxglove.CompressedImage`` each frame after DeepSeeColor (when given)
``/camera/pose``    ``foxglove.PoseInFrame`` the camera pose
``/tf``             ``foxglove.FrameTransforms`` ``map`` -> ``camera``
``/map/topics``     ``foxglove.Grid``      the semantic map: ``topic`` (uint8, 255 unseen)
                                           and ``reward`` (float32) per cell
``/mission/path``   ``foxglove.SceneUpdate`` the path flown (a line)
``/mission/plan``   ``foxglove.SceneUpdate`` the current plan (a line)
``/mission/queries`` ``foxglove.SceneUpdate`` queries (spheres: gold interesting, blue not,
                                           white unanswered)
==================  =====================  =================================================
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..camera import Pose
from ..errors import ConfigError
from ..grid import GridSpec

__all__ = ["TOPICS", "FoxgloveLog"]

TOPICS = ("/camera/raw", "/camera/color", "/camera/pose", "/tf", "/map/topics",
          "/mission/path", "/mission/plan", "/mission/queries")


def _ns(t_s: float) -> int:
    return round(float(t_s) * 1e9)


def check_port(port: Any, name: str = "port") -> int:
    """``port`` as a WebSocket port for :class:`FoxgloveLog` (0: any free one), else a
    :class:`ConfigError` naming ``name``."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port < 65536:
        raise ConfigError(f"{name} {port!r} is not a TCP port; expected 0-65535 (0: any free "
                          "one)")
    return port


class FoxgloveLog:
    """Log frames, maps and missions for Foxglove (use as a context manager).

    path : an ``.mcap`` file to write (temporary name, renamed on :meth:`close`), or None
    port : serve the same channels on a Foxglove WebSocket at ``host:port``, or None
    t0_s : added to the times given (seconds), so that logs carry real clock stamps
    image_width : images wider than this are downscaled for the log (px; None keeps them)
    jpeg_quality : JPEG quality of the logged images
    """

    def __init__(self, path: str | Path | None = None, *, port: int | None = None,
                 host: str = "127.0.0.1", t0_s: float = 0.0, name: str = "reefscout",
                 image_width: int | None = 640, jpeg_quality: int = 85) -> None:
        if port is not None:
            check_port(port)
        import foxglove
        from foxglove import channels as ch

        self.t0_s = float(t0_s)
        self.image_width, self.jpeg_quality = image_width, int(jpeg_quality)
        self.ctx = foxglove.Context()
        self.path = None if path is None else Path(path)
        self._writer = self._server = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = self.path.with_name(f".{self.path.name}.partial")
            if self._tmp.exists():
                self._tmp.unlink()
            self._writer = foxglove.open_mcap(self._tmp, context=self.ctx)
        self.raw = ch.CompressedImageChannel("/camera/raw", context=self.ctx)
        self.color = ch.CompressedImageChannel("/camera/color", context=self.ctx)
        self.pose = ch.PoseInFrameChannel("/camera/pose", context=self.ctx)
        self.tf = ch.FrameTransformsChannel("/tf", context=self.ctx)
        self.grid = ch.GridChannel("/map/topics", context=self.ctx)
        self.path_ch = ch.SceneUpdateChannel("/mission/path", context=self.ctx)
        self.plan = ch.SceneUpdateChannel("/mission/plan", context=self.ctx)
        self.queries = ch.SceneUpdateChannel("/mission/queries", context=self.ctx)
        if port is not None:
            self._server = foxglove.start_server(name=name, host=host, port=int(port),
                                                 context=self.ctx)

    @property
    def port(self) -> int | None:
        return None if self._server is None else self._server.port

    # -- messages -----------------------------------------------------------------------------
    def _stamp(self, t_s: float):
        from foxglove.messages import Timestamp

        return Timestamp.from_epoch_secs(self.t0_s + float(t_s))

    @staticmethod
    def _pose_msg(pose: Pose):
        from foxglove.messages import Pose as FPose
        from foxglove.messages import Quaternion, Vector3

        q = Rotation.from_matrix(pose.rotation).as_quat()
        x, y, z = (float(v) for v in pose.translation)
        return FPose(position=Vector3(x=x, y=y, z=z),
                     orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                            w=float(q[3])))

    def _image(self, img: np.ndarray, t_s: float):
        import cv2
        from foxglove.messages import CompressedImage

        u8 = np.clip(np.round(np.asarray(img) * 255), 0, 255).astype(np.uint8)
        if self.image_width is not None and u8.shape[1] > self.image_width:
            f = self.image_width / u8.shape[1]
            u8 = cv2.resize(u8, (self.image_width, max(1, round(u8.shape[0] * f))),
                            interpolation=cv2.INTER_AREA)
        _ok, buf = cv2.imencode(".jpg", cv2.cvtColor(u8, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        return CompressedImage(timestamp=self._stamp(t_s), frame_id="camera",
                               data=buf.tobytes(), format="jpeg")

    def log_frame(self, frame, corrected: np.ndarray | None = None) -> None:
        """A :class:`~reefscout.frame.Frame` (image, pose) and optionally its corrected image."""
        from foxglove.messages import FrameTransform, FrameTransforms, PoseInFrame, Vector3

        t, ns = frame.timestamp_s, _ns(self.t0_s + frame.timestamp_s)
        self.raw.log(self._image(frame.image, t), log_time=ns)
        if corrected is not None:
            self.color.log(self._image(corrected, t), log_time=ns)
        if frame.pose is not None:
            from foxglove.messages import Quaternion

            p = self._pose_msg(frame.pose)
            self.pose.log(PoseInFrame(timestamp=self._stamp(t), frame_id="map", pose=p),
                          log_time=ns)
            q = Rotation.from_matrix(frame.pose.rotation).as_quat()
            x, y, z = (float(v) for v in frame.pose.translation)
            self.tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=self._stamp(t), parent_frame_id="map", child_frame_id="camera",
                translation=Vector3(x=x, y=y, z=z),
                rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                    w=float(q[3])))]), log_time=ns)

    def log_map(self, grid: GridSpec, labels: np.ndarray, t_s: float,
                reward: np.ndarray | None = None) -> None:
        """The semantic map (``labels (rows, cols)``, -1 unseen) and an optional reward map as
        one ``foxglove.Grid`` with fields ``topic`` and ``reward``."""
        from foxglove.messages import (
            Grid,
            PackedElementField,
            PackedElementFieldNumericType,
            Vector2,
            Vector3,
        )
        from foxglove.messages import Pose as FPose

        lab = np.asarray(labels)
        rew = np.zeros(grid.shape, np.float32) if reward is None else \
            np.asarray(reward, np.float32)
        rec = np.zeros(grid.shape, dtype=[("topic", "u1"), ("pad", "u1", 3),
                                          ("reward", "<f4")])
        rec["topic"] = np.where(lab < 0, 255, np.clip(lab, 0, 254)).astype(np.uint8)
        rec["reward"] = np.nan_to_num(rew)
        x0, y0 = grid.origin_xy
        msg = Grid(timestamp=self._stamp(t_s), frame_id="map",
                   pose=FPose(position=Vector3(x=x0, y=y0, z=0.0)),
                   column_count=grid.cols, cell_size=Vector2(x=grid.cell_m, y=grid.cell_m),
                   row_stride=grid.cols * 8, cell_stride=8,
                   fields=[PackedElementField(name="topic", offset=0,
                                              type=PackedElementFieldNumericType.Uint8),
                           PackedElementField(name="reward", offset=4,
                                              type=PackedElementFieldNumericType.Float32)],
                   data=rec.tobytes())
        self.grid.log(msg, log_time=_ns(self.t0_s + t_s))

    def _line(self, channel, entity: str, xyz: np.ndarray, t_s: float, rgba) -> None:
        from foxglove.messages import (
            Color,
            LinePrimitive,
            Point3,
            SceneEntity,
            SceneUpdate,
        )

        pts = [Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in xyz]
        ent = SceneEntity(timestamp=self._stamp(t_s), frame_id="map", id=entity,
                          lines=[LinePrimitive(thickness=0.1, points=pts,
                                               color=Color(r=rgba[0], g=rgba[1], b=rgba[2],
                                                           a=rgba[3]))])
        channel.log(SceneUpdate(entities=[ent]), log_time=_ns(self.t0_s + t_s))

    def log_path(self, xy: np.ndarray, t_s: float, z: float = 0.0, robot: int = 0) -> None:
        """The path flown so far, ``xy (N, 2)`` metres (entity ``path`` or ``path-ROBOT``)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self._line(self.path_ch, "path" if robot == 0 else f"path-{robot}",
                   np.column_stack([xy, np.full(len(xy), z)]), t_s, (0.9, 0.2, 0.2, 1.0))

    def log_plan(self, xy: np.ndarray, t_s: float, z: float = 0.0) -> None:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self._line(self.plan, "plan", np.column_stack([xy, np.full(len(xy), z)]), t_s,
                   (0.2, 0.8, 0.2, 1.0))

    def log_queries(self, xy: np.ndarray, labels, t_s: float, z: float = 0.0) -> None:
        """Query points ``xy (N, 2)`` with labels (1, 0 or None)."""
        from foxglove.messages import (
            Color,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            Vector3,
        )
        from foxglove.messages import Pose as FPose

        spheres = []
        for (x, y), lab in zip(np.asarray(xy).reshape(-1, 2), labels, strict=True):
            c = (1.0, 0.84, 0.0) if lab == 1 else (0.2, 0.4, 1.0) if lab == 0 else (1, 1, 1)
            spheres.append(SpherePrimitive(pose=FPose(position=Vector3(x=float(x), y=float(y),
                                                                       z=z)),
                                           size=Vector3(x=0.6, y=0.6, z=0.6),
                                           color=Color(r=c[0], g=c[1], b=c[2], a=1.0)))
        ent = SceneEntity(timestamp=self._stamp(t_s), frame_id="map", id="queries",
                          spheres=spheres)
        self.queries.log(SceneUpdate(entities=[ent]), log_time=_ns(self.t0_s + t_s))

    # -- missions -----------------------------------------------------------------------------
    def observer(self, grid: GridSpec):
        """A mission ``observer`` (``make_mission(..., observer=...)``) that logs each plan
        (and its reward map) and the queries as they are sent and answered."""
        queries: dict[int, dict[str, Any]] = {}

        def on(event: dict[str, Any]) -> None:
            kind = event.get("type")
            if kind == "plan":
                cells = np.asarray(event["cells"]).reshape(-1, 2)
                if len(cells):
                    self.log_plan(grid.cell_to_world(cells), event["t"])
            elif kind in ("query", "label"):
                qid = event["id"]
                q = queries.setdefault(qid, {"cell": event["cell"], "label": None})
                if kind == "label":
                    q["label"] = event["label"]
                t = event.get("t", event.get("sent_s", 0.0))
                cells = np.array([v["cell"] for v in queries.values()])
                self.log_queries(grid.cell_to_world(cells), [v["label"] for v in
                                                             queries.values()], t)

        return on

    def close(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            os.replace(self._tmp, self.path)

    def __enter__(self) -> FoxgloveLog:
        return self

    def __exit__(self, exc_type, *exc: object) -> None:
        if exc_type is not None and self._writer is not None:  # no partial file taken whole
            self._writer.close()
            self._writer = None
            self._tmp.unlink(missing_ok=True)
        self.close()
