"""Pre-planned survey paths (Secs. 6.5.1-6.5.2): the coarse survey every mission starts with,
the dense survey of sample selection and the survey baseline, and their extension to T.

Surveys are boustrophedon rectangles centred on the site, given as ``(width m, height m,
arms)``; paths are ``(n, 2)`` int arrays of 8-connected (row, col) cells.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .planner import boustrophedon_cells, chain

if TYPE_CHECKING:
    from .config import MissionConfig

__all__ = ["SURVEYS", "extend_survey", "random_start", "rect_cells", "survey_path",
           "survey_spec"]

#: Coarse and dense surveys of Sec. 6.5.1-6.5.2: (width m, height m, arms)
SURVEYS = {"booby": ((26.0, 25.0, 10), (28.5, 26.5, 18)),
           "tektite": ((42.5, 32.5, 6), (50.0, 38.0, 12))}


def survey_spec(world, cfg: MissionConfig) -> tuple[tuple, tuple]:
    """The ``(coarse, dense)`` surveys of ``world``: ``cfg.coarse`` / ``cfg.dense`` if set, else
    the thesis' for its sites (``SURVEYS``), else about 10 minutes over 80 % of the site and a
    dense survey of twice the arms over 90 %."""
    name = world.config.name
    coarse, dense = SURVEYS.get(name, (None, None))
    if cfg.coarse is not None:
        coarse = cfg.coarse
    if cfg.dense is not None:
        dense = cfg.dense
    W, H = world.config.width_m, world.config.height_m
    if coarse is None:  # about 10 minutes at the mission speed over 80 % of the site
        w, h = 0.8 * W, 0.8 * H
        arms = max(2, round((cfg.speed_mps * 600 - h) / w))
        coarse = (w, h, arms)
    if dense is None:
        dense = (0.9 * W, 0.9 * H, 2 * coarse[2])
    return coarse, dense


def rect_cells(world, spec, strip: tuple[int, int] | None = None):
    """``((r0, r1), (c0, c1), arms)``: the row and column ranges (inclusive cells) of a survey
    rectangle ``spec = (width m, height m, arms)`` centred on the site, clipped to it.
    ``strip = (i, n)``: only the ``i``-th of ``n`` equal west-to-east strips of it (robot
    ``i`` of a fleet of ``n`` flies the same legs over its share of the width)."""
    R, C = world.grid.shape
    cell = world.grid.cell_m
    w, h = min(spec[0] / cell, C - 1), min(spec[1] / cell, R - 1)
    c0 = round((C - 1 - w) / 2)
    r0 = round((R - 1 - h) / 2)
    cols = (c0, c0 + round(w))
    if strip is not None:
        i, n = strip
        if not 0 <= i < n:
            raise ValueError(f"strip {strip}: expected 0 <= i < n")
        edges = np.rint(np.linspace(cols[0], cols[1] + 1, n + 1)).astype(int)
        cols = (int(edges[i]), max(int(edges[i + 1]) - 1, int(edges[i])))
    return (r0, r0 + round(h)), cols, int(spec[2])


def survey_path(world, start, coarse, dense=None, strip=None) -> tuple[np.ndarray, int]:
    """Transit from ``start`` to the nearest coarse-survey corner, the coarse survey, then
    (optionally) the dense survey; returns cells and the index where the coarse survey ends.
    ``strip``: fly only that strip of both (:func:`rect_cells`)."""
    rows, cols, arms = rect_cells(world, coarse, strip)
    corners = [(rows[0], cols[0]), (rows[0], cols[1]), (rows[1], cols[0]), (rows[1], cols[1])]
    k = int(np.argmin([max(abs(start[0] - r), abs(start[1] - c)) for r, c in corners]))
    survey = boustrophedon_cells(rows, cols, arms, start_corner=[0, 1, 2, 3][k])
    coarse_path = chain(survey, None, start=start)
    if dense is None:
        return coarse_path, len(coarse_path)
    drows, dcols, darms = rect_cells(world, dense, strip)
    d = chain(boustrophedon_cells(drows, dcols, darms), None, start=coarse_path[-1])
    return np.vstack([coarse_path, d]), len(coarse_path)


def random_start(world, rng: np.random.Generator) -> tuple[int, int]:
    """A uniformly random start cell (row, col)."""
    R, C = world.grid.shape
    return int(rng.integers(R)), int(rng.integers(C))


def extend_survey(world, cfg: MissionConfig, path: np.ndarray, dense,
                  strip=None) -> np.ndarray:
    """Append offset passes over the dense survey's rectangle (or ``strip`` of it) until the
    path lasts T."""
    cell_m = world.grid.cell_m

    def duration(p):
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) * cell_m / cfg.speed_mps

    rows, cols, arms = rect_cells(world, dense, strip)
    spacing = (rows[1] - rows[0]) / max(arms - 1, 1)
    k = 1
    while duration(path) < cfg.duration_s and k < 64:
        frac, denom, i = 0.0, 1.0, k  # van der Corput: 1/2, 1/4, 3/4, 1/8, ...
        while i:
            denom *= 2
            frac += (i % 2) / denom
            i //= 2
        off = round(frac * spacing)
        r0, r1 = rows[0] + off, min(rows[1] + off, world.grid.shape[0] - 1)
        legs = boustrophedon_cells((r0, r1), cols, arms, start_corner=2 * (k % 2))
        path = np.vstack([path, chain(legs, None, start=path[-1])])
        k += 1
    return path
