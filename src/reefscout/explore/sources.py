"""Semantic sources a mission reads (:class:`~.protocols.SemanticSource`): a fixed map
here; learned ones in :mod:`~.pipeline` and :mod:`reefscout.fleet.fused`."""

from __future__ import annotations

import numpy as np

from .config import MissionConfig

__all__ = ["StaticSemantics", "semantic_source"]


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
    if cfg.shuffle_classes:  # drawn after the start cell: baselines keep their start
        Z = Z[..., rng.permutation(Z.shape[-1])]
    if cfg.image_features and cfg.image_targets is not None:
        from .truth import footprint_cells, footprint_mean

        Z = footprint_mean(Z, footprint_cells(cfg.image_targets, world.grid.cell_m))
    return StaticSemantics(Z)
