"""Survey paths: boustrophedon ("lawnmower") coverage of a rectangle."""

from __future__ import annotations

import numpy as np

from .._validate import positive_float
from ..errors import ConfigError
from ..trajectory import Trajectory
from .reef import ReefWorld

__all__ = ["lawnmower_xy", "survey_trajectory"]


def lawnmower_xy(extent_xy: tuple[float, float, float, float], spacing_m: float, step_m: float,
                 *, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step_m`` along east-west legs ``spacing_m`` apart over
    ``(xmin, xmax, ymin, ymax)`` shrunk by ``margin_m``.

    Returns ``xy (N, 2)`` and the heading ``yaw (N,)`` (0 going east, pi going west, +-pi/2 on
    the short north-going links between legs).
    """
    spacing_m = positive_float(spacing_m, "spacing_m")
    step_m = positive_float(step_m, "step_m")
    xmin, xmax, ymin, ymax = (float(v) for v in extent_xy)
    xmin, xmax, ymin, ymax = xmin + margin_m, xmax - margin_m, ymin + margin_m, ymax - margin_m
    if xmax <= xmin or ymax < ymin:
        raise ConfigError(f"survey area {extent_xy} minus margin {margin_m} m is empty")
    n_legs = max(1, int(np.floor((ymax - ymin) / spacing_m)) + 1)
    ys = ymin + spacing_m * np.arange(n_legs)
    # vertices of the polyline, then resample at equal arc length
    verts = []
    for i, y in enumerate(ys):
        a, b = (xmin, xmax) if i % 2 == 0 else (xmax, xmin)
        verts += [(a, y), (b, y)]
    v = np.array(verts)
    seg = np.linalg.norm(np.diff(v, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    n = max(1, int(np.floor(s[-1] / step_m)) + 1)
    si = np.minimum(np.arange(n) * step_m, s[-1])
    xy = np.stack([np.interp(si, s, v[:, 0]), np.interp(si, s, v[:, 1])], axis=-1)
    k = np.clip(np.searchsorted(s, si, side="right") - 1, 0, len(seg) - 1)
    d = v[k + 1] - v[k]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return xy, yaw


def survey_trajectory(world: ReefWorld, n_frames: int, *, altitude_m: float = 2.5,
                      spacing_m: float = 2.0, speed_mps: float = 0.5,
                      margin_m: float = 1.0) -> Trajectory:
    """A lawnmower over the whole world with ``n_frames`` equally spaced camera positions at
    ``altitude_m`` above the (local) sea floor, timed at ``speed_mps``."""
    if n_frames < 1:
        raise ConfigError(f"n_frames={n_frames}; expected at least 1")
    altitude_m = positive_float(altitude_m, "altitude_m")
    speed_mps = positive_float(speed_mps, "speed_mps")
    ext = world.grid.extent_xy
    xy, _ = lawnmower_xy(ext, spacing_m, 0.05, margin_m=margin_m)
    total = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
    step = total / max(1, n_frames - 1) if n_frames > 1 else 1.0
    xy, yaw = lawnmower_xy(ext, spacing_m, max(step, 1e-3), margin_m=margin_m)
    xy, yaw = xy[:n_frames], yaw[:n_frames]
    z = world.seafloor_z(xy) + altitude_m
    t = np.arange(len(xy)) * step / speed_mps
    return Trajectory(t, np.column_stack([xy, z]), yaw)
