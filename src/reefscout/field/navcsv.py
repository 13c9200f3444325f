"""Posed RGB-D frames from a folder of images and a navigation CSV (what most AUV and diver
surveys leave behind).

The CSV has a header row; columns are recognised by name (case-insensitive; a unit in brackets
or after an underscore is allowed, ``depth_m``, ``Depth (m)``), or named by option:

=============  ==============================================================================
``image``      the image file of the row (``image``, ``file``, ``filename``); without it the
               images are named by their time stamp (``1694000000.250.jpg``) and poses are
               interpolated to it
``time``       seconds (``t``, ``t_s``, ``time``, ``timestamp``, ``stamp``), or ISO 8601 date
               and time (``2023-06-01T14:03:22.150Z``; without a zone: UTC)
position       ``x``/``y`` metres (``easting``/``northing``), *or* ``lat``/``lon`` degrees
               (WGS 84; projected to the UTM zone of the data through pyproj and kept for
               export, :class:`~reefscout.field.geo.GeoFrame`)
vertical       ``depth`` (m, positive down) or ``z`` (m, up)
``altitude``   m above the sea floor: range from a flat floor when there is no range folder
attitude       ``heading`` or ``yaw`` (degrees clockwise from north, NED), ``roll``,
               ``pitch`` (degrees; ``_rad`` names are radians; absent: level)
=============  ==============================================================================

The camera looks straight down from the vehicle, the image top forward (``mount="down"``), so
a heading of 0 puts north at the top of the image.  Range maps, if any, are paired with the
images by name (:func:`~reefscout.io.pairing.pair_by_name`).  The camera comes from a
calibration file (:func:`~reefscout.field.camera_model.load_camera_file`) or ``hfov_deg``.
"""

from __future__ import annotations

import csv
import datetime
import functools
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._validate import field_of_view, positive_int
from ..camera import CameraIntrinsics, Pose
from ..errors import ConfigError, CorruptFileError, InputError, MissingFileError
from ..frame import Frame
from ..io.files import check_file
from ..io.images import IMAGE_SUFFIXES, load_image
from ..io.pairing import pair_by_name, pair_key
from ..io.ranges import RANGE_SUFFIXES, load_range
from .bags import ReadReport
from .camera_model import CameraModel, load_camera_file, posed_frame
from .geo import GeoFrame, check_latlon
from .poses import PoseTrack
from .records import FrameRecord

__all__ = ["COLUMNS", "NavFolderSource", "vehicle_camera_rotation"]

COLUMNS = {
    "image": ("image", "file", "filename", "image_file", "img", "frame"),
    "time": ("t", "t_s", "time", "timestamp", "stamp", "time_s", "unix_time", "epoch"),
    "x": ("x", "x_m", "easting", "east", "e"),
    "y": ("y", "y_m", "northing", "north", "n"),
    "lat": ("lat", "latitude", "lat_deg"),
    "lon": ("lon", "lng", "long", "longitude", "lon_deg"),
    "depth": ("depth", "depth_m"),
    "z": ("z", "z_m"),
    "altitude": ("altitude", "alt", "altitude_m", "alt_m", "dvl_altitude"),
    "heading": ("heading", "yaw", "heading_deg", "yaw_deg", "yaw_rad", "heading_rad"),
    "roll": ("roll", "roll_deg", "roll_rad"),
    "pitch": ("pitch", "pitch_deg", "pitch_rad"),
}
# vehicle body (NED: x forward, y right, z down) -> camera looking down, image top forward
_R_BODY_CAM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _seconds(v: str) -> float:
    """A time cell in seconds: a number, or an ISO 8601 date and time (POSIX seconds; a
    time without a zone is taken as UTC).  Raises ``ValueError`` for neither."""
    try:
        return float(v)
    except ValueError:
        t = datetime.datetime.fromisoformat(v)
    if t.tzinfo is None:
        t = t.replace(tzinfo=datetime.UTC)
    return t.timestamp()


