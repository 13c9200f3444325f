"""Survey paths: boustrophedon ("lawnmower") coverage of a rectangle."""

from __future__ import annotations

import numpy as np

from .._validate import positive_float, positive_int
from ..errors import ConfigError
from ..trajectory import Trajectory
from .reef import ReefWorld

__all__ = ["lawnmower_xy", "survey_trajectory"]


def _lawnmower_vertices(extent_xy: tuple[float, float, float, float], spacing_m: float,
                        margin_m: float) -> np.ndarray:
    """Corner points ``(M, 2)`` of the boustrophedon polyline."""
    spacing_m = positive_float(spacing_m, "spacing_m")
    xmin, xmax, ymin, ymax = (float(v) for v in extent_xy)
    xmin, xmax, ymin, ymax = xmin + margin_m, xmax - margin_m, ymin + margin_m, ymax - margin_m
    if xmax <= xmin or ymax < ymin:
        raise ConfigError(f"survey area {extent_xy} minus margin {margin_m} m is empty")
    n_legs = max(1, int(np.floor((ymax - ymin) / spacing_m)) + 1)
    verts = []
    for i, y in enumerate(ymin + spacing_m * np.arange(n_legs)):
        a, b = (xmin, xmax) if i % 2 == 0 else (xmax, xmin)
        verts += [(a, y), (b, y)]
    return np.array(verts)


def _sample_polyline(v: np.ndarray, si: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and headings at arc lengths ``si`` along the polyline ``v``."""
    seg = np.linalg.norm(np.diff(v, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    si = np.clip(si, 0, s[-1])
    xy = np.stack([np.interp(si, s, v[:, 0]), np.interp(si, s, v[:, 1])], axis=-1)
    k = np.clip(np.searchsorted(s, si, side="right") - 1, 0, len(seg) - 1)
    d = v[k + 1] - v[k]
    return xy, np.arctan2(d[:, 1], d[:, 0])


def _length(v: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(v, axis=0), axis=1).sum())


def lawnmower_xy(extent_xy: tuple[float, float, float, float], spacing_m: float, step_m: float,
                 *, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step_m`` along east-west legs ``spacing_m`` apart over
    ``(xmin, xmax, ymin, ymax)`` shrunk by ``margin_m``.

    Returns ``xy (N, 2)`` and the heading ``yaw (N,)`` (0 going east, pi going west, +-pi/2 on
    the short north-going links between legs).
    """
    step_m = positive_float(step_m, "step_m")
    v = _lawnmower_vertices(extent_xy, spacing_m, margin_m)
    n = max(1, int(np.floor(_length(v) / step_m)) + 1)
    return _sample_polyline(v, np.arange(n) * step_m)


def survey_trajectory(world: ReefWorld, n_frames: int, *, altitude_m: float = 2.5,
                      spacing_m: float = 2.0, speed_mps: float = 0.5,
                      margin_m: float = 1.0) -> Trajectory:
    """A lawnmower over the whole world with ``n_frames`` camera positions equally spaced from
    its start to its end, at ``altitude_m`` above the (local) sea floor, timed at
    ``speed_mps``."""
    n_frames = positive_int(n_frames, "n_frames")
    altitude_m = positive_float(altitude_m, "altitude_m")
    speed_mps = positive_float(speed_mps, "speed_mps")
    v = _lawnmower_vertices(world.grid.extent_xy, spacing_m, margin_m)
    si = np.linspace(0.0, _length(v), n_frames) if n_frames > 1 else np.zeros(1)
    xy, yaw = _sample_polyline(v, si)
    z = world.seafloor_z(xy) + altitude_m
    return Trajectory(si / speed_mps, np.column_stack([xy, z]), yaw)
