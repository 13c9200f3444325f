"""Files for semantic maps and trajectories: NPZ arrays + a JSON sidecar; trajectories also CSV."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import CorruptFileError, UnsupportedFormatError
from ..grid import GridSpec
from ..semantic_map import SemanticMap
from ..trajectory import Trajectory
from .files import check_file, load_npz, save_npz

__all__ = ["load_semantic_map", "load_trajectory", "save_semantic_map", "save_trajectory"]

_CSV_HEADER = ["t_s", "x_m", "y_m", "z_m", "yaw_rad"]


def save_semantic_map(path: str | Path, smap: SemanticMap) -> tuple[Path, Path]:
    """Write ``path.npz`` + ``path.json``."""
    arrays = {"topic_probs": smap.topic_probs, "observed": smap.observed}
    if smap.truth is not None:
        arrays["truth"] = smap.truth
    meta = {"grid": smap.grid.to_dict(), "class_names": smap.class_names,
            "topic_names": smap.topic_names, "reefscout_version": __version__}
    return save_npz(path, arrays, meta, "semantic_map")


def load_semantic_map(path: str | Path) -> SemanticMap:
    arrays, meta = load_npz(path, "semantic_map")
    try:
        return SemanticMap(GridSpec.from_dict(meta["grid"]), arrays["topic_probs"],
                           arrays["observed"], arrays.get("truth"), meta.get("class_names"),
                           meta.get("topic_names"))
    except KeyError as exc:
        raise CorruptFileError(f"semantic map {path} lacks {exc}") from None


def save_trajectory(path: str | Path, traj: Trajectory) -> Path:
    """Write a trajectory as ``.csv`` (columns t_s,x_m,y_m,z_m,yaw_rad) or NPZ + JSON."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        p.parent.mkdir(parents=True, exist_ok=True)
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(_CSV_HEADER)
            for t, (x, y, z), yaw in zip(traj.t_s, traj.xyz_m, traj.yaw_rad, strict=True):
                w.writerow([repr(float(v)) for v in (t, x, y, z, yaw)])
        return p
    npz, _ = save_npz(p, {"t_s": np.asarray(traj.t_s), "xyz_m": np.asarray(traj.xyz_m),
                          "yaw_rad": np.asarray(traj.yaw_rad)},
                      {"reefscout_version": __version__}, "trajectory")
    return npz


def load_trajectory(path: str | Path) -> Trajectory:
    p = Path(path)
    if p.suffix.lower() == ".csv":
        check_file(p, "trajectory")
        with p.open(newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or [c.strip() for c in rows[0]] != _CSV_HEADER:
            raise CorruptFileError(f"{p}: first line is {rows[0] if rows else 'missing'}; "
                                   f"expected the header {','.join(_CSV_HEADER)}")
        try:
            data = np.array([[float(v) for v in r] for r in rows[1:] if r], dtype=np.float64)
        except ValueError as exc:
            raise CorruptFileError(f"{p}: {exc}; expected numbers in every column") from None
        if data.size == 0:
            data = np.zeros((0, 5))
        if data.ndim != 2 or data.shape[1] != 5:
            raise CorruptFileError(f"{p}: rows have {data.shape[-1]} columns; expected 5")
        return Trajectory(data[:, 0], data[:, 1:4], data[:, 4])
    if p.suffix.lower() not in ("", ".npz", ".json"):
        raise UnsupportedFormatError(f"{p}: trajectories are .csv or .npz + .json")
    arrays, _ = load_npz(p, "trajectory")
    try:
        return Trajectory(arrays["t_s"], arrays["xyz_m"], arrays["yaw_rad"])
    except KeyError as exc:
        raise CorruptFileError(f"trajectory {p} lacks array {exc}") from None
