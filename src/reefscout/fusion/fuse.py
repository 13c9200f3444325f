"""Fusing the robots' maps through topic correspondences (thesis Sec. 3.3, Fig. 3.2).

A robot shares its topic descriptors ``phi (K, V)`` and its map: per cell the maximum-
likelihood topic (``-1`` unobserved) and when it last observed the cell.  Given global labels
for every topic (CLEAR or a baseline), the fused map takes, in each cell, the global label of
the robot that observed it most recently: ``g(b) = Pi_{n_b}(g_{n_b}(b))``.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, ShapeError, ValueRangeError
from .clear import clear, hungarian_matching, id_matching
from .similarity import SIMILARITIES, association_graph, check_threshold, smooth_ordinal

__all__ = ["METHODS", "ORDINAL_SIGMA", "FusionResult", "RobotMap", "check_fuse_options", "fuse",
           "shared_bytes"]

#: the topic-matching methods of :func:`fuse`
METHODS = ("clear", "hungarian-l1", "hungarian-l2", "hungarian-cosine", "id")

#: default blur (bins) of hue/intensity words before topics are compared; see ``fuse``
ORDINAL_SIGMA = 2.0


@dataclass
class RobotMap:
    """What one robot shares: ``descriptors (K, V)``, ``labels (R, C)`` int (``-1``
    unobserved), ``last_seen (R, C)`` float seconds (``-inf`` unobserved) and optional word
    counts per topic ``weights (K,)`` for the fused descriptors."""

    descriptors: np.ndarray
    labels: np.ndarray
    last_seen: np.ndarray
    weights: np.ndarray | None = None
    #: ``(start, stop, circular)`` column ranges of ordinal words (hue, intensity) in the
    #: descriptors, for :func:`~reefscout.fusion.similarity.smooth_ordinal`; () if none
    ordinal_blocks: tuple = ()

    @classmethod
    def from_topic_model(cls, model, frame_period_s: float = 1.0) -> RobotMap:
        """What a :class:`~reefscout.semantics.TopicModel` shares: its active topics'
        descriptors and word counts, the ML topic per cell and when it last saw each cell
        (frame count times ``frame_period_s``: robots imaging at one rate share a clock)."""
        sm = model.semantic_map()
        labels = np.where(sm.observed, sm.topic_probs.argmax(-1), -1)
        last = np.full(model.grid.shape, -np.inf)
        if model.n_cells:
            rc = model.cell_rc
            seen = model.cell_last_seen[: model.n_cells] * float(frame_period_s)
            np.maximum.at(last, (rc[:, 0], rc[:, 1]), seen)
        return cls(model.descriptors(), labels, np.where(labels >= 0, last, -np.inf),
                   model.nk[model.active_topics()].astype(np.float64),
                   model.extractor.ordinal_blocks)

    def __post_init__(self) -> None:
        self.descriptors = np.asarray(self.descriptors, np.float64)
        self.labels = np.asarray(self.labels, np.int64)
        self.last_seen = np.asarray(self.last_seen, np.float64)
        self.ordinal_blocks = tuple((int(a), int(b), bool(c)) for a, b, c in
                                    self.ordinal_blocks)
        if self.descriptors.ndim != 2:
            raise ShapeError(f"descriptors of shape {self.descriptors.shape}; expected (topics, "
                             "words)")
        if not np.isfinite(self.descriptors).all() or (self.descriptors < 0).any():
            raise ValueRangeError("topic descriptors hold NaN, infinite or negative values; "
                                  "expected each topic's word distribution")
        if self.labels.shape != self.last_seen.shape:
            raise ShapeError(f"labels {self.labels.shape} and last_seen {self.last_seen.shape}"
                             " differ")
        if self.labels.size and self.labels.max() >= len(self.descriptors):
            raise ShapeError(f"map uses topic {self.labels.max()} but only "
                             f"{len(self.descriptors)} descriptors were given")

    def used_topics(self) -> RobotMap:
        """The same map restricted to the topics that label at least one cell, renumbered
        ``0..K'-1`` in their original order.  Topics that win no cell cannot appear in any
        fused map, but their (often few-word, noisy) descriptors still enter the matching."""
        used = np.unique(self.labels[self.labels >= 0])
        remap = np.full(len(self.descriptors), -1, np.int64)
        remap[used] = np.arange(len(used))
        labels = np.where(self.labels >= 0, remap[np.maximum(self.labels, 0)], -1)
        return RobotMap(self.descriptors[used], labels, self.last_seen,
                        None if self.weights is None else self.weights[used],
                        self.ordinal_blocks)


@dataclass
class FusionResult:
    """``labels (R, C)`` fused global map (``-1`` unobserved); ``correspondences``: per robot
    the global label of each local topic; ``descriptors (G, V)`` fused; ``threshold`` used."""

    labels: np.ndarray
    correspondences: list
    descriptors: np.ndarray
    threshold: float


def check_fuse_options(method: str = "clear", similarity: str = "cosine",
                       threshold: float | str = 0.75, ordinal_sigma: float = ORDINAL_SIGMA
                       ) -> float | str:
    """Validate :func:`fuse`'s options before any map is read; returns the threshold as a
    float in (0, 1) or ``"auto"``."""
    if method not in METHODS:
        raise ConfigError(f"method {method!r}; expected one of {', '.join(METHODS)}")
    if similarity not in SIMILARITIES:
        raise ConfigError(f"similarity {similarity!r}; expected one of "
                          f"{', '.join(SIMILARITIES)}")
    threshold = check_threshold(threshold)
    try:
        sigma = float(ordinal_sigma)
    except (TypeError, ValueError):
        sigma = float("nan")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueRangeError(f"ordinal sigma {ordinal_sigma}; expected bins >= 0 (0: off)")
    return threshold


def fuse(maps: list[RobotMap], *, method: str = "clear", similarity: str = "cosine",
         threshold: float | str = 0.75, ordinal_sigma: float = ORDINAL_SIGMA) -> FusionResult:
    """Match the robots' topics and fuse their maps.  ``method``: ``clear``, ``hungarian-l1``,
    ``hungarian-l2``, ``hungarian-cosine`` or ``id``.  ``ordinal_sigma`` (bins): descriptors
    are compared after blurring their ordinal word blocks (:func:`smooth_ordinal`; 0 = off),
    for every method alike; the fused descriptors are the unblurred ones."""
    if not maps:
        raise ShapeError("no robot maps to fuse")
    threshold = check_fuse_options(method, similarity, threshold, ordinal_sigma)
    words = {m.descriptors.shape[1] for m in maps if len(m.descriptors)}
    if len(words) > 1:
        raise ShapeError(f"robot maps' descriptors have {sorted(words)} words; expected one "
                         "vocabulary for all (the same word extractor)")
    shape = maps[0].labels.shape
    if any(m.labels.shape != shape for m in maps):
        raise ShapeError("all robot maps must share one grid")
    blocks = maps[0].ordinal_blocks
    if any(m.ordinal_blocks != blocks for m in maps):
        raise ShapeError("robot maps disagree on their ordinal word blocks (different "
                         "vocabularies?)")
    descs = [m.descriptors for m in maps]
    sizes = [len(d) for d in descs]
    match = [smooth_ordinal(d, blocks, ordinal_sigma) if len(d) and blocks else d
             for d in descs]
    sig = float("nan")
    if method == "clear":
        A, owner, sig = association_graph(match, similarity, threshold)
        glob = clear(A, owner)
    elif method.startswith("hungarian-"):
        glob = hungarian_matching(match, method.split("-", 1)[1])
    else:  # "id", the one left by check_fuse_options
        glob = id_matching(sizes)
    splits = np.cumsum(sizes)[:-1]
    corr = np.split(glob, splits)
    G = int(glob.max()) + 1 if len(glob) else 0
    V = descs[0].shape[1] if sizes[0] else max(d.shape[-1] for d in descs)
    fused_desc = np.zeros((G, V))
    for m, c in zip(maps, corr, strict=True):
        w = m.weights if m.weights is not None else np.ones(len(c))
        for k, g in enumerate(c):
            fused_desc[g] += w[k] * m.descriptors[k]
    s = fused_desc.sum(1, keepdims=True)
    fused_desc = np.divide(fused_desc, s, out=np.zeros_like(fused_desc), where=s > 0)
    out = np.full(shape, -1, np.int64)
    best_t = np.full(shape, -np.inf)
    for m, c in zip(maps, corr, strict=True):
        seen = (m.labels >= 0) & (m.last_seen >= best_t)
        out[seen] = c[m.labels[seen]]
        best_t[seen] = m.last_seen[seen]
    return FusionResult(out, corr, fused_desc, sig)


def shared_bytes(m: RobotMap) -> int:
    """Serialized size of what one robot shares: float16 descriptors plus its label map
    (uint8, zlib level 9)."""
    d = m.descriptors.astype(np.float16).tobytes()
    lab = zlib.compress((m.labels + 1).clip(0, 255).astype(np.uint8).tobytes(), 9)
    return len(zlib.compress(d, 9)) + len(lab)
