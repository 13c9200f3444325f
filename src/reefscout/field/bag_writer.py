"""Writing posed RGB-D frames as a ROS bag with ``rosbags``' writers (ROS 1 ``.bag``, ROS 2
``.db3`` or ``.mcap`` storage): a survey reefscout rendered becomes a bag any ROS tool (and
:class:`~reefscout.field.bags.BagSource`) reads.

Topics: ``/camera/image`` (``sensor_msgs/Image`` rgb8, or ``CompressedImage`` JPEG/PNG),
``/camera/depth`` (``Image`` 32FC1 metres or 16UC1 millimetres; z-depth by REP 118 unless
``depth_kind="range"``), ``/camera/camera_info``, and the camera pose as
``nav_msgs/Odometry`` on ``/odom`` (or ``PoseStamped`` on ``/pose``, or ``/tf``).  Frame
stamps are ``t0_s + frame.timestamp_s``.  The bag is written to a temporary name and renamed
when complete, so an interrupted write never leaves a bag that looks whole.
"""

from __future__ import annotations

import shutil
import struct
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..frame import Frame

__all__ = ["FORMATS", "write_bag"]

FORMATS = ("ros1", "ros2-db3", "ros2-mcap")


def write_bag(frames: Iterable[Frame], path: str | Path, *, format: str = "ros2-mcap",
              image: str = "rgb8", depth: str = "32FC1", depth_kind: str = "z",
              pose: str = "odometry", t0_s: float = 1.7e9, jpeg_quality: int = 95,
              depth_png: bool = False) -> Path:
    """Write ``frames`` (posed, with intrinsics) to a bag at ``path``; returns the path.

    format : ``ros1`` (a ``.bag`` file), ``ros2-db3`` or ``ros2-mcap`` (a folder)
    image : ``rgb8``, ``bgr8``, ``mono8`` (raw) or ``jpeg``/``png`` (``CompressedImage``)
    depth : ``32FC1`` (m) or ``16UC1`` (mm); pose : ``odometry``, ``pose`` or ``tf``
    depth_png : the depth as ``compressed_depth_image_transport`` publishes it (a
        ``CompressedImage`` on ``/camera/depth/compressedDepth``, format ``"<depth>;
        compressedDepth png"``; 32FC1 as quantised inverse depth with the transport's default
        ``depth_max`` 10 m and ``depth_quantization`` 100: depth at or beyond 10 m is lost)
    """
    from rosbags.typesys import Stores, get_typestore

    if format not in FORMATS:
        raise ConfigError(f"format={format!r}; expected one of {', '.join(FORMATS)}")
    if image not in ("rgb8", "bgr8", "mono8", "jpeg", "png"):
        raise ConfigError(f"image={image!r}; expected rgb8, bgr8, mono8, jpeg or png")
    if depth not in ("32FC1", "16UC1"):
        raise ConfigError(f"depth={depth!r}; expected 32FC1 or 16UC1")
    if pose not in ("odometry", "pose", "tf"):
        raise ConfigError(f"pose={pose!r}; expected odometry, pose or tf")
    out = Path(path)
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()
    ros1 = format == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # not in rosbags' ROS 1 store
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    T = ts.types
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(tmp)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP
                        if format == "ros2-mcap" else StoragePlugin.SQLITE3)
    img_type = "sensor_msgs/msg/CompressedImage" if image in ("jpeg", "png") else \
        "sensor_msgs/msg/Image"
    pose_topic, pose_type = {"odometry": ("/odom", "nav_msgs/msg/Odometry"),
                             "pose": ("/pose", "geometry_msgs/msg/PoseStamped"),
                             "tf": ("/tf", "tf2_msgs/msg/TFMessage")}[pose]
    with writer:
        c_img = writer.add_connection("/camera/image", img_type, typestore=ts)
        dep_topic, dep_type = (("/camera/depth/compressedDepth", "sensor_msgs/msg/CompressedImage")
                               if depth_png else ("/camera/depth", "sensor_msgs/msg/Image"))
        c_dep = writer.add_connection(dep_topic, dep_type, typestore=ts)
        c_inf = writer.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo",
                                      typestore=ts)
        c_pos = writer.add_connection(pose_topic, pose_type, typestore=ts)
        seq = 0

        def header(t: float, fid: str):
            sec = int(np.floor(t))
            stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))
            if ros1:
                return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=fid)
            return T["std_msgs/msg/Header"](stamp=stamp, frame_id=fid)

        for f in frames:
            if f.pose is None or f.intrinsics is None:
                raise ConfigError("every frame needs a pose and intrinsics to go into a bag")
            t = t0_s + float(f.timestamp_s)
            ns = round(t * 1e9)
            h = header(t, "camera")
            writer.write(c_img, ns, ser(_image_msg(T, h, f.image, image, jpeg_quality, ros1),
                                        img_type))
            r = np.where(f.valid, f.range_m, 0).astype(np.float32)
            if depth_kind == "z":
                r = (r * f.intrinsics.rays()[..., 2]).astype(np.float32)
            writer.write(c_dep, ns, ser(_depth_png_msg(T, h, r, depth) if depth_png
                                        else _depth_msg(T, h, r, depth), dep_type))
            writer.write(c_inf, ns, ser(_info_msg(T, h, f.intrinsics, ros1),
                                        "sensor_msgs/msg/CameraInfo"))
            writer.write(c_pos, ns, ser(_pose_msg(T, header(t, "map"), f.pose, pose, ros1),
                                        pose_type))
            seq += 1
    if out.exists():
        shutil.rmtree(out) if out.is_dir() else out.unlink()
    tmp.rename(out)
    return out


