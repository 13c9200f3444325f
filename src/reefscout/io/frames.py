"""Loading single RGB-D frames and reading/writing folders of frames.

A frame folder holds::

    folder.json            kind, format version, intrinsics, water, world, reefscout version
    index.jsonl            one JSON line per frame: name, t_s, pose (appended as frames arrive,
                           so an interrupted run keeps every frame it wrote)
    NNNNNN.png             the measured image (8- or 16-bit)
    NNNNNN_range.tif       float32 range in metres, 0 = invalid
    NNNNNN_J.png           (rendered frames) true colour, 16-bit
    NNNNNN_labels.png      (rendered frames) class index + 1 as uint16 (0 = none)
    NNNNNN_targets.png     (rendered frames) target mask, 0/255
    trajectory.csv         written on close: t_s, x_m, y_m, z_m, yaw_rad
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .. import __version__
from ..camera import CameraIntrinsics, Pose
from ..errors import CorruptFileError, MissingFileError
from ..frame import Frame, FrameTruth
from ..trajectory import Trajectory
from .files import FORMAT_VERSION, check_file, read_json, write_json
from .images import load_image, save_image
from .maps import save_trajectory
from .ranges import load_range, save_range

__all__ = ["FrameFolder", "FrameWriter", "load_frame"]


def load_frame(image_path: str | Path, range_path: str | Path, *, resample: str | None = None,
               pose: Pose | None = None, intrinsics: CameraIntrinsics | None = None,
               timestamp_s: float = 0.0) -> Frame:
    """Load an image and its range map as a :class:`Frame`.

    A size mismatch raises :class:`~reefscout.errors.ShapeError` unless ``resample="nearest"``
    is given (the range map is then resampled to the image size).
    """
    img = load_image(image_path)
    r, _valid = load_range(range_path)
    return Frame.from_arrays(img, r, pose=pose, intrinsics=intrinsics, timestamp_s=timestamp_s,
                             resample=resample)


class FrameWriter:
    """Write frames into a folder one at a time (use as a context manager)."""

    def __init__(self, folder: str | Path, *, meta: dict[str, Any] | None = None,
                 image_bits: int = 8) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.image_bits = image_bits
        self.meta = dict(meta or {})
        self._n = 0
        self._intrinsics: CameraIntrinsics | None = None
        self._traj: list[tuple[float, np.ndarray, float]] = []
        self._index = (self.folder / "index.jsonl").open("w")
        self._write_header()

    def _write_header(self) -> None:
        write_json(self.folder / "folder.json", {
            "kind": "frames", "format_version": FORMAT_VERSION, "reefscout_version": __version__,
            "intrinsics": self._intrinsics.to_dict() if self._intrinsics else None,
            **self.meta})

    def write(self, frame: Frame) -> str:
        name = f"{self._n:06d}"
        save_image(self.folder / f"{name}.png", frame.image, bits=self.image_bits)
        save_range(self.folder / f"{name}_range.tif", frame.range_m, frame.valid)
        if frame.truth is not None:
            t = frame.truth
            save_image(self.folder / f"{name}_J.png", t.J, bits=16)
            cv2.imwrite(str(self.folder / f"{name}_labels.png"),
                        (t.labels.astype(np.int32) + 1).astype(np.uint16))
            cv2.imwrite(str(self.folder / f"{name}_targets.png"),
                        t.target_mask.astype(np.uint8) * 255)
        if frame.intrinsics is not None and self._intrinsics is None:
            self._intrinsics = frame.intrinsics
            self._write_header()
        entry = {"name": name, "t_s": frame.timestamp_s,
                 "pose": frame.pose.to_dict() if frame.pose else None,
                 "truth": frame.truth is not None,
                 "water": frame.truth.water if frame.truth is not None and self._n == 0 else None}
        self._index.write(json.dumps(entry) + "\n")
        self._index.flush()
        if frame.pose is not None:
            self._traj.append((frame.timestamp_s, frame.pose.translation, frame.pose.yaw_rad))
        self._n += 1
        return name

    def close(self) -> None:
        if not self._index.closed:
            self._index.close()
            if self._traj:
                t = np.array([e[0] for e in self._traj])
                xyz = np.array([e[1] for e in self._traj])
                yaw = np.array([e[2] for e in self._traj])
                save_trajectory(self.folder / "trajectory.csv", Trajectory(t, xyz, yaw))

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return self._n


class FrameFolder:
    """Read a frame folder lazily: ``len(folder)``, ``folder[i]``, ``for frame in folder``."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise MissingFileError(f"frame folder {self.folder} does not exist")
        self.meta = read_json(self.folder / "folder.json", "frame folder header")
        if self.meta.get("kind") != "frames":
            raise CorruptFileError(f"{self.folder}/folder.json describes a "
                                   f"{self.meta.get('kind')!r}; expected 'frames'")
        intr = self.meta.get("intrinsics")
        self.intrinsics = CameraIntrinsics.from_dict(intr) if intr else None
        index = check_file(self.folder / "index.jsonl", "frame index")
        self.entries: list[dict[str, Any]] = []
        for n, line in enumerate(index.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                self.entries.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise CorruptFileError(f"{index} line {n} is not valid JSON ({exc})") from None

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Frame:
        e = self.entries[i]
        name = e["name"]
        img = load_image(self.folder / f"{name}.png")
        r, valid = load_range(self.folder / f"{name}_range.tif")
        truth = None
        if e.get("truth"):
            J = load_image(self.folder / f"{name}_J.png")
            lab = cv2.imread(str(check_file(self.folder / f"{name}_labels.png", "labels")),
                             cv2.IMREAD_UNCHANGED)
            tgt = cv2.imread(str(check_file(self.folder / f"{name}_targets.png", "targets")),
                             cv2.IMREAD_UNCHANGED)
            if lab is None or tgt is None:
                raise CorruptFileError(f"truth images of frame {name} in {self.folder} are "
                                       "corrupt")
            water = self.entries[0].get("water") or {}
            truth = FrameTruth(J, lab.astype(np.int16) - 1, tgt > 0, water)
        pose = Pose.from_dict(e["pose"]) if e.get("pose") else None
        return Frame(img, r, valid, pose, self.intrinsics, float(e.get("t_s", 0.0)), truth)
