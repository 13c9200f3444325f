"""A simulated mission in the field's formats: GeoJSON (path, last plan, queries, hotspots,
targets found), the last plan as a vehicle mission (QGroundControl ``.plan`` and ``QGC WPL
110`` waypoints, with a geographic reference), and Foxglove (an MCAP file and/or a live
WebSocket, :class:`~reefscout.field.foxglove_out.FoxgloveLog`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MissionRecorder", "fly_recorded", "write_mission_exports"]


class MissionRecorder:
    """A mission ``observer`` keeping the last plan (cells, hotspots) and forwarding events
    to a :class:`~reefscout.field.foxglove_out.FoxgloveLog` (with the reward map of each
    plan)."""

    def __init__(self, grid, log=None) -> None:
        self.grid, self.log = grid, log
        self.plan_cells: np.ndarray | None = None
        self.hotspots: list = []
        self._fox = log.observer(grid) if log is not None else None

    def __call__(self, event: dict[str, Any]) -> None:
        if event.get("type") == "plan":
            self.plan_cells = np.asarray(event["cells"]).reshape(-1, 2)
            self.hotspots = [tuple(int(v) for v in np.asarray(h).reshape(-1)[:2])
                             for h in _hotspot_cells(event.get("hotspots"))]
            if self.log is not None and event.get("reward_map") is not None:
                R = np.asarray(event["reward_map"])
                self.log.log_map(self.grid, np.full(self.grid.shape, -1), event["t"], R)
        if self._fox is not None:
            self._fox(event)


def _hotspot_cells(hotspots) -> list:
    """Hotspots as cells: the planner gives arrays of cells per hotspot, or cells."""
    out = []
    for h in hotspots or []:
        a = np.asarray(h)
        if a.ndim == 2 and len(a):  # a hotspot's cells: its centre cell
            out.append(np.round(a.mean(0)).astype(int))
        elif a.size >= 2:
            out.append(a.reshape(-1)[:2].astype(int))
    return out


def fly_recorded(world, cfg, rng, *, semantic_map=None, log=None, every: int = 10):
    """Run a mission to its end with a :class:`MissionRecorder`; with ``log`` the path is
    logged every ``every`` steps (live in Foxglove when it serves a WebSocket).  Returns
    ``(MissionResult, recorder)``."""
    from ..explore.simulate import make_mission

    rec = MissionRecorder(world.grid, log)
    m = make_mission(world, cfg, rng, semantic_map=semantic_map, observer=rec)
    n = 0
    while m.step():
        n += 1
        if log is not None and n % every == 0:
            log.log_path(world.grid.cell_to_world(np.array(m.path_cells)), m.t)
    res = m.result()
    if log is not None and len(res.path):
        log.log_path(world.grid.cell_to_world(res.path), float(res.times[-1]))
    return res, rec


def found_cells(path: np.ndarray, targets: np.ndarray) -> list[tuple[int, int]]:
    """Target cells in the order the path first entered them."""
    seen, out = set(), []
    for r, c in np.asarray(path).reshape(-1, 2):
        key = (int(r), int(c))
        if key not in seen and targets[key]:
            out.append(key)
        seen.add(key)
    return out


def write_mission_exports(out: str | Path, world, cfg, res, rec: MissionRecorder | None, *,
                          geo=None, depth_m: float | None = None) -> list[Path]:
    """``mission.geojson``; with a geographic ``geo``, also vehicle missions at ``depth_m``
    metres below the surface (default 2.5 m above the world's mean sea floor, the thesis'
    altitude): ``plan.plan``/``plan.waypoints`` for the last plan (when the mission
    re-planned) and ``path.plan``/``path.waypoints`` for the path flown."""
    from ..explore.truth import mission_targets
    from ..field.geo import GeoFrame
    from ..field.geojson import mission_features, write_geojson
    from ..field.vehicle import plan_waypoints, write_qgc_plan, write_waypoints

    out = Path(out)
    geo = geo or GeoFrame.local()
    targets = mission_targets(world, cfg)
    plan = rec.plan_cells if rec is not None else None
    feats = mission_features(world.grid, geo, path_cells=res.path, times=res.times,
                             queries=res.queries, plan_cells=plan,
                             hotspots=rec.hotspots if rec is not None else (),
                             found_cells=found_cells(res.path, targets))
    paths = [write_geojson(out / "mission.geojson", feats, geo, found=res.found,
                           selector=cfg.selector, bandwidth_bps=cfg.bandwidth_bps)]
    if geo.is_geographic:
        # default: the thesis' 2.5 m above the world's mean sea-floor depth
        d = float(depth_m) if depth_m is not None else max(world.config.depth_m - 2.5, 0.0)
        for name, cells in (("plan", plan), ("path", res.path)):
            if cells is None or not len(cells):
                continue
            wps = plan_waypoints(world.grid, geo, cells, d)
            paths += [write_qgc_plan(out / f"{name}.plan", wps, speed_mps=cfg.speed_mps),
                      write_waypoints(out / f"{name}.waypoints", wps)]
    return paths