def _u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8)


def _image_msg(T, h, img: np.ndarray, enc: str, quality: int, ros1: bool):
    u8 = _u8(img)
    if enc in ("jpeg", "png"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if enc == "jpeg" else []
        ok, buf = cv2.imencode("." + ("jpg" if enc == "jpeg" else "png"),
                               cv2.cvtColor(u8, cv2.COLOR_RGB2BGR), params)
        if not ok:
            raise ConfigError(f"OpenCV could not encode the image as {enc}")
        return T["sensor_msgs/msg/CompressedImage"](header=h, format=enc,
                                                    data=buf.reshape(-1))
    if enc == "bgr8":
        u8 = u8[..., ::-1]
    elif enc == "mono8":
        u8 = cv2.cvtColor(u8, cv2.COLOR_RGB2GRAY)[..., None]
    hh, ww, ch = u8.shape
    return T["sensor_msgs/msg/Image"](header=h, height=hh, width=ww, encoding=enc,
                                      is_bigendian=0, step=ww * ch,
                                      data=np.ascontiguousarray(u8).reshape(-1))


def _depth_msg(T, h, r: np.ndarray, enc: str):
    hh, ww = r.shape
    if enc == "16UC1":
        mm = np.clip(np.round(r * 1000.0), 0, 65535).astype("<u2")
        return T["sensor_msgs/msg/Image"](header=h, height=hh, width=ww, encoding="16UC1",
                                          is_bigendian=0, step=ww * 2,
                                          data=mm.view(np.uint8).reshape(-1))
    return T["sensor_msgs/msg/Image"](header=h, height=hh, width=ww, encoding="32FC1",
                                      is_bigendian=0, step=ww * 4,
                                      data=r.astype("<f4").view(np.uint8).reshape(-1))


def _depth_png_msg(T, h, r: np.ndarray, enc: str, depth_max: float = 10.0,
                   quantization: float = 100.0):
    """``compressed_depth_image_transport``'s ``compressedDepth`` PNG of the depth ``r``
    (metres, 0 invalid): its 12-byte header (compression 0 = inverse depth, ``A``, ``B``),
    then 16-bit millimetres (16UC1) or ``A / d + B`` truncated to 16 bits, 0 where ``d`` is
    not in ``(0, depth_max)`` (32FC1), as the transport encodes them."""
    a = np.float32(quantization * (quantization + 1.0))
    b = np.float32(1.0 - a / np.float32(depth_max))
    if enc == "16UC1":
        img = np.clip(np.round(r * 1000.0), 0, 65535).astype(np.uint16)
    else:
        r32 = r.astype(np.float32)
        ok = (r32 > 0) & (r32 < depth_max)
        img = np.zeros(r.shape, np.uint16)
        img[ok] = np.minimum(a / r32[ok] + b, 65535).astype(np.uint16)  # (C's truncation)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise ConfigError("OpenCV could not encode the depth as a 16-bit PNG")
    head = np.frombuffer(struct.pack("<iff", 0, a, b), np.uint8)
    return T["sensor_msgs/msg/CompressedImage"](
        header=h, format=f"{enc}; compressedDepth png",
        data=np.concatenate([head, buf.reshape(-1)]))


def _info_msg(T, h, K, ros1: bool):
    kw = {"header": h, "height": K.height, "width": K.width, "distortion_model": "plumb_bob",
          "binning_x": 0, "binning_y": 0,
          "roi": T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                       width=0, do_rectify=False)}
    Km = K.K.reshape(-1)
    P = np.zeros((3, 4))
    P[:, :3] = K.K
    mats = {"d": np.zeros(5), "k": Km, "r": np.eye(3).reshape(-1), "p": P.reshape(-1)}
    for k, v in mats.items():
        kw[k.upper() if ros1 else k] = v
    return T["sensor_msgs/msg/CameraInfo"](**kw)


def _pose_msgs(T, pose):
    q = Rotation.from_matrix(pose.rotation).as_quat()
    t = pose.translation
    return (T["geometry_msgs/msg/Point"](x=t[0], y=t[1], z=t[2]),
            T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]), t, q)


def _pose_msg(T, h, pose, kind: str, ros1: bool):
    pt, q, t, _ = _pose_msgs(T, pose)
    p = T["geometry_msgs/msg/Pose"](position=pt, orientation=q)
    if kind == "pose":
        return T["geometry_msgs/msg/PoseStamped"](header=h, pose=p)
    if kind == "tf":
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]), rotation=q)
        ts = T["geometry_msgs/msg/TransformStamped"](header=h, child_frame_id="camera",
                                                     transform=tr)
        return T["tf2_msgs/msg/TFMessage"](transforms=[ts])
    cov = np.zeros(36)
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return T["nav_msgs/msg/Odometry"](
        header=h, child_frame_id="camera",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=p, covariance=cov),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov))
