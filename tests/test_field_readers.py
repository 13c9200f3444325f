"""Field readers: a rendered survey written as ROS 1, ROS 2 db3 and ROS 2 MCAP bags (with
``rosbags``' writers) and as an image folder + navigation CSV reads back to the same frames
(lossless encodings byte for byte, JPEG and millimetres within their error) and, lossless, to
the same semantic map as the frames in memory; every bad input gets a clear error or a counted
skip."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.errors import (
    ConfigError,
    CorruptFileError,
    InputError,
    UnsupportedFormatError,
    ValueRangeError,
)
from reefscout.field import BagSource, GeoFrame, PoseTrack, write_bag
from reefscout.field.camera_model import CameraModel, load_camera_file
from reefscout.field.navcsv import NavFolderSource, vehicle_camera_rotation, write_nav_folder
from reefscout.field.ros_images import decode_depth, decode_image
from reefscout.frame import Frame

K = CameraIntrinsics.from_fov(96, 72, 60)


def _q8(img):
    return (np.round(img * 255) / np.float32(255)).astype(np.float32)


def _bag_path(tmp_path, fmt):
    return tmp_path / ("survey.bag" if fmt == "ros1" else "survey")


@pytest.mark.parametrize("fmt", ["ros1", "ros2-db3", "ros2-mcap"])
@pytest.mark.parametrize("pose", ["odometry", "pose", "tf"])
def test_lossless_bags_read_back_byte_for_byte(tmp_path, survey, fmt, pose):
    p = write_bag(survey, _bag_path(tmp_path, fmt), format=fmt, pose=pose, depth_kind="range")
    src = BagSource(p, depth_kind="range")
    got = list(src)
    assert src.report.frames == len(survey) and not src.report.skipped
    for a, b in zip(survey, got, strict=True):
        assert np.array_equal(_q8(a.image), b.image)
        assert np.array_equal(np.where(a.valid, a.range_m, 0), b.range_m)
        assert np.array_equal(a.valid, b.valid)
        np.testing.assert_allclose(b.pose.as_matrix(), a.pose.as_matrix(), atol=1e-12)
        assert b.intrinsics == a.intrinsics
        # stamps are nanoseconds: within 1 ns plus the float64 rounding of 1.7e9 s
        assert abs((b.timestamp_s - got[0].timestamp_s)
                   - (a.timestamp_s - survey[0].timestamp_s)) < 1e-6


def test_z_depth_and_millimetres_and_jpeg_within_their_error(tmp_path, survey):
    p = write_bag(survey, tmp_path / "z", format="ros2-db3", depth="16UC1", image="jpeg")
    got = list(BagSource(p))  # REP 118 z-depth in millimetres, converted back to range
    assert len(got) == len(survey)
    for a, b in zip(survey, got, strict=True):
        ok = a.valid & b.valid
        assert np.array_equal(a.valid & (a.range_m < 65.0), b.valid)
        # 16UC1 rounds z to 0.5 mm; range = z / cos(ray) adds at most 1/cos(half-diagonal)
        assert np.abs(a.range_m[ok] - b.range_m[ok]).max() <= 0.0005 / 0.8 + 1e-6
        assert np.abs(a.image - b.image).mean() < 0.02  # JPEG quality 95


@pytest.mark.parametrize("depth", ["16UC1", "32FC1"])
def test_compressed_depth_png_reads_back_within_its_quantisation(tmp_path, survey, depth):
    """``compressed_depth_image_transport``'s PNG: 16UC1 rounds z to 0.5 mm; 32FC1 stores
    ``v = A / z + B`` truncated, and ``A / (v - B)`` is at most ``z^2 / (A - z)`` above z
    (A = 100 x 101, the transport's defaults; range = z / cos(ray) scales it)."""
    p = write_bag(survey, tmp_path / "d", format="ros2-mcap", depth=depth, depth_png=True)
    src = BagSource(p)
    assert src.depth_topic == "/camera/depth/compressedDepth"
    got = list(src)
    assert len(got) == len(survey) and not src.report.skipped
    for a, b in zip(survey, got, strict=True):
        assert np.array_equal(a.valid, b.valid)  # (the survey's ranges: 2.4-4.2 m, below 10)
        ok = a.valid
        cos = a.intrinsics.rays()[..., 2][ok]
        z = a.range_m[ok] * cos
        err = b.range_m[ok] - a.range_m[ok]
        if depth == "16UC1":
            assert np.abs(err).max() <= 0.0005 / cos.min() + 1e-6
        else:
            assert (err >= -1e-5 * a.range_m[ok]).all()  # the truncation only raises depth
            assert (err <= (z**2 / (10100.0 - z)) / cos + 1e-5 * a.range_m[ok]).all()
            assert err.max() > 0  # (quantised: not the float depth itself)


def test_compressed_depth_32fc1_decodes_as_the_transport_does():
    """``d = A / (v - B)`` in float32, NaN where ``v = 0``; RVL and a short payload refused."""
    import struct

    from reefscout.field.ros_images import decode_compressed

    a, b = np.float32(10100.0), np.float32(-1009.0)
    v = np.array([[0, 1, 2], [1000, 19191, 65535]], np.uint16)
    png = cv2.imencode(".png", v)[1].reshape(-1)
    data = np.concatenate([np.frombuffer(struct.pack("<iff", 0, a, b), np.uint8), png])
    out = decode_compressed(_Msg(format="32FC1; compressedDepth png", data=data), depth=True)
    want = np.full(v.shape, np.nan, np.float32)
    want[v > 0] = a / (v[v > 0].astype(np.float32) - b)
    np.testing.assert_array_equal(out, want)
    assert out.dtype == np.float32 and abs(out[1, 1] - 0.5) < 1e-4  # 10100 / 20200
    with pytest.raises(UnsupportedFormatError, match="RVL"):
        decode_compressed(_Msg(format="32FC1; compressedDepth rvl", data=data), depth=True)
    with pytest.raises(CorruptFileError, match="12-byte header"):
        decode_compressed(_Msg(format="16UC1; compressedDepth png", data=data[:8]), depth=True)
    with pytest.raises(UnsupportedFormatError, match="compressed depth format"):
        decode_compressed(_Msg(format="8UC1; compressedDepth png", data=data), depth=True)


def test_image_folder_and_csv_round_trip_local_and_latlon(tmp_path, survey):
    d = write_nav_folder(survey, tmp_path / "local")
    src = NavFolderSource(d / "images", d / "nav.csv", ranges=d / "ranges", hfov_deg=60)
    for a, b in zip(survey, src, strict=True):
        assert np.array_equal(_q8(a.image), b.image)
        assert np.array_equal(np.where(a.valid, a.range_m, 0), b.range_m)
        np.testing.assert_allclose(b.pose.as_matrix(), a.pose.as_matrix(), atol=1e-9)
    geo = GeoFrame.for_latlon([17.7510], [-64.7080])  # St. Croix, UTM zone 20 N
    assert geo.crs == "EPSG:32620"
    d = write_nav_folder(survey, tmp_path / "ll", geo=geo)
    src = NavFolderSource(d / "images", d / "nav.csv", ranges=d / "ranges", hfov_deg=60)
    assert src.geo.crs == "EPSG:32620"
    for a, b in zip(survey, src, strict=True):  # within 1 cm in the map projection
        ea = geo.to_projected(a.pose.translation[:2])
        eb = src.geo.to_projected(b.pose.translation[:2])
        assert np.abs(ea - eb).max() < 0.01
        np.testing.assert_allclose(b.pose.rotation, a.pose.rotation, atol=1e-9)


def test_lossless_bag_gives_the_in_memory_semantic_map_byte_for_byte(tmp_path, survey,
                                                                      small_world):
    from reefscout.semantics import TopicModel

    def build(frames):
        m = TopicModel(small_world.grid, rng=np.random.default_rng(5))
        for f in frames:
            m.observe(f)
            m.refine(max_sweeps=3)
        return m.semantic_map()

    quantised = [Frame(_q8(f.image), f.range_m, f.valid, f.pose, f.intrinsics, f.timestamp_s)
                 for f in survey]
    p = write_bag(survey, tmp_path / "m", format="ros2-mcap", depth_kind="range")
    a, b = build(quantised), build(BagSource(p, depth_kind="range"))
    assert np.array_equal(a.topic_probs, b.topic_probs)
    assert np.array_equal(a.observed, b.observed)


# -- pose tracks --------------------------------------------------------------------------


def test_pose_track_interpolates_linearly_and_by_slerp():
    q = Rotation.from_euler("z", [[0.0], [90.0]], degrees=True).as_quat()
    tr = PoseTrack([0.0, 2.0], [[0, 0, 0], [2, 4, -6]], q, tolerance_s=1.0)
    p = tr.at(0.5)
    np.testing.assert_allclose(p.translation, [0.5, 1.0, -1.5])
    # a quarter of the way along a 90 degree turn about z: 22.5 degrees (closed form)
    np.testing.assert_allclose(p.rotation, Rotation.from_euler("z", 22.5, degrees=True)
                               .as_matrix(), atol=1e-12)
    assert tr.at(-0.01) is None and tr.at(2.01) is None  # outside the track
    narrow = PoseTrack([0.0, 2.0], [[0, 0, 0]] * 2, q, tolerance_s=0.5)
    assert narrow.at(1.0) is None and narrow.at(0.4) is not None  # 1 s from either sample


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**32 - 1))
def test_pose_track_agrees_with_numpy_interp_and_scipy_slerp(n, seed):
    """The written-out interpolation against its references: positions are numpy.interp's
    (the same floats), orientations scipy's Slerp (within 1e-9, both arcs, at and between the
    samples, including samples that are nearly or exactly the same orientation)."""
    from scipy.spatial.transform import Slerp

    g = np.random.default_rng(seed)
    t = np.cumsum(g.uniform(0.01, 2.0, n))
    q = Rotation.random(n, random_state=seed % 2**31).as_quat()
    q[g.random(n) < 0.3] *= -1  # the same orientations, the other sign
    if n > 2:
        q[2] = q[1] + 1e-13 * g.normal(size=4)  # nearly the same orientation twice
    p = g.normal(size=(n, 3))
    tr = PoseTrack(t, p, q, tolerance_s=10.0)
    ref = Slerp(tr.t_s, Rotation.from_quat(tr.quaternions_xyzw))
    for x in np.concatenate([t, g.uniform(t[0], t[-1], 8)]):
        got = tr.at(x)
        want = np.array([np.interp(x, tr.t_s, tr.positions_m[:, k]) for k in range(3)])
        assert np.array_equal(got.translation, want)
        np.testing.assert_allclose(got.rotation, ref([x]).as_matrix()[0], atol=1e-9)


