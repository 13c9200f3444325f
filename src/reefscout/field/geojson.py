"""Missions and surveys as GeoJSON (RFC 7946) for QGIS, geojson.io or any web map.

Features (each with a ``kind`` property): the path flown (``LineString``, times in ``t_s``),
the last plan (``LineString``), query points with their label, value and times, targets found,
hotspots.  Coordinates are WGS 84 longitude/latitude when the survey has a geographic
reference (:class:`~reefscout.field.geo.GeoFrame`); a local survey is written in its metres with
a ``crs`` member naming the local frame (readers that need WGS 84 then need an origin:
``--origin LAT,LON``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..grid import GridSpec
from .geo import GeoFrame

__all__ = ["coordinates", "mission_features", "write_geojson"]


def coordinates(xy: np.ndarray, geo: GeoFrame) -> list[list[float]]:
    """GeoJSON positions of local points ``xy (N, 2)``: ``[lon, lat]`` with a geographic
    reference, else ``[x, y]`` metres."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if geo.is_geographic:
        ll = geo.to_latlon(xy)
        return [[round(float(lon), 9), round(float(lat), 9)] for lat, lon in ll]
    return [[round(float(x), 4), round(float(y), 4)] for x, y in xy]


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _clean(v.item())
    if isinstance(v, tuple | list):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    return v


def mission_features(grid: GridSpec, geo: GeoFrame | None = None, *, path_cells=None,
                     times=None, queries=(), plan_cells=None, hotspots=(), found_cells=()
                     ) -> list[dict[str, Any]]:
    """GeoJSON features of a mission; cells are ``(row, col)`` of ``grid``, placed at their
    centres.  ``queries``: the mission's query dicts (``cell``, ``label``, ``value``,
    ``sent_s``, ``arrival_s``)."""
    geo = geo or GeoFrame.local()
    feats: list[dict[str, Any]] = []

    def line(cells, kind, **props):
        c = np.asarray(cells).reshape(-1, 2)
        if len(c) >= 2:
            feats.append({"type": "Feature", "properties": {"kind": kind, **props},
                          "geometry": {"type": "LineString",
                                       "coordinates": coordinates(grid.cell_to_world(c), geo)}})

    def point(cell, kind, **props):
        (xy,) = coordinates(grid.cell_to_world(np.asarray(cell).reshape(1, 2)), geo)
        feats.append({"type": "Feature", "properties": {"kind": kind, **_clean(props)},
                      "geometry": {"type": "Point", "coordinates": xy}})

    if path_cells is not None:
        line(path_cells, "path", t_s=None if times is None else
             [round(float(t), 3) for t in times])
    if plan_cells is not None:
        line(plan_cells, "plan")
    for q in queries:
        point(q["cell"], "query", id=q.get("id"), label=q.get("label"),
              value=q.get("value"), status=q.get("status"), sent_s=q.get("sent_s"),
              arrival_s=q.get("arrival_s"), label_s=q.get("label_s"))
    for i, h in enumerate(hotspots):
        point(h, "hotspot", rank=i)
    for c in found_cells:
        point(c, "target found")
    return feats


def write_geojson(path: str | Path, features: list[dict[str, Any]],
                  geo: GeoFrame | None = None, **properties: Any) -> Path:
    """Write a FeatureCollection (temporary name, then renamed)."""
    geo = geo or GeoFrame.local()
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    if not geo.is_geographic:
        doc["crs"] = {"type": "name", "properties": {
            "name": "reefscout local frame: x east, y north, metres from the survey origin"}}
    if properties:
        doc["properties"] = _clean(properties)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.partial")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=False))
    os.replace(tmp, p)
    return p
