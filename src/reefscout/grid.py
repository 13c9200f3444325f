"""Regular 2-D grids over the sea floor.

Conventions (see DESIGN.md): world coordinates are ``(x, y)`` in metres (x east, y north); grid
indices are ``(row, col)`` with ``row`` along +y and ``col`` along +x.  Cell ``(r, c)`` covers
``x in [x0 + c*s, x0 + (c+1)*s)`` and ``y in [y0 + r*s, y0 + (r+1)*s)`` where ``(x0, y0)`` is
:attr:`GridSpec.origin_xy` and ``s`` is :attr:`GridSpec.cell_m`.  Arrays indexed by the grid
therefore have ``array[row, col]``; plot them with ``origin="lower"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_array, positive_float, positive_int
from .errors import ConfigError, ShapeError

__all__ = ["GridSpec"]


#: the most cells a grid may have (10^8: a 5 x 5 km site at 0.5 m; each map holds arrays per
#: cell, and beyond this they would not fit in memory)
MAX_CELLS = 10**8


@dataclass(frozen=True)
class GridSpec:
    """A rectangular grid of square cells.

    Parameters
    ----------
    shape : (rows, cols)
        Number of cells along y and along x.
    cell_m : float
        Cell edge length in metres (the thesis uses 0.5 m, Sec. 6.5.1).
    origin_xy : (x0, y0)
        World coordinates in metres of the outer corner of cell ``(0, 0)``.
    """

    shape: tuple[int, int]
    cell_m: float = 0.5
    origin_xy: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        shape = tuple(self.shape)
        if len(shape) != 2:
            raise ConfigError(f"GridSpec.shape={self.shape!r}; expected (rows, cols)")
        rows = positive_int(shape[0], "GridSpec.shape[0] (rows)")
        cols = positive_int(shape[1], "GridSpec.shape[1] (cols)")
        if rows * cols > MAX_CELLS:  # every map on it holds arrays per cell
            raise ConfigError(f"a grid of {rows} x {cols} cells; expected at most {MAX_CELLS:.0e}"
                              " cells (larger cells, or a smaller extent: is a size in metres "
                              "given in another unit?)")
        object.__setattr__(self, "shape", (rows, cols))
        object.__setattr__(self, "cell_m", positive_float(self.cell_m, "GridSpec.cell_m"))
        origin = tuple(float(v) for v in self.origin_xy)
        if len(origin) != 2 or not all(np.isfinite(origin)):
            raise ConfigError(f"GridSpec.origin_xy={self.origin_xy!r}; expected two finite "
                              "numbers (x0, y0) in metres")
        object.__setattr__(self, "origin_xy", origin)

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_extent(cls, width_m: float, height_m: float, cell_m: float = 0.5,
                    origin_xy: tuple[float, float] = (0.0, 0.0)) -> GridSpec:
        """Grid covering ``width_m`` x ``height_m`` metres (rounded to whole cells)."""
        width_m = positive_float(width_m, "width_m")
        height_m = positive_float(height_m, "height_m")
        cell_m = positive_float(cell_m, "cell_m")
        cols = max(1, round(width_m / cell_m))
        rows = max(1, round(height_m / cell_m))
        return cls((rows, cols), cell_m, origin_xy)

    def refined(self, factor: int) -> GridSpec:
        """The same area with each cell split into ``factor x factor`` cells."""
        factor = positive_int(factor, "factor")
        return GridSpec((self.rows * factor, self.cols * factor), self.cell_m / factor,
                        self.origin_xy)

    # -- properties -------------------------------------------------------------------------
    @property
    def rows(self) -> int:
        return self.shape[0]

    @property
    def cols(self) -> int:
        return self.shape[1]

    @property
    def n_cells(self) -> int:
        return self.rows * self.cols

    @property
    def width_m(self) -> float:
        return self.cols * self.cell_m

    @property
    def height_m(self) -> float:
        return self.rows * self.cell_m

    @property
    def extent_xy(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` in metres (matplotlib ``extent`` order)."""
        x0, y0 = self.origin_xy
        return (x0, x0 + self.width_m, y0, y0 + self.height_m)

    # -- conversions ------------------------------------------------------------------------
    def world_to_cell(self, xy: Any) -> np.ndarray:
        """Cell ``(row, col)`` containing each point.

        ``xy``: ``(..., 2)`` metres.  Returns ``(..., 2)`` int64; points outside the grid get
        indices outside ``[0, rows) x [0, cols)`` (check with :meth:`contains`).
        """
        xy = self._points(xy, "xy")
        x0, y0 = self.origin_xy
        _, xmax, _, ymax = self.extent_xy
        col = np.floor((xy[..., 0] - x0) / self.cell_m)
        row = np.floor((xy[..., 1] - y0) / self.cell_m)
        # (x - x0) / cell can round up to exactly ``cols`` for x just below the far edge: such
        # points are inside the extent, so they belong to the last cell, not outside the grid.
        col = np.where((col >= self.cols) & (xy[..., 0] < xmax), self.cols - 1, col)
        row = np.where((row >= self.rows) & (xy[..., 1] < ymax), self.rows - 1, row)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, rc: Any) -> np.ndarray:
        """World ``(x, y)`` of the centre of each cell ``(..., 2)`` ``(row, col)``."""
        rc = self._points(rc, "rc")
        x0, y0 = self.origin_xy
        x = x0 + (rc[..., 1] + 0.5) * self.cell_m
        y = y0 + (rc[..., 0] + 0.5) * self.cell_m
        return np.stack([x, y], axis=-1)

    def contains(self, rc: Any) -> np.ndarray:
        """Boolean mask of which ``(row, col)`` indices lie inside the grid."""
        rc = self._points(rc, "rc")
        return ((rc[..., 0] >= 0) & (rc[..., 0] < self.rows)
                & (rc[..., 1] >= 0) & (rc[..., 1] < self.cols))

    def contains_xy(self, xy: Any) -> np.ndarray:
        """Boolean mask of which world points lie inside the grid's area."""
        return self.contains(self.world_to_cell(xy))

    def centres_xy(self) -> np.ndarray:
        """``(rows, cols, 2)`` world coordinates of every cell centre."""
        r, c = np.mgrid[0:self.rows, 0:self.cols]
        return self.cell_to_world(np.stack([r, c], axis=-1))

    def ravel(self, rc: Any) -> np.ndarray:
        """Flat cell index ``row * cols + col`` (C order)."""
        rc = np.asarray(rc, dtype=np.int64)
        return rc[..., 0] * self.cols + rc[..., 1]

    def unravel(self, flat: Any) -> np.ndarray:
        flat = np.asarray(flat, dtype=np.int64)
        return np.stack([flat // self.cols, flat % self.cols], axis=-1)

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"shape": list(self.shape), "cell_m": self.cell_m,
                "origin_xy": list(self.origin_xy)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GridSpec:
        try:
            return cls(tuple(d["shape"]), float(d["cell_m"]), tuple(d["origin_xy"]))
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"grid description {d!r} is missing or has a bad field ({exc}); "
                              "expected keys shape, cell_m, origin_xy") from None

    @staticmethod
    def _points(p: Any, name: str) -> np.ndarray:
        arr = as_array(p, name).astype(np.float64, copy=False)
        if arr.ndim == 0 or arr.shape[-1] != 2:
            raise ShapeError(f"{name} has shape {arr.shape}; expected (..., 2)")
        return arr