def test_pose_track_drops_duplicates_and_nan_and_refuses_time_going_backwards():
    q = np.tile([0, 0, 0, 1.0], (4, 1))
    tr = PoseTrack([0, 1, 1, 2], [[0, 0, 0], [1, 0, 0], [9, 9, 9], [2, 0, 0]], q)
    assert tr.report.duplicates == 1 and len(tr) == 3
    np.testing.assert_allclose(tr.at(1.0).translation, [1, 0, 0])  # the first kept
    tr = PoseTrack([0, 1, 2], [[0, 0, 0], [np.nan, 0, 0], [2, 0, 0]], q[:3])
    assert tr.report.non_finite == 1 and len(tr) == 2
    with pytest.raises(ValueRangeError, match="backwards at sample 2"):
        PoseTrack([0, 2, 1], [[0, 0, 0]] * 3, q[:3])


# -- decoding -----------------------------------------------------------------------------


class _Msg:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def test_bayer_mosaic_of_a_constant_colour_demosaics_to_that_colour():
    rgb = np.array([200, 120, 40], dtype=np.uint8)
    h, w = 16, 20
    for pattern, (r0, r1) in {"rggb": ("RG", "GB"), "bggr": ("BG", "GR"),
                              "gbrg": ("GB", "RG"), "grbg": ("GR", "BG")}.items():
        mosaic = np.zeros((h, w), np.uint8)
        ch = {"R": 0, "G": 1, "B": 2}
        for y in range(h):
            row = r0 if y % 2 == 0 else r1
            for x in range(w):
                mosaic[y, x] = rgb[ch[row[x % 2]]]
        out = decode_image(_Msg(height=h, width=w, step=w, encoding=f"bayer_{pattern}8",
                                is_bigendian=0, data=mosaic.reshape(-1)))
        assert np.abs(out[2:-2, 2:-2].astype(int) - rgb).max() <= 1, pattern


