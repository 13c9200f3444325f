"""Field-data benchmarks (issue #25): reading a dive bag against ``rosbags``' own generic
deserialise-everything loop, and ``survey map`` end to end (frames/s, peak memory) on bags of
1000 and 4000 frames, idle and beside a busy process.

The bags are real imagery: the six FLSea RGB-D frames in ../shared/data (Mediterranean canyon,
968 x 608) resized to 1280 x 960 with their range maps, each frame a different crop and
flip so that the topic model sees a changing scene; JPEG ``CompressedImage`` (quality 90),
32FC1 depth (REP 118 z), ``CameraInfo``, and ``Odometry`` at 10 Hz for images at 2 Hz.  A
dive's bag also carries what the map does not need: the bench bag adds an IMU at 100 Hz and a
second (stereo right) JPEG camera, as a vehicle records them.  The reading peer is given both
bags: the full one, and one with only the topics the map reads.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.data import shared_data_dir

OUT = Path("bench-results/field")
SEED = 7
W, H = 1280, 960


def _frames_source():
    """Six real RGB-D frames at ``W x H`` (image uint8 RGB, z-depth float32)."""
    from reefscout.camera import CameraIntrinsics
    from reefscout.io import load_image, load_range

    d = shared_data_dir()
    if d is None:
        return None
    K = CameraIntrinsics.from_fov(W, H, 70.0)
    out = []
    for p in sorted((d / "flsea" / "rgb").glob("*.tiff")):
        img = load_image(p)
        r, _ = load_range(d / "flsea" / "depth" / f"{p.stem}_depth.tif")
        img = cv2.resize(img, (W + 64, H + 48), interpolation=cv2.INTER_AREA)
        r = cv2.resize(r, (W + 64, H + 48), interpolation=cv2.INTER_NEAREST)
        out.append((np.clip(np.round(img * 255), 0, 255).astype(np.uint8), r))
    return K, out


def write_dive_bag(path: Path, n: int, *, extras: bool = True, size=(W, H)) -> Path:
    """A ROS 1 bag of ``n`` frames (see the module docstring)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from reefscout.camera import CameraIntrinsics, Pose
    from reefscout.field.bag_writer import _info_msg, _pose_msg

    _, src = _frames_source()
    w, h = size
    K = CameraIntrinsics.from_fov(w, h, 70.0)
    rz = K.rays(np.float32)[..., 2]
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    rng = np.random.default_rng(SEED)
    jpegs = []
    for img, _ in src:  # pre-encoded crops: the bench measures reading, not writing
        for k in range(4):
            y, x = rng.integers(0, 48), rng.integers(0, 64)
            crop = img[y:y + H, x:x + W]
            crop = crop[:, ::-1] if k % 2 else crop
            crop = cv2.resize(crop, (w, h), interpolation=cv2.INTER_AREA)
            _ok, buf = cv2.imencode(".jpg", cv2.cvtColor(crop, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 90])
            jpegs.append(buf.reshape(-1))
    depths = []
    for _, r in src:
        z = cv2.resize(r[:H, :W], (w, h), interpolation=cv2.INTER_NEAREST)
        depths.append((np.where(z > 0, z * rz, 0)).astype("<f4"))
    with Writer(path) as wr:
        c_img = wr.add_connection("/camera/image/compressed", "sensor_msgs/msg/CompressedImage",
                                  typestore=ts)
        c_dep = wr.add_connection("/camera/depth", "sensor_msgs/msg/Image", typestore=ts)
        c_inf = wr.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo",
                                  typestore=ts)
        c_odo = wr.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        if extras:
            c_imu = wr.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
            c_right = wr.add_connection("/camera/right/image/compressed",
                                        "sensor_msgs/msg/CompressedImage", typestore=ts)
        t0 = 1.7e9

        def header(t, fid="camera"):
            sec = int(np.floor(t))
            return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](
                sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=fid)

        cols = 40
        for i in range(n):
            t = t0 + 0.5 * i
            row, col = divmod(i, cols)
            x = (col if row % 2 == 0 else cols - 1 - col) * 1.0
            for k in range(5):  # odometry at 10 Hz around the image stamp
                tk = t + 0.1 * (k - 2)
                pose = Pose.look_down(x + 0.2 * (k - 2) * (1 if row % 2 == 0 else -1),
                                      row * 3.0, -10.0)
                msg = _pose_msg(T, header(tk, "map"), pose, "odometry", True)
                wr.write(c_odo, round(tk * 1e9), ts.serialize_ros1(msg, "nav_msgs/msg/Odometry"))
            ns = round(t * 1e9)
            h_ = header(t)
            wr.write(c_img, ns, ts.serialize_ros1(T["sensor_msgs/msg/CompressedImage"](
                header=h_, format="jpeg", data=jpegs[i % len(jpegs)]),
                "sensor_msgs/msg/CompressedImage"))
            d = depths[i % len(depths)]
            wr.write(c_dep, ns, ts.serialize_ros1(T["sensor_msgs/msg/Image"](
                header=h_, height=h, width=w, encoding="32FC1", is_bigendian=0, step=w * 4,
                data=d.view(np.uint8).reshape(-1)), "sensor_msgs/msg/Image"))
            wr.write(c_inf, ns, ts.serialize_ros1(_info_msg(T, h_, K, True),
                                                  "sensor_msgs/msg/CameraInfo"))
            if extras:
                wr.write(c_right, ns, ts.serialize_ros1(T["sensor_msgs/msg/CompressedImage"](
                    header=h_, format="jpeg", data=jpegs[(i + 7) % len(jpegs)]),
                    "sensor_msgs/msg/CompressedImage"))
                for k in range(50):
                    tk = t + 0.01 * k
                    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
                    v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81)
                    msg = T["sensor_msgs/msg/Imu"](header=header(tk, "imu"), orientation=q,
                                                   orientation_covariance=np.zeros(9),
                                                   angular_velocity=v,
                                                   angular_velocity_covariance=np.zeros(9),
                                                   linear_acceleration=v,
                                                   linear_acceleration_covariance=np.zeros(9))
                    wr.write(c_imu, round(tk * 1e9), ts.serialize_ros1(msg,
                                                                      "sensor_msgs/msg/Imu"))
    return path


