"""Semantic sources a mission reads (:class:`~.protocols.SemanticSource`): a fixed map
here; learned ones in :mod:`~.pipeline` and :mod:`reefscout.fleet.fused`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import MissionConfig

__all__ = ["StaticSemantics", "load_mission_map", "semantic_source"]


class StaticSemantics:
    """A semantic map known per cell (ground truth, or a map computed beforehand): the robot
    observes ``Z[cell]`` when it enters the cell."""

    static = True

    def __init__(self, Z: np.ndarray):
        self.Z = np.asarray(Z, np.float64)
        self.k = self.Z.shape[2]

    def visit(self, cell, t: float) -> None:
        """Nothing to do: the map is fixed."""

    def current(self) -> np.ndarray:
        return self.Z


def semantic_source(world, cfg: MissionConfig, semantic_map, rng: np.random.Generator):
    """A mission's semantic source: ``semantic_map`` itself if it is one (has ``current``),
    else a fixed map (default: the world's class fractions) with its classes in an order
    drawn from ``rng`` when ``cfg.shuffle_classes``, averaged over the image footprint when
    ``cfg.image_features``."""
    if hasattr(semantic_map, "current"):
        return semantic_map
    Z = np.asarray(world.fractions if semantic_map is None else semantic_map)
    if semantic_map is not None:  # a user's map, checked before the mission starts
        _check_map(Z, world.grid)
    if cfg.shuffle_classes:  # drawn after the start cell: baselines keep their start
        Z = Z[..., rng.permutation(Z.shape[-1])]
    if cfg.image_features and cfg.image_targets is not None:
        from .truth import footprint_cells, footprint_mean

        Z = footprint_mean(Z, footprint_cells(cfg.image_targets, world.grid.cell_m))
    return StaticSemantics(Z)


def _check_map(Z: np.ndarray, grid) -> None:
    """A fixed semantic map is ``(rows, cols, K)`` on the world's grid, each cell's class
    distribution finite and non-negative (a NaN map failed at the first query, deep in the
    reward model)."""
    from ..errors import ShapeError, ValueRangeError

    if Z.ndim != 3 or Z.shape[:2] != (grid.rows, grid.cols) or Z.shape[2] < 1:
        raise ShapeError(f"semantic map of shape {Z.shape}; expected (rows, cols, classes) "
                         f"on the world grid, ({grid.rows}, {grid.cols}, K)")
    if not np.issubdtype(Z.dtype, np.number) or np.issubdtype(Z.dtype, np.complexfloating):
        raise ValueRangeError(f"semantic map of dtype {Z.dtype}; expected class fractions")
    if not np.isfinite(Z).all() or (Z < 0).any():
        raise ValueRangeError("semantic map holds NaN, infinite or negative class fractions; "
                              "expected each cell's distribution over the classes")


def load_mission_map(path: str | Path, world) -> tuple[np.ndarray, float]:
    """A semantic map saved by ``reefscout map build`` as the map a mission flies on:
    ``(Z (R, C, K) float64, fraction of the cells filled in)``.  The map must be on the
    world's grid (``map build --world`` makes it so); cells it never observed are filled in by
    the robot's own KNN extrapolation (Eq. 6.4.10) from the cells it did, so that every cell
    the robot enters shows it a habitat mixture."""
    from ..errors import ShapeError
    from ..io.maps import load_semantic_map
    from .extrapolate import KNNExtrapolator

    smap = load_semantic_map(path)
    g, w = smap.grid, world.grid
    if g.shape != w.shape or not np.isclose(g.cell_m, w.cell_m) \
            or not np.allclose(g.origin_xy, w.origin_xy):
        raise ShapeError(f"semantic map {path} is on a {g.shape} grid of {g.cell_m} m cells at "
                         f"{tuple(g.origin_xy)}; the world's is {w.shape} of {w.cell_m} m at "
                         f"{tuple(w.origin_xy)} (build it with `map build --world`)")
    obs = np.asarray(smap.observed, bool)
    if not obs.any():
        raise ShapeError(f"semantic map {path} observed no cell")
    Z = np.asarray(smap.topic_probs, np.float64)
    if not obs.all():
        Z = np.where(obs[..., None], Z, KNNExtrapolator(3)(Z, obs))
    return Z, float(1 - obs.mean())