def test_yuv422_of_published_bt601_colours():
    """4:2:2 camera images (usb_cam's ``yuv422``, i.e. UYVY, and ``yuv422_yuy2``, YUYV): the
    BT.601 studio-range codes of pure red (Y 81, U 90, V 240), of black (16, 128, 128) and of
    white (235, 128, 128) decode to those colours, whichever byte order, with row padding."""
    h, w = 2, 6
    codes = [((81, 90, 240), (255, 0, 0)), ((16, 128, 128), (0, 0, 0)),
             ((235, 128, 128), (255, 255, 255))]
    for (y, u, v), rgb in codes:
        uyvy = np.tile(np.array([u, y, v, y], np.uint8), (h, w // 2))
        yuyv = np.tile(np.array([y, u, y, v], np.uint8), (h, w // 2))
        for enc, row in (("yuv422", uyvy), ("uyvy", uyvy), ("yuv422_yuy2", yuyv),
                         ("yuyv", yuyv)):
            data = np.zeros((h, 2 * w + 4), np.uint8)  # 4 bytes of padding a row
            data[:, :2 * w] = row
            out = decode_image(_Msg(height=h, width=w, step=2 * w + 4, encoding=enc,
                                    is_bigendian=0, data=data.reshape(-1)))
            assert out.shape == (h, w, 3) and out.dtype == np.uint8
            assert np.abs(out.astype(int) - rgb).max() <= 3, (enc, rgb)
    with pytest.raises(CorruptFileError, match="odd width"):
        decode_image(_Msg(height=1, width=3, step=6, encoding="yuv422", data=np.zeros(6)))


def test_row_padding_and_big_endian_depth():
    depth = np.array([[1.5, 2.0, 0.0], [np.nan, 3.25, 4.0]], np.float32)
    data = np.zeros((2, 16), np.uint8)  # step 16 bytes for 3 float32 pixels (4 padding)
    data[:, :12] = depth.astype(">f4").view(np.uint8).reshape(2, 12)
    out = decode_depth(_Msg(height=2, width=3, step=16, encoding="32FC1", is_bigendian=1,
                            data=data.reshape(-1)))
    np.testing.assert_array_equal(out, depth)
    mm = np.array([[1500, 0]], "<u2")
    out = decode_depth(_Msg(height=1, width=2, step=4, encoding="16UC1", is_bigendian=0,
                            data=mm.view(np.uint8).reshape(-1)))
    np.testing.assert_array_equal(out, [[1.5, 0.0]])
    with pytest.raises(UnsupportedFormatError, match="nv21"):
        decode_image(_Msg(height=1, width=1, step=2, encoding="nv21", data=np.zeros(2)))
    with pytest.raises(CorruptFileError, match="truncated"):
        decode_image(_Msg(height=4, width=4, step=12, encoding="rgb8", data=np.zeros(10)))


# -- camera calibration files -------------------------------------------------------------


ROS_YAML = """image_width: 96
image_height: 72
camera_name: down
camera_matrix:
  rows: 3
  cols: 3
  data: [83.1, 0, 47.5, 0, 83.1, 35.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.2, 0.05, 0, 0, 0]
"""


def test_camera_files_ros_and_opencv(tmp_path):
    p = tmp_path / "cam.yaml"
    p.write_text(ROS_YAML)
    cam = load_camera_file(p)
    assert (cam.intrinsics.width, cam.intrinsics.fx, cam.intrinsics.cy) == (96, 83.1, 35.5)
    np.testing.assert_allclose(cam.distortion, [-0.2, 0.05, 0, 0, 0])
    fs = cv2.FileStorage(str(tmp_path / "cv.yml"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 96)
    fs.write("image_height", 72)
    fs.write("camera_matrix", cam.intrinsics.K)
    fs.write("distortion_coefficients", cam.distortion.reshape(1, -1))
    fs.release()
    cv = load_camera_file(tmp_path / "cv.yml")
    assert cv.intrinsics == cam.intrinsics
    np.testing.assert_allclose(cv.distortion, cam.distortion)
    (tmp_path / "bad.yaml").write_text("image_width: 96\n")
    with pytest.raises(CorruptFileError, match="camera_matrix"):
        load_camera_file(tmp_path / "bad.yaml")


def test_undistortion_moves_a_point_to_its_pinhole_position():
    cam = CameraModel(K, np.array([-0.25, 0.08, 0, 0, 0]))
    uv_true = np.array([80.0, 60.0])  # where a pinhole camera would see the point
    ray = np.array([(uv_true[0] - K.cx) / K.fx, (uv_true[1] - K.cy) / K.fy, 1.0])
    uv_dist, _ = cv2.projectPoints(ray[None], np.zeros(3), np.zeros(3), K.K, cam.distortion)
    img = np.zeros((72, 96), np.float32)
    u, v = np.round(uv_dist.reshape(2)).astype(int)
    img[v - 1:v + 2, u - 1:u + 2] = 1.0
    und = cam.undistort(img)
    cy, cx = np.argwhere(und > 0.5).mean(0)
    assert abs(cx - uv_true[0]) < 1.5 and abs(cy - uv_true[1]) < 1.5
    assert CameraModel.pinhole(K).undistort(img) is img


# -- geodesy ------------------------------------------------------------------------------


def test_latlon_round_trip_within_a_centimetre():
    lat = 17.75 + np.linspace(0, 0.002, 7)
    lon = -64.70 + np.linspace(0, 0.003, 7)
    geo = GeoFrame.for_latlon(lat, lon)
    xy = geo.to_local(lat, lon)
    back = geo.to_latlon(xy)
    # 1 cm is ~9e-8 degrees of latitude
    assert np.abs(back[:, 0] - lat).max() < 9e-8 and np.abs(back[:, 1] - lon).max() < 9e-8
    # 0.002 degrees of latitude is ~221 m north (WGS 84 meridian arc at 17.75 N: 110.7 km/deg)
    assert abs((xy[-1, 1] - xy[0, 1]) - 0.002 * 110_700) < 5.0
    with pytest.raises(ValueRangeError, match=r"latitude -164.7 is outside .* look swapped"):
        GeoFrame.for_latlon(lon * 0 - 164.7, lat)


def test_vehicle_attitude_gives_the_down_camera():
    np.testing.assert_allclose(vehicle_camera_rotation(0.0), Pose.look_down(0, 0, 0).rotation,
                               atol=1e-12)
    # heading east (90 degrees clockwise from north): image top east, image x axis south
    R = vehicle_camera_rotation(math.pi / 2)
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0], atol=1e-12)  # image down = west


# -- bad input ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory, survey):
    return write_bag(survey, tmp_path_factory.mktemp("b") / "s.bag", format="ros1")


def test_truncated_and_empty_bags_are_refused(tmp_path, good_bag):
    data = good_bag.read_bytes()
    (tmp_path / "cut.bag").write_bytes(data[:len(data) // 2])
    with pytest.raises(CorruptFileError, match=r"cut\.bag"):
        list(BagSource(tmp_path / "cut.bag"))
    (tmp_path / "empty.bag").write_bytes(b"")
    with pytest.raises(CorruptFileError, match="empty"):
        BagSource(tmp_path / "empty.bag")
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all" * 10)
    with pytest.raises(CorruptFileError):
        BagSource(tmp_path / "junk.bag")


def test_missing_topics_and_camera_list_what_the_bag_holds(tmp_path, good_bag):
    with pytest.raises(InputError, match=r"(?s)/nope.*is not in.*/camera/image"):
        BagSource(good_bag, image_topic="/nope")
    with pytest.raises(InputError, match="CameraInfo"):
        BagSource(good_bag, info_topic="/odom")


def test_no_camera_info_and_no_hfov(tmp_path, survey):
    from rosbags.rosbag1 import Reader, Writer

    src = write_bag(survey, tmp_path / "a.bag", format="ros1")
    dst = tmp_path / "noinfo.bag"
    with Reader(src) as r, Writer(dst) as w:  # the same bag without its camera_info topic
        conns = {}
        for c in r.connections:
            if c.topic != "/camera/camera_info":
                conns[c.id] = w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                               md5sum=c.digest)
        for c, t, raw in r.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)
    with pytest.raises(InputError, match=r"no sensor_msgs/CameraInfo.*hfov"):
        BagSource(dst)
    assert len(list(BagSource(dst, hfov_deg=60.0))) == len(survey)


def test_images_outside_the_navigation_are_counted_not_guessed(tmp_path, survey):
    late = [Frame(f.image, f.range_m, f.valid, f.pose, f.intrinsics, f.timestamp_s, None)
            for f in survey]
    p = write_bag(late, tmp_path / "x.bag", format="ros1")
    src = BagSource(p, tolerance_s=1e-3)
    assert len(list(src)) == len(survey)
    # poses only for the first half: the rest are skipped and counted
    from rosbags.rosbag1 import Reader, Writer

    dst = tmp_path / "half.bag"
    t_mid = None
    with Reader(p) as r, Writer(dst) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest) for c in r.connections}
        stamps = sorted({t for c, t, _ in r.messages() if c.topic == "/odom"})
        t_mid = stamps[len(stamps) // 2 - 1]
        for c, t, raw in r.messages():
            if c.topic != "/odom" or t <= t_mid:
                w.write(conns[c.id], t, raw)
    src = BagSource(dst, tolerance_s=1e-3)
    n = len(list(src))
    assert n == len(survey) // 2
    assert src.report.skipped == {"images without a pose within tolerance_s": len(survey) - n}


def test_csv_times_in_iso_8601_are_the_seconds_they_name(tmp_path, survey):
    """A vehicle log's time column as ISO 8601 (UTC with ``Z``, an offset, or no zone: UTC)
    gives the frames and times of the same log in POSIX seconds; a cell that is neither is
    a clear error naming its line."""
    import csv
    import datetime

    d = write_nav_folder(survey, tmp_path / "f")
    rows = list(csv.reader((d / "nav.csv").open()))
    ti = rows[0].index("time")
    utc = datetime.UTC
    plus2 = datetime.timezone(datetime.timedelta(hours=2))
    for k, r in enumerate(rows[1:]):
        t = datetime.datetime.fromtimestamp(float(r[ti]), utc)
        r[ti] = [t.isoformat().replace("+00:00", "Z"), t.astimezone(plus2).isoformat(),
                 t.replace(tzinfo=None).isoformat(sep=" ")][k % 3]
    with (d / "iso.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    want = list(NavFolderSource(d / "images", d / "nav.csv", ranges=d / "ranges", hfov_deg=60))
    got = list(NavFolderSource(d / "images", d / "iso.csv", ranges=d / "ranges", hfov_deg=60))
    assert len(got) == len(want) == len(survey)
    for a, b in zip(want, got, strict=True):  # (isoformat keeps microseconds)
        assert abs(a.timestamp_s - b.timestamp_s) < 2e-6
        np.testing.assert_allclose(b.pose.as_matrix(), a.pose.as_matrix(), atol=1e-9)
    rows[2][ti] = "yesterday"
    with (d / "bad.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(CorruptFileError, match=r"line 3.*ISO 8601"):
        NavFolderSource(d / "images", d / "bad.csv", ranges=d / "ranges", hfov_deg=60)


def test_csv_problems_name_the_problem(tmp_path, survey):
    d = write_nav_folder(survey[:3], tmp_path / "f")
    text = (d / "nav.csv").read_text().splitlines()
    (d / "swapped.csv").write_text("\n".join(
        ["image,time,lon,lat,depth"] + [f"{r.split(',')[0]},{i},17.75,-164.7,5"
                                        for i, r in enumerate(text[1:])]))
    with pytest.raises(ValueRangeError, match="swapped"):
        NavFolderSource(d / "images", d / "swapped.csv", ranges=d / "ranges", hfov_deg=60)
    for bad in (200, 0, float("nan")):  # refused when opened, not at the first frame
        with pytest.raises(InputError, match="hfov_deg"):
            NavFolderSource(d / "images", d / "nav.csv", ranges=d / "ranges", hfov_deg=bad)
    (d / "other.csv").write_text("image,time,x,y,depth\nzz1.png,0,0,0,1\nzz2.png,1,0,0,1\n")
    with pytest.raises(InputError, match="does not match the images"):
        NavFolderSource(d / "images", d / "other.csv", ranges=d / "ranges", hfov_deg=60)
    (d / "nopos.csv").write_text("image,time,depth\n000000.png,0,1\n")
    with pytest.raises(InputError, match="no position columns"):
        NavFolderSource(d / "images", d / "nopos.csv", ranges=d / "ranges", hfov_deg=60)
    (d / "ragged.csv").write_text(text[0] + "\n" + text[1] + ",extra\n")
    with pytest.raises(CorruptFileError, match="line 2"):
        NavFolderSource(d / "images", d / "ragged.csv", ranges=d / "ranges", hfov_deg=60)
    back = [text[0], text[2], text[1], text[3]]  # row 2 is earlier than row 1
    (d / "back.csv").write_text("\n".join(back))
    src = NavFolderSource(d / "images", d / "back.csv", ranges=d / "ranges", hfov_deg=60)
    assert len(list(src)) == 2
    assert src.report.skipped == {"rows whose time does not increase": 1}
    with pytest.raises(InputError, match="hfov"):
        NavFolderSource(d / "images", d / "nav.csv", ranges=d / "ranges")


def test_altitude_gives_flat_floor_range_in_closed_form(tmp_path, survey):
    d = write_nav_folder(survey[:2], tmp_path / "alt")
    rows = (d / "nav.csv").read_text().splitlines()
    (d / "alt.csv").write_text("\n".join([rows[0] + ",altitude"] + [r + ",2.0" for r in rows[1:]]))
    src = NavFolderSource(d / "images", d / "alt.csv", hfov_deg=60)
    f = next(iter(src))
    # level camera: range = altitude / cos(angle of the ray to the optical axis)
    np.testing.assert_allclose(f.range_m, 2.0 / K.rays(np.float64)[..., 2], rtol=1e-5)


def test_truncated_ros2_mcap_recording_is_refused_or_read_to_where_it_breaks(tmp_path, survey):
    p = write_bag(survey, tmp_path / "m", format="ros2-mcap")
    (storage,) = p.glob("*.mcap")
    data = storage.read_bytes()
    storage.write_bytes(data[:len(data) * 6 // 10])
    with pytest.raises(CorruptFileError, match=r"m\b"):
        list(BagSource(p))


def _rewrite(src, dst, fn):
    """Copy ROS 1 bag ``src`` to ``dst``, passing each deserialised message through
    ``fn(topic, msg, t_ns) -> (msg, t_ns) | None`` (None drops it)."""
    from rosbags.rosbag1 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # (as write_bag registers it)
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    with Reader(src) as r, Writer(dst) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest) for c in r.connections}
        for c, t, raw in r.messages():
            out = fn(c.topic, ts.deserialize_ros1(raw, c.msgtype), t)
            if out is not None:
                msg, t2 = out
                w.write(conns[c.id], t2, ts.serialize_ros1(msg, c.msgtype))
    return dst


def test_camera_info_of_a_binning_cropping_driver_gives_the_published_images_camera(
        tmp_path, good_bag, survey):
    """A driver that bins 2 x 2 and crops (``roi``) publishes the full sensor's ``K``: the
    frames' camera is the smaller images' (image_geometry's reduction), so the bag reads back
    to the frames of the bag whose camera_info states that camera directly."""
    from dataclasses import replace

    K = survey[0].intrinsics
    ox, oy = 8, 6

    def full_sensor(topic, msg, t):
        if topic != "/camera/camera_info":
            return msg, t
        Kf = np.array([[2 * K.fx, 0, 2 * K.cx + ox], [0, 2 * K.fy, 2 * K.cy + oy], [0, 0, 1]])
        roi = replace(msg.roi, x_offset=ox, y_offset=oy, width=2 * K.width,
                      height=2 * K.height)
        return replace(msg, K=Kf.reshape(-1), width=2 * K.width + 2 * ox,
                       height=2 * K.height + 2 * oy, binning_x=2, binning_y=2, roi=roi), t

    got = list(BagSource(_rewrite(good_bag, tmp_path / "binned.bag", full_sensor)))
    want = list(BagSource(good_bag))
    assert len(got) == len(want) == len(survey)
    for a, b in zip(want, got, strict=True):
        assert b.intrinsics.shape == a.intrinsics.shape
        np.testing.assert_allclose(b.intrinsics.K, a.intrinsics.K, rtol=1e-12)
        assert np.array_equal(a.image, b.image) and np.array_equal(a.range_m, b.range_m)

    def past_the_sensor(topic, msg, t):
        if topic != "/camera/camera_info":
            return msg, t
        return replace(msg, roi=replace(msg.roi, x_offset=10, width=msg.width)), t

    with pytest.raises(CorruptFileError, match="roi"):
        list(BagSource(_rewrite(good_bag, tmp_path / "past.bag", past_the_sensor)))


@pytest.mark.parametrize("case", ["odometry", "odometry-body-down", "tf"])
def test_poses_in_a_ned_world_read_as_the_enu_bags(tmp_path, survey, case):
    """A vehicle's navigation in NED (REP 103's ``_ned`` frames; a NED world's body FRD):
    the same survey written in NED reads back to the ENU bag's camera poses, with the
    frame's name alone or with ``world_frame="ned"`` when the frame does not say it."""
    from dataclasses import replace

    from reefscout.field.bags import R_BODY_CAM_DOWN

    M = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # ENU <-> NED (its own inverse)
    F = np.diag([1.0, -1, -1])  # FLU <-> FRD
    kind = "tf" if case == "tf" else "odometry"
    enu = write_bag(survey, tmp_path / "enu.bag", format="ros1", pose=kind)
    down = case == "odometry-body-down"

    def to_ned(pose):
        R = Rotation.from_quat([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                                pose.orientation.w]).as_matrix()
        p = np.array([pose.position.x, pose.position.y, pose.position.z])
        if down:  # the camera's pose -> its FLU body's, then FRD in NED
            R = R @ R_BODY_CAM_DOWN.T
        Rn = M @ R @ (F if down else np.eye(3))
        q = Rotation.from_matrix(Rn).as_quat()
        pn = M @ p
        return (replace(pose.position, x=pn[0], y=pn[1], z=pn[2]),
                replace(pose.orientation, x=q[0], y=q[1], z=q[2], w=q[3]))

    def rewrite(frame):
        def fn(topic, msg, t):
            if topic == "/odom":
                pos, ori = to_ned(msg.pose.pose)
                pp = replace(msg.pose, pose=replace(msg.pose.pose, position=pos,
                                                    orientation=ori))
                return replace(msg, header=replace(msg.header, frame_id=frame), pose=pp), t
            if topic == "/tf":
                out = []
                for tr in msg.transforms:
                    tf = tr.transform
                    pos, ori = to_ned(type("P", (), {"position": tf.translation,
                                                     "orientation": tf.rotation})())
                    out.append(replace(tr, header=replace(tr.header, frame_id=frame),
                                       transform=replace(tf, translation=pos, rotation=ori)))
                return replace(msg, transforms=out), t
            return msg, t
        return fn

    want = list(BagSource(enu))
    mount = "down" if down else "optical"
    for frame, opts in (("world_ned", {}), ("map", {"world_frame": "ned"})):
        ned = _rewrite(enu, tmp_path / f"ned_{frame}.bag", rewrite(frame))
        src = BagSource(ned, mount=mount, **opts)
        got = list(src)
        assert len(got) == len(want) == len(survey)
        assert any("NED" in n for n in src.report.notes)
        for a, b in zip(want, got, strict=True):
            np.testing.assert_allclose(b.pose.as_matrix(), a.pose.as_matrix(), atol=1e-9)
    with pytest.raises(ConfigError, match="world_frame"):
        BagSource(enu, world_frame="nwu")


def _with_fixes(src, dst, fix_of):
    """Copy ROS 1 bag ``src`` to ``dst`` with a ``/gps/fix`` NavSatFix beside each odometry
    message: ``fix_of(x, y) -> (lat, lon, status)``."""
    from rosbags.rosbag1 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    with Reader(src) as r, Writer(dst) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest) for c in r.connections}
        fix = w.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=ts)
        for c, t, raw in r.messages():
            w.write(conns[c.id], t, raw)
            if c.topic != "/odom":
                continue
            odom = ts.deserialize_ros1(raw, c.msgtype)
            lat, lon, status = fix_of(odom.pose.pose.position.x, odom.pose.pose.position.y)
            msg = T["sensor_msgs/msg/NavSatFix"](
                header=odom.header, status=T["sensor_msgs/msg/NavSatStatus"](
                    status=status, service=1),
                latitude=lat, longitude=lon, altitude=0.0, position_covariance=np.zeros(9),
                position_covariance_type=0)
            w.write(fix, t, ts.serialize_ros1(msg, "sensor_msgs/msg/NavSatFix"))
    return dst


def test_gnss_fixes_place_a_bag_navigated_in_metres_on_the_globe(tmp_path, good_bag, survey):
    """NavSatFix fixes beside odometry in local metres: the survey's frame is the UTM zone's,
    shifted so that each position lands on its fix (within 1 cm through pyproj), fixes
    marked 'no fix' ignored; a navigation rotated from east/north is not placed, and said
    so."""
    from reefscout.field.geo import GeoFrame

    truth = GeoFrame.at_origin(17.7510, -64.7080)  # St. Croix, UTM zone 20 N
    k = {"n": 0}

    def fix_of(x, y):
        k["n"] += 1
        if k["n"] % 4 == 0:  # every fourth: no fix, and a wild position
            return 0.0, 0.0, -1
        if k["n"] == 3:  # a fix off the globe, and one without numbers
            return 123.0, 400.0, 0
        if k["n"] == 5:
            return float("nan"), 1.0, 0
        lat, lon = truth.to_latlon([[x, y]])[0]
        return float(lat), float(lon), 0

    src = BagSource(_with_fixes(good_bag, tmp_path / "fix.bag", fix_of))
    assert src.fix_topic == "/gps/fix" and src.geo.crs == "EPSG:32620"
    assert any(n.startswith("georeferenced from /gps/fix: 6 fixes")  # (of 10: 4 unusable)
               for n in src.report.notes), src.report.notes
    for f in src:
        xy = f.pose.translation[:2]
        e1 = truth.to_projected(xy)
        e2 = src.geo.to_projected(xy)
        assert np.abs(e1 - e2).max() < 0.01
        np.testing.assert_allclose(src.geo.to_latlon(xy), truth.to_latlon(xy), atol=1e-7)

    def rotated(x, y):  # fixes that no shift fits: the frame turned 90 degrees (and x50)
        lat, lon = truth.to_latlon([[-50.0 * y, 50.0 * x]])[0]
        return float(lat), float(lon), 0

    src = BagSource(_with_fixes(good_bag, tmp_path / "rot.bag", rotated))
    assert not src.geo.is_geographic
    assert any("not georeferenced" in n for n in src.report.notes)


def test_messages_without_header_stamps_take_their_recording_time(tmp_path, good_bag):
    """A driver that leaves ``header.stamp`` at 0 (images, depth, odometry): the bag's
    recording time stands in, the report says so per topic, and the frames are those of the
    stamped bag (recorded at their stamps)."""
    from dataclasses import replace

    def unstamped(topic, msg, t):
        zero = replace(msg.header.stamp, sec=0, nanosec=0)
        return replace(msg, header=replace(msg.header, stamp=zero)), t

    src = BagSource(_rewrite(good_bag, tmp_path / "nostamp.bag", unstamped))
    got = list(src)
    want = list(BagSource(good_bag))
    assert len(got) == len(want) > 0
    for a, b in zip(want, got, strict=True):
        assert np.array_equal(a.image, b.image) and np.array_equal(a.range_m, b.range_m)
        np.testing.assert_allclose(b.pose.as_matrix(), a.pose.as_matrix(), atol=1e-6)
        assert abs(a.timestamp_s - b.timestamp_s) < 1e-6
    said = " ".join(src.report.notes)
    for topic in ("/odom", "/camera/image", "/camera/depth"):
        assert f"{topic}: " in said and "no header stamp" in said


def test_bag_navigation_with_nan_and_going_backwards(tmp_path, good_bag, survey):
    n = {"odom": 0}

    def nan_pose(topic, msg, t):
        if topic == "/odom":
            n["odom"] += 1
            if n["odom"] == 3:
                msg.pose.pose.position.x = float("nan")
        return msg, t

    src = BagSource(_rewrite(good_bag, tmp_path / "nan.bag", nan_pose), tolerance_s=1e-3)
    assert any("1 samples with NaN" in note for note in src.report.notes)
    got = list(src)  # the image at the NaN sample has no pose within 1 ms: counted
    assert len(got) == len(survey) - 1
    assert src.report.skipped == {"images without a pose within tolerance_s": 1}

    stamps = []

    def backwards(topic, msg, t):
        if topic == "/odom":
            stamps.append(msg.header.stamp)
            if len(stamps) == 4:  # the 4th pose is stamped before the 3rd
                msg.header.stamp = stamps[1]
        return msg, t

    with pytest.raises(ValueRangeError, match="time goes backwards at sample 3"):
        BagSource(_rewrite(good_bag, tmp_path / "back.bag", backwards))


def test_duplicate_and_backward_image_stamps_are_counted(tmp_path, good_bag, survey):
    seen = []

    def dup(topic, msg, t):
        if topic in ("/camera/image", "/camera/depth"):
            if topic == "/camera/image":
                seen.append(msg.header.stamp)
            k = len(seen)
            if k == 5:  # the 5th image (and its depth) repeats the 4th's stamp
                msg.header.stamp = seen[3]
        return msg, t

    src = BagSource(_rewrite(good_bag, tmp_path / "dup.bag", dup))
    assert len(list(src)) == len(survey) - 1
    assert src.report.skipped == {"images with a duplicate stamp": 1}


def test_unknown_image_encoding_names_it(tmp_path, good_bag):
    def nv21(topic, msg, t):
        if topic == "/camera/image":
            msg.encoding = "nv21"
        return msg, t

    with pytest.raises(UnsupportedFormatError, match="nv21"):
        list(BagSource(_rewrite(good_bag, tmp_path / "nv21.bag", nv21)))


def test_missing_depth_topic_without_altitude(tmp_path, good_bag):
    def no_depth(topic, msg, t):
        return None if topic == "/camera/depth" else (msg, t)

    with pytest.raises(InputError, match="no depth image topic and no altitude"):
        BagSource(_rewrite(good_bag, tmp_path / "nod.bag", no_depth))


def test_bag_altitude_gives_flat_floor_range(tmp_path, good_bag, survey):
    """No depth image: a sensor_msgs/Range altitude and a flat floor give the range in closed
    form (a level camera at altitude h sees range h / cos of each ray's angle)."""
    from rosbags.rosbag1 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    dst = tmp_path / "alt.bag"
    with Reader(good_bag) as r, Writer(dst) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                        md5sum=c.digest)
                 for c in r.connections if c.topic != "/camera/depth"}
        c_alt = w.add_connection("/altitude", "sensor_msgs/msg/Range", typestore=ts)
        for c, t, raw in r.messages():
            if c.id in conns:
                w.write(conns[c.id], t, raw)
            if c.topic == "/odom":
                odo = ts.deserialize_ros1(raw, c.msgtype)
                msg = T["sensor_msgs/msg/Range"](header=odo.header, radiation_type=1,
                                                 field_of_view=0.1, min_range=0.1,
                                                 max_range=50.0, range=3.0)
                w.write(c_alt, t, ts.serialize_ros1(msg, "sensor_msgs/msg/Range"))
    src = BagSource(dst)
    assert src.depth_topic is None and src.altitude_topic == "/altitude"
    frames = list(src)
    assert len(frames) == len(survey)
    down = -(K.rays(np.float64) @ frames[0].pose.rotation.T)[..., 2]
    np.testing.assert_allclose(frames[0].range_m, 3.0 / down, rtol=1e-5)
