"""Semantic maps as GeoTIFFs (through ``rasterio``) that QGIS and GDAL open in place.

One file per quantity, because a GeoTIFF holds one data type and each wants its own style:

* ``NAME_topics.tif`` - int16, the most probable topic per cell (nodata -1 where unobserved);
* ``NAME_probs.tif`` - float32, one band per topic (band description ``topic k`` or its name);
* ``NAME_reward.tif`` - float32 expected reward per cell, when given;
* ``NAME_perplexity.tif`` - float32 per-cell perplexity, when given.

Georeferencing: the survey's projected CRS (:class:`~reefscout.field.geo.GeoFrame`) with the
exact affine transform of the grid (``x = e0 + x0 + col * cell``, north-up: raster row 0 is the
grid's last, northernmost row); a survey without a CRS gets a local engineering CRS in metres.
Written to temporary names and renamed when all are complete.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ShapeError
from ..grid import GridSpec
from ..semantic_map import SemanticMap
from .geo import GeoFrame

__all__ = ["LOCAL_WKT", "grid_transform", "write_map_geotiffs"]

LOCAL_WKT = ('LOCAL_CS["reefscout local frame (x east, y north, metres)",'
             'LOCAL_DATUM["survey origin",0],UNIT["metre",1],AXIS["x",EAST],AXIS["y",NORTH]]')


def grid_transform(grid: GridSpec, geo: GeoFrame):
    """The :class:`affine.Affine` from (col, row) of a north-up raster of ``grid`` to map
    coordinates (easting, northing)."""
    from affine import Affine

    x0, y0 = grid.origin_xy
    e0, n0 = geo.origin_en
    return Affine(grid.cell_m, 0.0, e0 + x0, 0.0, -grid.cell_m, n0 + y0 + grid.height_m)


def _crs(geo: GeoFrame):
    from rasterio.crs import CRS

    return CRS.from_user_input(geo.crs) if geo.crs else CRS.from_wkt(LOCAL_WKT)


def _write(path: Path, bands: np.ndarray, dtype: str, grid: GridSpec, geo: GeoFrame,
           nodata: Any, names: list[str], tags: dict[str, str]) -> Path:
    import rasterio

    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    with rasterio.open(tmp, "w", driver="GTiff", width=grid.cols, height=grid.rows,
                       count=len(bands), dtype=dtype, crs=_crs(geo),
                       transform=grid_transform(grid, geo), nodata=nodata,
                       compress="deflate") as dst:
        for i, (band, name) in enumerate(zip(bands, names, strict=True), 1):
            dst.write(band[::-1].astype(dtype), i)  # grid row 0 is south; raster row 0 north
            dst.set_band_description(i, name)
        dst.update_tags(**tags)
    return tmp


def write_map_geotiffs(smap: SemanticMap, out: str | Path, geo: GeoFrame | None = None, *,
                       reward: np.ndarray | None = None, perplexity: np.ndarray | None = None
                       ) -> list[Path]:
    """Write ``out_topics.tif``, ``out_probs.tif`` (and ``out_reward.tif``,
    ``out_perplexity.tif``); returns the paths.  ``reward``/``perplexity``: ``(rows, cols)``."""
    geo = geo or GeoFrame.local()
    base = Path(out)
    base.parent.mkdir(parents=True, exist_ok=True)
    grid = smap.grid
    names = list(smap.topic_names or [f"topic {k}" for k in range(smap.n_topics)])
    labels = np.where(smap.observed, smap.labels(), -1).astype(np.int16)
    tags = {"reefscout_grid": str(grid.to_dict()), "reefscout_topics": ", ".join(names)}
    jobs = [(f"{base.name}_topics.tif", labels[None], "int16", -1, ["topic"]),
            (f"{base.name}_probs.tif", np.moveaxis(smap.topic_probs, -1, 0), "float32", None,
             names)]
    for what, arr in (("reward", reward), ("perplexity", perplexity)):
        if arr is None:
            continue
        a = np.asarray(arr, dtype=np.float32)
        if a.shape != grid.shape:
            raise ShapeError(f"{what} map is {a.shape}; expected the grid's {grid.shape}")
        jobs.append((f"{base.name}_{what}.tif", a[None], "float32", float("nan"), [what]))
    tmps = [(_write(base.parent / name, bands, dt, grid, geo, nd, bn, tags),
             base.parent / name) for name, bands, dt, nd, bn in jobs]
    for tmp, final in tmps:
        os.replace(tmp, final)
    return [final for _, final in tmps]
