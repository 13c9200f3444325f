"""The simulator's truth: which cells hold targets, and the simulated supervisor who answers
from it (Sec. 6.5.1).  The robot never reads these; the simulator scores it with them."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .._validate import positive_float
from ..errors import ConfigError
from .config import MissionConfig

__all__ = ["GroundTruthSupervisor", "as_supervisor", "footprint_cells", "footprint_mean",
           "image_answer_rule", "image_scale_targets", "mission_targets"]


def footprint_cells(footprint_m: tuple[float, float], cell_m: float) -> tuple[int, int]:
    """``(rows, cols)``: an image footprint ``(width, height)`` m in whole cells, the nearest
    odd numbers (so that the window is centred on its cell)."""
    w, h = footprint_m
    return tuple(2 * max(0, round((v / cell_m - 1) / 2)) + 1 for v in (h, w))


def footprint_mean(A: np.ndarray, size: tuple[int, int], seen: np.ndarray | None = None
                   ) -> np.ndarray:
    """The mean of ``A (R, C, ...)`` over the footprint window ``size`` centred on each cell,
    clipped to the site (the window's part outside it does not count).  ``seen (R, C)``
    bool: over the window's seen cells only, 0 where it holds none (a learned map's image
    features, whose unseen rows are 0; with every cell seen, the same values bit for bit)."""
    A = np.asarray(A, np.float64)
    full = size + (1,) * (A.ndim - 2)
    num = ndimage.uniform_filter(A, full, mode="constant")
    den = ndimage.uniform_filter(np.ones(A.shape[:2]) if seen is None
                                 else np.asarray(seen, np.float64), size, mode="constant")
    if seen is not None:  # a window of no seen cell holds only a rounding residue
        ok = den > 0.5 / (size[0] * size[1])
        num = np.where(ok.reshape(ok.shape + (1,) * (A.ndim - 2)), num, 0.0)
        den = np.where(ok, den, 1.0)
    out = num / den.reshape(den.shape + (1,) * (A.ndim - 2))
    # the filter's running sums leave rounding residues of either sign: a mean of
    # non-negative values is non-negative
    return np.maximum(out, 0.0) if (A >= 0).all() else out


def image_scale_targets(world, footprint_m: tuple[float, float], fraction: float = 0.05
                        ) -> np.ndarray:
    """``(R, C)`` bool: cells whose image (a ``footprint_m = (width, height)`` rectangle centred
    on the cell, in whole cells, clipped to the site) has at least ``fraction`` of its area
    covered by sea fans, each fan a disc of ``world.config.fan_radius_m`` in its target cell
    (Sec. 6.5.1's labelling rule); in a world whose targets are a labelled class
    (``world.meta["target_class"]``), by that class."""
    w, h = (positive_float(v, "image footprint") for v in footprint_m)
    if not 0 < fraction <= 1:
        raise ConfigError(f"fraction={fraction}; expected 0 < fraction <= 1")
    cell = world.grid.cell_m
    size = footprint_cells((w, h), cell)
    tc = (getattr(world, "meta", None) or {}).get("target_class")
    if tc is not None:  # a labelled class is the target (world from-mosaic): its area
        return footprint_mean(world.fractions[..., int(tc)], size) >= fraction - 1e-12
    cover = footprint_mean(np.asarray(world.targets, float), size) * _fan_area(world) / cell**2
    return cover >= fraction - 1e-12


def _fan_area(world) -> float:
    """One sea fan's area in m^2 (a disc of ``world.config.fan_radius_m``)."""
    return np.pi * world.config.fan_radius_m**2


def image_answer_rule(world, cfg: MissionConfig) -> tuple[int, int]:
    """``(n_cells, n_min)``: :func:`image_scale_targets`' rule in cells, for a reward model
    (``cfg.answer_likelihood == "image"``): an image of ``n_cells`` cells is answered "yes"
    when at least ``n_min`` of them hold a fan (each a disc of ``fan_radius_m``, together
    covering ``cfg.image_target_fraction`` of the footprint).  What a scientist states as
    "a 'yes' means at least 5 % of the image shows the target"."""
    if cfg.image_targets is None:
        raise ConfigError("the image answer rule needs cfg.image_targets")
    if (getattr(world, "meta", None) or {}).get("target_class") is not None:
        raise ConfigError("answer_likelihood='image' models targets that are sea fans in "
                          "cells; this world's targets are a labelled class")
    cell = world.grid.cell_m
    rows, cols = footprint_cells(cfg.image_targets, cell)
    n = rows * cols
    # image_scale_targets' cover, (fan cells / n) * fan area / cell area, at the fraction
    n_min = int(np.ceil(cfg.image_target_fraction * n * cell**2 / _fan_area(world) - 1e-9))
    return n, min(max(n_min, 1), n)


def mission_targets(world, cfg: MissionConfig) -> np.ndarray:
    """``(R, C)`` bool: the reward map R(x) a mission counts and its supervisor answers from:
    the world's target cells, or the image-scale rule when ``cfg.image_targets`` is set."""
    if cfg.image_targets is None:
        return np.asarray(world.targets, bool)
    return image_scale_targets(world, cfg.image_targets, cfg.image_target_fraction)



class GroundTruthSupervisor:
    """The simulated supervisor (Sec. 6.5.1): answers each query, as soon as its image has
    arrived, with the ground truth ``R(x)`` (or ``answer(cell)`` if given)."""

    def __init__(self, targets: np.ndarray, answer=None):
        self.targets = np.asarray(targets, bool)
        self.answer = answer
        self._ready: list = []

    def deliver(self, query: dict) -> None:
        cell = tuple(query["cell"])
        y = self.answer(cell) if self.answer else self.targets[cell]
        self._ready.append((query["id"], float(y)))

    def answers(self, t: float) -> list:
        """``(query id, label)`` pairs answered by time ``t``; label ``None`` means unsure."""
        out, self._ready = self._ready, []
        return out


def as_supervisor(supervisor, targets: np.ndarray):
    """``supervisor`` if it has the protocol (``deliver``, ``answers``), else a
    :class:`GroundTruthSupervisor` of ``targets (R, C)`` bool answering with ``supervisor(cell)``
    when it is a plain callable, or the truth when it is None."""
    if supervisor is None or (callable(supervisor) and not hasattr(supervisor, "deliver")):
        return GroundTruthSupervisor(targets, supervisor)
    return supervisor
