"""A plan as a vehicle mission: a QGroundControl ``.plan`` (JSON) and a MAVLink waypoint file
(``QGC WPL 110``, what ArduSub, Mission Planner and pymavlink's ``mavwp`` load).

Waypoints are ``MAV_CMD_NAV_WAYPOINT`` (16) in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (3): latitude,
longitude (WGS 84) and altitude relative to the surface, which for a submarine is minus the
depth.  The plan's cell path is thinned to its turning points (collinear cells dropped), so a
lawnmower leg is two waypoints.  Vehicle missions need latitude/longitude: a survey navigated
in local metres needs its origin (:meth:`~reefscout.field.geo.GeoFrame.at_origin`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..grid import GridSpec
from .geo import GeoFrame

__all__ = ["plan_waypoints", "write_qgc_plan", "write_waypoints"]

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SUBMARINE = 12


def turning_points(cells: np.ndarray) -> np.ndarray:
    """The cells of a path where its direction changes (first and last kept)."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(c) <= 2:
        return c
    d = np.diff(c, axis=0)
    keep = np.ones(len(c), bool)
    keep[1:-1] = np.any(d[1:] != d[:-1], axis=1)
    return c[keep]


def plan_waypoints(grid: GridSpec, geo: GeoFrame, cells, depth_m: float) -> np.ndarray:
    """``(N, 3)`` latitude, longitude, altitude (= -depth) of the plan's turning points."""
    if not geo.is_geographic:
        raise ConfigError("a vehicle mission needs latitude/longitude, and this survey is in "
                          "local metres; give the origin's position (--origin LAT,LON)")
    if not np.isfinite(depth_m) or depth_m < 0:
        raise ConfigError(f"depth_m={depth_m}; expected a depth >= 0 m below the surface")
    tp = turning_points(cells)
    if len(tp) == 0:
        raise ConfigError("the plan is empty; expected at least one cell")
    ll = geo.to_latlon(grid.cell_to_world(tp))
    return np.column_stack([ll, np.full(len(ll), -float(depth_m))])


def _atomic(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_waypoints(path: str | Path, wps: np.ndarray, *, home=None) -> Path:
    """``QGC WPL 110``: line 0 the home position, then one waypoint per row of ``wps``."""
    home = wps[0] if home is None else np.asarray(home, dtype=float)
    lines = ["QGC WPL 110"]
    rows = [(1, 0, home)] + [(0, MAV_FRAME_GLOBAL_RELATIVE_ALT, w) for w in wps]
    for i, (current, frame, (lat, lon, alt)) in enumerate(rows):
        lines.append("\t".join(str(v) for v in (
            i, current, frame, MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
            f"{lat:.9f}", f"{lon:.9f}", f"{alt:.3f}", 1)))
    return _atomic(Path(path), "\n".join(lines) + "\n")


def write_qgc_plan(path: str | Path, wps: np.ndarray, *, speed_mps: float = 0.5) -> Path:
    """A QGroundControl ``.plan`` for an ArduSub vehicle."""
    items = [{"type": "SimpleItem", "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT,
              "doJumpId": i + 1, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
              "params": [0, 0, 0, None, float(lat), float(lon), float(alt)],
              "Altitude": float(alt), "AltitudeMode": 1, "AMSLAltAboveTerrain": None}
             for i, (lat, lon, alt) in enumerate(wps)]
    doc = {"fileType": "Plan", "version": 1, "groundStation": "reefscout",
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
                       "vehicleType": MAV_TYPE_SUBMARINE, "cruiseSpeed": float(speed_mps),
                       "hoverSpeed": float(speed_mps), "globalPlanAltitudeMode": 1,
                       "plannedHomePosition": [float(v) for v in wps[0]], "items": items}}
    return _atomic(Path(path), json.dumps(doc, indent=1))