def generic_loop(path: Path) -> tuple[float, int]:
    """rosbags' own way: open with AnyReader and deserialise every message."""
    from rosbags.highlevel import AnyReader

    t0 = time.perf_counter()
    n = 0
    with AnyReader([path]) as r:
        for conn, _, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
            n += conn.topic == "/camera/image/compressed"
    return time.perf_counter() - t0, n


def generic_decoding(path: Path) -> tuple[float, int]:
    """rosbags' generic loop that also decodes what a frame needs, as a script that wants
    images must: every message deserialised, every image (both cameras) JPEG-decoded, every
    depth image viewed as float32."""
    from rosbags.highlevel import AnyReader

    t0 = time.perf_counter()
    n = 0
    with AnyReader([path]) as r:
        for conn, _, raw in r.messages():
            msg = r.deserialize(raw, conn.msgtype)
            if conn.msgtype == "sensor_msgs/msg/CompressedImage":
                cv2.imdecode(np.asarray(msg.data), cv2.IMREAD_COLOR)
                n += conn.topic == "/camera/image/compressed"
            elif conn.msgtype == "sensor_msgs/msg/Image":
                np.asarray(msg.data).view("<f4").reshape(msg.height, msg.width)
    return time.perf_counter() - t0, n


def ours(path: Path) -> tuple[float, int]:
    """reefscout's reader to decoded, posed RGB-D frames."""
    from reefscout.field import BagSource

    t0 = time.perf_counter()
    n = sum(1 for _ in BagSource(path, image_topic="/camera/image/compressed"))
    return time.perf_counter() - t0, n


def ours_placed(path: Path) -> tuple[float, int]:
    """reefscout's reader to placed frames (stamp, interpolated pose, matched depth; the
    pixels decoded on demand: ``BagSource.records``), opening included."""
    from reefscout.field import BagSource

    t0 = time.perf_counter()
    n = sum(1 for _ in BagSource(path, image_topic="/camera/image/compressed").records())
    return time.perf_counter() - t0, n


def storage_copies(ros1: Path, tmp: Path) -> dict[str, Path]:
    """The bag ``ros1`` converted by ``rosbags-convert``: to ROS 2 SQLite and MCAP storage
    (uncompressed, the converter's defaults), to MCAP with zstd chunks, to SQLite with each
    message zstd-compressed (rosbag2's ``--compression-mode message``), and to ROS 1 with
    lz4 chunks (``rosbag record --lz4``)."""
    conv = Path(sys.executable).with_name("rosbags-convert")
    bags = {}
    for name, dst, extra in (
            ("ROS 2 SQLite", f"{ros1.stem}_sqlite3", ["--dst-storage", "sqlite3"]),
            ("ROS 2 MCAP", f"{ros1.stem}_mcap", ["--dst-storage", "mcap"]),
            ("ROS 2 MCAP, zstd chunks", f"{ros1.stem}_zstd",
             ["--dst-storage", "mcap", "--compress", "zstd", "--compress-mode", "storage"]),
            ("ROS 2 SQLite, zstd per message", f"{ros1.stem}_msgz",
             ["--dst-storage", "sqlite3", "--compress", "zstd", "--compress-mode", "message"]),
            ("ROS 1, lz4 chunks", f"{ros1.stem}_lz4.bag", ["--compress", "lz4"])):
        subprocess.run([str(conv), "--src", str(ros1), "--dst", str(tmp / dst), *extra],
                       check=True, capture_output=True)
        bags[f"the same as {name}"] = tmp / dst
    return bags


