"""Robots that learn their own topics, fused into one numbering for the fleet (thesis ch. 3).

Each robot's topic model numbers its topics its own way, so a label one robot's supervisor
gives ("topic 2 holds targets") means nothing to another robot.  :class:`FusedSemantics` holds
one learned semantic source per robot and gives the fleet one semantic map in a global
numbering: every ``every`` cells entered it matches all robots' topics (CLEAR on their
word distributions, :func:`reefscout.fusion.fuse`) and labels each seen cell with its global
topic (one-hot, as :class:`~reefscout.explore.pipeline.PerceptionPipeline` gives one robot's
map).  Between fusions a new cell takes the global topic its robot's topic was matched to, and
a cell of a topic not yet matched brings the next fusion forward.

The reward model keeps one belief per global topic, so global topics must keep their index
from one fusion to the next: each fusion's topics are assigned to the previous fusion's slots
by the Hungarian method on descriptor similarity (cosine), and a new topic takes a free slot.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..fusion import RobotMap, cosine_similarity, fuse

__all__ = ["FusedSemantics"]


class _RobotView:
    """Robot ``i``'s side of a :class:`FusedSemantics`: what a mission calls its semantic
    source (``k``, ``visit``, ``current``)."""

    static = False

    def __init__(self, fused: FusedSemantics, i: int):
        self.fused, self.i = fused, i
        self.k = fused.k

    def visit(self, cell, t: float) -> None:
        self.fused._visit(self.i, cell, t)

    def current(self) -> np.ndarray:
        return self.fused.current()


class FusedSemantics:
    """One learned semantic source per robot, read through one global topic numbering.

    Parameters
    ----------
    sources : per robot, a learned source with ``k``, ``visit(cell, t)``, ``current() ->
        (R, C, k_i)`` (zero where unobserved; its topics by a stable index) and
        ``topic_descriptors() -> (phi (k_i, V), words (k_i,))`` by the same index, and
        ``ordinal_blocks`` (as :class:`~reefscout.fusion.RobotMap`); the perception pipeline
        is one
    every : cells entered (by all robots together) between fusions
    k : global topic slots (default: the sum of the sources' ``k``); a fusion that finds more
        topics merges the extra ones into their most similar slot
    method, similarity, threshold : as :func:`reefscout.fusion.fuse`; ``method="id"`` is the
        no-fusion baseline: topic ``j`` of every robot is global topic ``j``
    min_match : least descriptor similarity at which a fused topic keeps a previous slot
    """

    def __init__(self, sources, *, every: int = 20, k: int | None = None,
                 method: str = "clear", similarity: str = "cosine",
                 threshold: float | str = 0.75, min_match: float = 0.5) -> None:
        self.sources = list(sources)
        if not self.sources:
            raise ConfigError("FusedSemantics needs at least one robot's source")
        for s in self.sources:
            if not all(hasattr(s, a) for a in ("visit", "current", "topic_descriptors")):
                raise ConfigError(f"{type(s).__name__} is not a learned source with topic "
                                  "descriptors (visit, current, topic_descriptors)")
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ConfigError(f"every={every!r}; expected an integer >= 1")
        self.k = int(k) if k is not None else sum(int(s.k) for s in self.sources)
        if self.k < 1:
            raise ConfigError(f"k={k!r}; expected at least one global topic")
        self.every, self.method, self.similarity = int(every), method, similarity
        self.threshold, self.min_match = threshold, float(min_match)
        shape = self.sources[0].current().shape[:2]
        self._map = np.zeros((*shape, self.k))
        self._last_seen = [np.full(shape, -np.inf) for _ in self.sources]
        self._corr: list = [np.full(int(s.k), -1) for s in self.sources]  # local -> slot
        self._slots: np.ndarray | None = None  # (k, V) descriptor of each slot
        self._taken = np.zeros(self.k, bool)
        self._pending: list = []  # (robot, cell) entered since the last fusion
        self._since = 0
        self.n_fusions = 0

    def view(self, i: int) -> _RobotView:
        """Robot ``i``'s semantic source."""
        return _RobotView(self, i)

    def _visit(self, i: int, cell, t: float) -> None:
        self.sources[i].visit(cell, t)
        self._last_seen[i][cell] = t
        self._pending.append((i, cell))
        self._since += 1

    def current(self) -> np.ndarray:
        """``(R, C, k)`` one-hot global topic of every cell a robot's source maps (zero
        elsewhere)."""
        if self._pending and (self._since >= self.every or not self._map_pending()):
            self._fuse()
        return self._map

    # -- the fusion ------------------------------------------------------------------------
    def _robot_maps(self):
        """Each robot's :class:`RobotMap` over the topics that label its cells now, with the
        robot and the local index of each of its topics; robots that saw nothing left out."""
        out = []
        for i, s in enumerate(self.sources):
            Z = s.current()
            seen = Z.sum(-1) > 0
            if not seen.any():
                continue
            local = np.where(seen, Z.argmax(-1), -1)
            # "id" takes every robot's topic numbers at face value (no matching; a baseline)
            used = np.arange(Z.shape[-1]) if self.method == "id" else np.unique(local[seen])
            remap = np.full(Z.shape[-1], -1)
            remap[used] = np.arange(len(used))
            phi, words = s.topic_descriptors()
            out.append((i, used, RobotMap(phi[used], np.where(seen, remap[local], -1),
                                          np.where(seen, self._last_seen[i], -np.inf),
                                          np.asarray(words, float)[used],
                                          getattr(s, "ordinal_blocks", ()))))
        return out

    def _fuse(self) -> None:
        maps = self._robot_maps()
        self._pending, self._since = [], 0
        if not maps:
            return
        res = fuse([m for *_, m in maps], method=self.method, similarity=self.similarity,
                   threshold=self.threshold)
        slot = (np.arange(len(res.descriptors)) % self.k if self.method == "id"
                else self._assign(res.descriptors))
        self._map[:] = 0.0
        seen = res.labels >= 0
        self._map[seen, slot[res.labels[seen]]] = 1.0
        for (i, used, _m), corr in zip(maps, res.correspondences, strict=True):
            self._corr[i][:] = -1
            self._corr[i][used] = slot[corr]
        self.n_fusions += 1

    def _assign(self, desc: np.ndarray) -> np.ndarray:
        """Slot of each fused topic ``desc (G, V)``: the previous slots by the Hungarian
        method on cosine similarity (pairs below ``min_match`` are not kept), then free slots
        (never-used ones first, in order), then (when none is left) the most similar slot."""
        G = len(desc)
        slot = np.full(G, -1)
        if self._slots is None:
            self._slots = np.zeros((self.k, desc.shape[1]))
        if self._taken.any() and G:
            old = np.flatnonzero(self._taken)
            from scipy.optimize import linear_sum_assignment  # ~0.1 s to import: when needed

            S = cosine_similarity(desc, self._slots[old])
            rows, cols = linear_sum_assignment(-S)
            ok = S[rows, cols] >= self.min_match
            slot[rows[ok]] = old[cols[ok]]
        kept = set(slot.tolist())  # never-used slots first: a used one has beliefs attached
        free = sorted((j for j in range(self.k) if j not in kept), key=lambda j: self._taken[j])
        for g in np.flatnonzero(slot < 0):
            if free:
                slot[g] = free.pop(0)
            else:
                slot[g] = int(np.argmax(cosine_similarity(desc[g:g + 1], self._slots)[0]))
        self._slots[slot] = desc  # a merged slot keeps the last of its topics
        self._taken[slot] = True
        return slot

    def _map_pending(self) -> bool:
        """Cells entered since the last fusion take their robot's topic's slot; False (and
        nothing changed) if one's topic has none yet: a fusion must place it."""
        slots, waiting = [], []
        for i, cell in self._pending:
            z = self.sources[i].current()[cell]
            if z.sum() == 0:  # not mapped yet (a frame waiting for colour calibration)
                waiting.append((i, cell))
                continue
            j = self._corr[i][int(np.argmax(z))]
            if j < 0:
                return False
            slots.append((cell, j))
        for cell, j in slots:
            self._map[cell] = 0.0
            self._map[cell][j] = 1.0
        self._pending = waiting
        return True
