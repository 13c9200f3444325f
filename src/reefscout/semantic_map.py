"""Semantic maps: per-cell topic (class) distributions on a :class:`~reefscout.grid.GridSpec`.

This is the ``Z(x)`` of DESIGN.md and ``g : B -> Z`` of Sec. 3.2: each observed cell holds a
distribution over ``K`` learned topics; the maximum-likelihood topic is its label (Sec. 3.3.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_array
from .errors import DTypeError, ShapeError, ValueRangeError
from .grid import GridSpec

__all__ = ["SemanticMap"]


@dataclass(frozen=True, eq=False)
class SemanticMap:
    """Per-cell topic distributions.

    grid : the cells
    topic_probs : (rows, cols, K) float32; each observed cell's row sums to 1, unobserved rows
        are all 0
    observed : (rows, cols) bool, cells with at least one observation
    truth : optional (rows, cols) int ground-truth class per cell (-1 = unknown)
    class_names : optional names of the ground-truth classes
    topic_names : optional names of the K topics
    """

    grid: GridSpec
    topic_probs: np.ndarray
    observed: np.ndarray
    truth: np.ndarray | None = None
    class_names: tuple[str, ...] | None = None
    topic_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        P = as_array(self.topic_probs, "topic_probs")
        obs = as_array(self.observed, "observed")
        rows, cols = self.grid.shape
        if P.ndim != 3 or P.shape[:2] != (rows, cols):
            raise ShapeError(f"topic_probs has shape {P.shape}; expected ({rows}, {cols}, K) "
                             "for this grid")
        if P.dtype.kind != "f":
            raise DTypeError(f"topic_probs has dtype {P.dtype}; expected float probabilities")
        if obs.shape != (rows, cols) or obs.dtype != np.bool_:
            raise ShapeError(f"observed is {obs.shape} {obs.dtype}; expected ({rows}, {cols}) "
                             "bool")
        P = P.astype(np.float32, copy=False)
        if not np.all(np.isfinite(P)) or P.min(initial=0) < 0 or P.max(initial=0) > 1 + 1e-6:
            raise ValueRangeError("topic_probs has NaN or values outside [0, 1]; expected "
                                  "probabilities")
        sums = P.sum(axis=-1)
        bad = obs & (np.abs(sums - 1) > 1e-3)
        if P.shape[2] > 0 and bad.any():
            raise ValueRangeError(f"{int(bad.sum())} observed cell(s) have topic probabilities "
                                  "that do not sum to 1; expected a distribution per cell")
        if np.any(~obs & (sums > 0)):
            raise ValueRangeError("unobserved cells have non-zero topic probabilities; expected "
                                  "all-zero rows where observed is False")
        object.__setattr__(self, "topic_probs", P)
        if self.truth is not None:
            t = as_array(self.truth, "truth")
            if t.shape != (rows, cols) or t.dtype.kind not in "iu":
                raise ShapeError(f"truth is {t.shape} {t.dtype}; expected ({rows}, {cols}) "
                                 "integer labels")
            object.__setattr__(self, "truth", t.astype(np.int64))
        for attr in ("class_names", "topic_names"):
            v = getattr(self, attr)
            if v is not None:
                object.__setattr__(self, attr, tuple(str(s) for s in v))
        if self.topic_names is not None and len(self.topic_names) != P.shape[2]:
            raise ShapeError(f"{len(self.topic_names)} topic names for {P.shape[2]} topics")

    @property
    def n_topics(self) -> int:
        return int(self.topic_probs.shape[2])

    def labels(self) -> np.ndarray:
        """(rows, cols) int64 maximum-likelihood topic per cell, -1 where unobserved."""
        if self.n_topics == 0:
            return np.full(self.grid.shape, -1, np.int64)
        lab = np.argmax(self.topic_probs, axis=-1)
        return np.where(self.observed, lab, -1)