def reading_rows(bags: dict[str, Path], reps: int = 3, decoded: bool = True) -> list[dict]:
    """Frames/s of the two peers and of reefscout's reader, each the median of ``reps``
    interleaved runs over each bag (the VM's speed drifts within a minute); ``decoded``:
    also the rows of decoded frames."""
    rows = []
    for name, bag in bags.items():
        runs = {k: [] for k in ("generic", "decoding", "placed", "decoded")}
        for _ in range(reps):
            for k, fn in (("generic", generic_loop), ("decoding", generic_decoding),
                          ("placed", ours_placed), ("decoded", ours)):
                if k in ("decoding", "decoded") and not decoded:
                    continue
                t, n = fn(bag)  # (n: the bag's images, the same for every reader)
                runs[k].append(n / t)
        fps = {k: float(np.median(v)) for k, v in runs.items() if v}
        rows.append(dict(name=f"read {n} frames 1280x960, {name}: reefscout frames placed/s "
                              "(posed, depth matched, pixels decoded on demand)",
                         value=fps["placed"], unit="frames/s",
                         baseline=f"rosbags deserialise-everything {fps['generic']:.1f} frames/s",
                         ratio=f"{fps['placed'] / fps['generic']:.2f}x (target >= 3x)"))
        if not decoded:
            continue
        rows.append(dict(name=f"read {n} frames 1280x960, {name}: reefscout frames decoded/s "
                              "(undistorted, posed float RGB-D)",
                         value=fps["decoded"], unit="frames/s",
                         baseline=f"rosbags' loop + JPEG/depth decoding {fps['decoding']:.1f} "
                                  "frames/s",
                         ratio=f"{fps['decoded'] / fps['decoding']:.2f}x"))
    return rows


_CHILD = r"""
import json, resource, sys, time
from reefscout.field import BagSource
from reefscout.experiments.survey_map import map_survey
src = BagSource(sys.argv[1])
t0 = time.perf_counter()
out = map_survey(src, sys.argv[2], seed=7, checkpoint_every=10**9)
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "frames": src.report.frames,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def survey_map_child(bag: Path, out: Path, *, busy: bool = False) -> dict:
    """``map_survey`` in a fresh process (its own peak RSS), optionally beside a busy one."""
    import json

    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    try:
        p = subprocess.run([sys.executable, "-c", _CHILD, str(bag), str(out)], env=env,
                           capture_output=True, text=True, check=True)
    finally:
        if hog is not None:
            hog.kill()
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(reading_only: bool = False) -> int:
    """All field benchmarks; ``reading_only`` (``--reading``): the reading rows alone."""
    console = Console()
    if _frames_source() is None:
        console.print("field benchmarks skipped: ../shared/data (FLSea frames) not found")
        return 0
    rows = []
    with tempfile.TemporaryDirectory(dir=os.environ.get("REEFSCOUT_BENCH_TMP")) as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        full = write_dive_bag(tmp / "dive1000.bag", 1000)
        lean = write_dive_bag(tmp / "lean1000.bag", 1000, extras=False)
        console.print(f"wrote the 1000-frame bags in {time.perf_counter() - t0:.0f} s "
                      f"({full.stat().st_size / 1e9:.2f} / {lean.stat().st_size / 1e9:.2f} GB)")
        rows += reading_rows({"full dive bag (+ IMU 100 Hz, stereo right)": full,
                              "bag of the needed topics only": lean})
        # the lean bag in ROS 2's storages and compressed (placed frames only)
        rows += reading_rows(storage_copies(lean, tmp), decoded=False)
        if reading_only:
            report(rows, "reefscout field-data benchmarks (reading)", OUT / "reading",
                   {"bags": "FLSea frames at 1280x960, JPEG q90 + 32FC1 + odometry 10 Hz, "
                            "2 Hz images"}, console)
            return 0
        runs = {}
        for busy in (False, True):
            r = survey_map_child(lean, tmp / f"map{int(busy)}", busy=busy)
            runs[busy] = r
            fps = r["frames"] / r["wall"]
            rows.append(dict(name=f"survey map, 1000 frames 1280x960 (JPEG + 32FC1 + odometry)"
                                  f", end to end{' beside a busy process' if busy else ''}",
                             value=fps, unit="frames/s", baseline="target 10 frames/s",
                             ratio=f"{fps / 10:.2f}x target; peak RSS {r['rss_mb']:.0f} MB"))
        (tmp / "dive1000.bag").unlink()
        for copy in tmp.glob("lean1000_*"):
            shutil.rmtree(copy) if copy.is_dir() else copy.unlink()
        four = write_dive_bag(tmp / "lean4000.bag", 4000, extras=False)
        r4 = survey_map_child(four, tmp / "map4000")
        rows.append(dict(name="survey map peak RSS, 4000 frames", value=r4["rss_mb"], unit="MB",
                         baseline=f"1000 frames {runs[False]['rss_mb']:.0f} MB",
                         ratio=f"{r4['rss_mb'] / runs[False]['rss_mb']:.2f}x for 4x the frames"
                               f" ({r4['frames'] / r4['wall']:.1f} frames/s)"))
    report(rows, "reefscout field-data benchmarks", OUT,
           {"bags": "FLSea frames at 1280x960, JPEG q90 + 32FC1 + odometry 10 Hz, 2 Hz images"},
           console)
    return 0


if __name__ == "__main__":
    sys.exit(main(reading_only="--reading" in sys.argv[1:]))