def vehicle_camera_rotation(heading_rad: float, roll_rad: float = 0.0, pitch_rad: float = 0.0
                            ) -> np.ndarray:
    """Camera -> world (ENU) rotation of a down-looking camera, image top forward, on a
    vehicle with NED attitude (heading clockwise from north, then pitch, then roll)."""
    R_ned = Rotation.from_euler("ZYX", [heading_rad, pitch_rad, roll_rad]).as_matrix()
    R = _NED_TO_ENU @ R_ned @ _R_BODY_CAM
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def _norm(name: str) -> str:
    s = re.sub(r"\s*[\[(].*?[\])]\s*", "", name.strip().lower())
    return re.sub(r"[\s\-]+", "_", s)


class NavFolderSource:
    """Frames from ``images`` (a folder) posed by ``nav_csv``; iterate for frames.

    Parameters
    ----------
    images : folder of images (PNG/JPEG/TIFF)
    nav_csv : the navigation table (see the module docstring)
    ranges : optional folder of range maps paired by name (else ``altitude`` is needed)
    camera : a calibration file, or ``hfov_deg`` for an ideal pinhole
    columns : ``{role: column name}`` to override auto-detection (roles: :data:`COLUMNS`)
    angles : ``"deg"`` or ``"rad"`` for attitude columns without a unit in the name
    depth_kind : ``"range"`` (the range folder holds range along each ray) or ``"z"``
    tolerance_s : largest gap to a navigation row at which a pose is interpolated
    """

    def __init__(self, images: str | Path, nav_csv: str | Path, *,
                 ranges: str | Path | None = None, camera: str | Path | None = None,
                 hfov_deg: float | None = None, columns: dict[str, str] | None = None,
                 angles: str = "deg", depth_kind: str = "range", tolerance_s: float = 0.5,
                 stride: int = 1, max_frames: int | None = None,
                 resample: str | None = None) -> None:
        self.images_dir = Path(images)
        if not self.images_dir.is_dir():
            raise MissingFileError(f"image folder {self.images_dir} does not exist")
        if angles not in ("deg", "rad"):
            raise ConfigError(f"angles={angles!r}; expected 'deg' or 'rad'")
        if depth_kind not in ("z", "range"):
            raise ConfigError(f"depth_kind={depth_kind!r}; expected 'z' or 'range'")
        if camera is None and hfov_deg is None:
            raise InputError("no camera calibration file and no hfov_deg; expected one of them "
                             "for the intrinsics (--camera FILE or --hfov DEG)")
        self.camera = load_camera_file(camera) if camera is not None else None
        if hfov_deg is not None:  # checked now, not at the first frame's intrinsics
            hfov_deg = field_of_view(hfov_deg)
        self.hfov_deg, self.angles, self.depth_kind = hfov_deg, angles, depth_kind
        self.tolerance_s = float(tolerance_s)
        self.stride = positive_int(stride, "stride")
        self.max_frames = None if max_frames is None else positive_int(max_frames, "max_frames")
        self.resample = resample
        self.report = ReadReport()
        self.nav_path = check_file(nav_csv, "navigation CSV")
        self._read_csv(columns or {})
        files = sorted(p for p in self.images_dir.iterdir()
                       if p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith("."))
        if not files:
            raise InputError(f"{self.images_dir} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        self._match_images(files)
        self.range_of: dict[Path, Path] = {}
        if ranges is not None:
            rdir = Path(ranges)
            if not rdir.is_dir():
                raise MissingFileError(f"range folder {rdir} does not exist")
            rngs = sorted(p for p in rdir.iterdir() if p.suffix.lower() in RANGE_SUFFIXES)
            used = {pair_key(p.stem) for p, _ in self._rows}  # range maps of images not used
            rngs = [p for p in rngs if pair_key(p.stem) in used]  # (stride, no row) are left
            self.range_of = dict(pair_by_name([p for p, _ in self._rows], rngs))
        elif self._col.get("altitude") is None:
            raise InputError(f"no range folder and no altitude column in {self.nav_path} "
                             f"(columns: {', '.join(self.header)}); expected one of them")
        self._found_skips = dict(self.report.skipped)  # from matching rows to images

    # -- the table ----------------------------------------------------------------------------
    def _read_csv(self, override: dict[str, str]) -> None:
        with self.nav_path.open(newline="", errors="replace") as fh:
            rows = list(csv.reader(fh))
        rows = [r for r in rows if r and any(c.strip() for c in r)]
        if not rows:
            raise CorruptFileError(f"{self.nav_path} is empty; expected a header and rows")
        self.header = [c.strip() for c in rows[0]]
        norm = [_norm(c) for c in self.header]
        col: dict[str, int | None] = {}
        for role, names in COLUMNS.items():
            if role in override:
                if override[role] not in self.header:
                    raise InputError(f"column {override[role]!r} (for {role}) is not in "
                                     f"{self.nav_path}; it has: {', '.join(self.header)}")
                col[role] = self.header.index(override[role])
                continue
            hits = [i for i, n in enumerate(norm) if n in names]
            if len(hits) > 1:
                raise InputError(f"{self.nav_path}: columns {[self.header[i] for i in hits]} "
                                 f"could all be the {role}; choose one (--column {role}=NAME)")
            col[role] = hits[0] if hits else None
        unknown = set(override) - set(COLUMNS)
        if unknown:
            raise ConfigError(f"unknown column roles {sorted(unknown)}; expected "
                              f"{', '.join(COLUMNS)}")
        self._col = col
        self._unit_rad = {r: self.angles == "rad" if col[r] is None or not re.search(
            r"_(deg|rad)$", norm[col[r]]) else norm[col[r]].endswith("_rad")
            for r in ("heading", "roll", "pitch")}
        body = rows[1:]
        if not body:
            raise CorruptFileError(f"{self.nav_path} has a header but no rows")
        width = len(self.header)
        for n, r in enumerate(body, 2):
            if len(r) != width:
                raise CorruptFileError(f"{self.nav_path} line {n} has {len(r)} fields; the "
                                       f"header has {width}")
        has_xy = col["x"] is not None and col["y"] is not None
        has_ll = col["lat"] is not None and col["lon"] is not None
        if not (has_xy or has_ll):
            raise InputError(f"{self.nav_path} has no position columns (x/y in metres or "
                             f"lat/lon in degrees); it has: {', '.join(self.header)}")
        if col["image"] is None and col["time"] is None:
            raise InputError(f"{self.nav_path} has neither an image column nor a time column; "
                             f"expected one to match rows to images (columns: "
                             f"{', '.join(self.header)})")

        def num(role: str, default: float | None = None) -> np.ndarray:
            i = col[role]
            if i is None:
                return np.full(len(body), np.nan if default is None else default)
            parse = _seconds if role == "time" else float
            out = np.empty(len(body))
            for k, r in enumerate(body):
                v = r[i].strip()
                try:
                    out[k] = parse(v) if v else np.nan
                except ValueError:
                    what = ("a number of seconds or an ISO 8601 time" if role == "time"
                            else "a number")
                    raise CorruptFileError(f"{self.nav_path} line {k + 2}, column "
                                           f"{self.header[i]!r}: {v!r} is not {what}"
                                           ) from None
            return out

        if has_ll:
            lat, lon = check_latlon(num("lat"), num("lon"))
            self.geo = GeoFrame.for_latlon(lat, lon)
            xy = self.geo.to_local(lat, lon)
        else:
            xy = np.stack([num("x"), num("y")], axis=-1)
            self.geo = GeoFrame.local()
        if col["depth"] is not None:
            z = -num("depth")
        elif col["z"] is not None:
            z = num("z")
        else:
            z = np.zeros(len(body))
            self.report.notes.append("no depth or z column: the vehicle is taken at z = 0")
        ang = {}
        for r in ("heading", "roll", "pitch"):
            v = num(r, 0.0)
            ang[r] = v if self._unit_rad[r] else np.radians(v)
        self._t = num("time") if col["time"] is not None else None
        self._alt = num("altitude") if col["altitude"] is not None else None
        self._pos = np.column_stack([xy, z])
        self._ang = ang
        self._names = [r[col["image"]].strip() for r in body] if col["image"] is not None \
            else None
        bad = ~np.all(np.isfinite(self._pos), axis=1)
        if bad.all():
            raise CorruptFileError(f"{self.nav_path}: no row has a finite position")

    def _rotation(self, k: int) -> np.ndarray:
        return vehicle_camera_rotation(self._ang["heading"][k], self._ang["roll"][k],
                                       self._ang["pitch"][k])

    def _match_images(self, files: list[Path]) -> None:
        """``self._rows``: (image path, row index or stamp) for each image used."""
        rows: list[tuple[Path, Any]] = []
        if self._names is not None:
            by_name = {p.name: p for p in files} | {p.stem: p for p in files}
            missing = [n for n in self._names if n not in by_name and Path(n).name not in by_name]
            if len(missing) == len(self._names):
                raise InputError(f"none of the {len(self._names)} images named in "
                                 f"{self.nav_path} is in {self.images_dir} (first: "
                                 f"{self._names[0]!r}; the folder has {files[0].name!r}, ...): "
                                 "the CSV does not match the images")
            for _ in missing:
                self.report.skip("CSV rows naming an image that is not in the folder")
            for k, n in enumerate(self._names):
                p = by_name.get(n) or by_name.get(Path(n).name)
                if p is not None:
                    rows.append((p, k))
            listed = {p for p, _ in rows}
            for _ in (p for p in files if p not in listed):
                self.report.skip("images not named in the CSV")
        else:
            t = self._t
            quat = Rotation.from_matrix(np.stack([self._rotation(k) for k in range(len(t))]))
            self._track = PoseTrack(t, self._pos, quat.as_quat(), tolerance_s=self.tolerance_s,
                                    name=str(self.nav_path))
            stamps = []
            for p in files:
                try:
                    stamps.append((float(p.stem), p))
                except ValueError:
                    raise InputError(f"{self.nav_path} has no image column, so images must be "
                                     f"named by their time stamp in seconds; {p.name} is not"
                                     ) from None
            stamps.sort()
            lo, hi = self._track.span_s
            if all(s < lo - self.tolerance_s or s > hi + self.tolerance_s for s, _ in stamps):
                raise InputError(f"the images' stamps ({stamps[0][0]:.3f}..{stamps[-1][0]:.3f} "
                                 f"s) lie outside the navigation's ({lo:.3f}..{hi:.3f} s): "
                                 "the CSV does not match the images")
            rows = [(p, s) for s, p in stamps]
        self._rows = rows[::self.stride]

    # -- frames -------------------------------------------------------------------------------
    def __len__(self) -> int:
        n = len(self._rows)
        return n if self.max_frames is None else min(n, int(self.max_frames))

    def positions_m(self) -> np.ndarray:
        """``(N, 3)`` navigation positions (m, local frame), for the survey's extent."""
        return self._pos[np.all(np.isfinite(self._pos), axis=1)]

    def info(self) -> dict[str, Any]:
        x, y, z = self._pos.T
        fin = np.all(np.isfinite(self._pos), axis=1)
        out = {"source": str(self.nav_path), "kind": "image folder + navigation CSV",
               "images": len(self._rows), "rows": len(self._pos),
               "columns": {r: self.header[i] for r, i in self._col.items() if i is not None},
               "crs": self.geo.crs,
               "extent": {"x_m": [float(x[fin].min()), float(x[fin].max())],
                          "y_m": [float(y[fin].min()), float(y[fin].max())],
                          "z_m": [float(z[fin].min()), float(z[fin].max())]},
               "notes": list(self.report.notes)}
        if self._t is not None:
            t = self._t[np.isfinite(self._t)]
            out |= {"start_s": float(t.min()), "end_s": float(t.max()),
                    "duration_s": float(t.max() - t.min()),
                    "rate_hz": round(len(t) / max(float(t.max() - t.min()), 1e-9), 3)}
        return out

    def __iter__(self) -> Iterator[Frame]:
        """Decoded frames: :meth:`records`, each read and decoded."""
        for rec in self.records():
            yield rec.frame()

    def records(self) -> Iterator[FrameRecord]:
        """The folder's images, placed by the navigation table and not yet read: each
        :class:`~reefscout.field.records.FrameRecord` reads its image and range files in
        :meth:`~reefscout.field.records.FrameRecord.frame`."""
        self.report = ReadReport(skipped=dict(self._found_skips), notes=list(self.report.notes))
        t_prev = -math.inf
        for path, key in self._rows:
            if self.max_frames is not None and self.report.frames >= self.max_frames:
                return
            self.report.images += 1
            if self._names is not None:
                k = key
                t = float(self._t[k]) if self._t is not None else float(self.report.images - 1)
                pos = self._pos[k]
                if not np.all(np.isfinite(pos)) or not np.isfinite(t):
                    self.report.skip("rows with NaN position or time")
                    continue
                if t <= t_prev:
                    self.report.skip("rows whose time does not increase")
                    continue
                pose = Pose(self._rotation(k), pos)
                alt = None if self._alt is None else float(self._alt[k])
            else:
                t = float(key)
                pose = self._track.at(t)
                if pose is None:
                    self.report.skip("images without a navigation row within tolerance_s")
                    continue
                alt = None
                if self._alt is not None:
                    ok = np.isfinite(self._alt) & np.isfinite(self._t)
                    alt = float(np.interp(t, self._t[ok], self._alt[ok]))
            t_prev = t
            if path not in self.range_of and (alt is None or not np.isfinite(alt) or alt <= 0):
                self.report.skip("images without a valid altitude")
                continue
            if self.report.t0_s is None:
                self.report.t0_s = t
            self.report.frames += 1
            ts = t - self.report.t0_s
            yield FrameRecord(ts, pose, self.camera.intrinsics if self.camera else None,
                              path.name, functools.partial(self._decode, path, pose, alt, ts))

    def _decode(self, path: Path, pose: Pose, alt: float | None, ts: float) -> Frame:
        rgb = load_image(path)
        cam = self.camera or CameraModel.pinhole(
            CameraIntrinsics.from_fov(rgb.shape[1], rgb.shape[0], self.hfov_deg))
        if rgb.shape[:2] != cam.intrinsics.shape:
            raise InputError(f"{path.name} is {rgb.shape[1]}x{rgb.shape[0]} but the camera "
                             f"calibration is for {cam.intrinsics.width}x"
                             f"{cam.intrinsics.height}")
        r = load_range(self.range_of[path])[0] if path in self.range_of else None
        return posed_frame(cam, rgb, r, pose, ts, depth_kind=self.depth_kind,
                           resample=self.resample, altitude_m=alt)


def camera_attitude(R: np.ndarray) -> tuple[float, float, float]:
    """``(heading, roll, pitch)`` in radians (NED) of a vehicle whose down-looking camera has
    camera -> world rotation ``R``: the inverse of :func:`vehicle_camera_rotation`."""
    R_ned = _NED_TO_ENU.T @ np.asarray(R, dtype=np.float64) @ _R_BODY_CAM.T
    heading, pitch, roll = Rotation.from_matrix(R_ned).as_euler("ZYX")
    return float(heading), float(roll), float(pitch)


def write_nav_folder(frames, folder: str | Path, *, geo: GeoFrame | None = None,
                     t0_s: float = 1.7e9, image_suffix: str = ".png") -> Path:
    """Write frames as ``folder/images/NNNNNN.png``, ``folder/ranges/NNNNNN_range.tif`` and
    ``folder/nav.csv`` (image, time, x/y or lat/lon with ``geo``, depth, heading, roll, pitch
    in degrees): the layout :class:`NavFolderSource` reads.  Written under a temporary name and
    renamed when complete."""
    import shutil

    from ..io.images import save_image
    from ..io.ranges import save_range

    out = Path(folder)
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "images").mkdir(parents=True)
    (tmp / "ranges").mkdir()
    latlon = geo is not None and geo.is_geographic
    head = ["image", "time", *(("lat", "lon") if latlon else ("x", "y")), "depth",
            "heading_deg", "roll_deg", "pitch_deg"]
    with (tmp / "nav.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for i, f in enumerate(frames):
            if f.pose is None:
                raise ConfigError("every frame needs a pose to go into a navigation CSV")
            name = f"{i:06d}{image_suffix}"
            save_image(tmp / "images" / name, f.image)
            save_range(tmp / "ranges" / f"{i:06d}_range.tif", f.range_m, f.valid)
            x, y, z = f.pose.translation
            pos = geo.to_latlon([[x, y]])[0] if latlon else (x, y)
            hd, rl, pt = (math.degrees(a) for a in camera_attitude(f.pose.rotation))
            w.writerow([name, repr(t0_s + float(f.timestamp_s)),
                        *(repr(float(v)) for v in pos), repr(float(-z)),
                        repr(hd), repr(rl), repr(pt)])
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return out
