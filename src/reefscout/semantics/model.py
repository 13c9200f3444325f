"""An online spatiotemporal topic model (ROST / BNP-ROST style; thesis Sec. 2.2, 3.3.1).

>>> model = TopicModel(grid)                    # doctest: +SKIP
>>> for frame in frames:                        # doctest: +SKIP
...     model.observe(frame)                    # words -> world cells -> initial topics
...     model.refine(budget_s=0.05)             # Gibbs sweeps, newest cells first
>>> smap = model.semantic_map()                 # doctest: +SKIP

Each visual word of a frame is projected into the world with the range map, intrinsics and pose
and falls into a cell of the :class:`~reefscout.grid.GridSpec` (optionally also a time bin and a
height bin).  A cell's topic mixture is smoothed over its neighbourhood ``G(c)`` (the
surrounding 3 x 3 cells); topics are distributions over the ``V`` words; the number of topics
grows as new phenomena are seen, up to ``k_max``, and topics that gather too little evidence
(``min_topic_words``) are dissolved after each refinement.  Sampling is in :mod:`._gibbs`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import numba
import numpy as np

from .._validate import positive_float, positive_int
from ..errors import ConfigError, CorruptFileError, ShapeError, ValueRangeError
from ..frame import Frame
from ..grid import GridSpec
from ..semantic_map import SemanticMap
from . import _gibbs
from .words import WordExtractor

__all__ = ["PATCHES_PER_CELL", "FrameReport", "TopicModel", "TopicModelConfig",
           "default_extractor"]

#: thumbnail patches per cell side of the default words (:func:`default_extractor`): each
#: colour and texture word type then gives about 16 words per cell and frame at any range
PATCHES_PER_CELL = 4


def default_extractor(grid: GridSpec, vocabulary=None, **kw) -> WordExtractor:
    """The words a :class:`TopicModel` on ``grid`` uses by default: a
    :class:`~reefscout.semantics.words.WordExtractor` (``vocabulary``: the ORB vocabulary,
    default the shipped one) with metric patches of ``grid.cell_m / PATCHES_PER_CELL``."""
    return WordExtractor(vocabulary, **{"patch_m": grid.cell_m / PATCHES_PER_CELL, **kw})

log = logging.getLogger(__name__)


def _unique_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, axis=0, return_inverse=True)`` for int64 ``keys (n, d)`` through one
    int64 per row (a structured sort is ~20x slower); the general path when the value ranges
    do not fit in 63 bits."""
    lo, hi = keys.min(0), keys.max(0)
    span = (hi - lo + 1).astype(object)  # Python ints: the product cannot overflow
    if int(np.prod(span)) >= 2 ** 62:
        return np.unique(keys, axis=0, return_inverse=True)
    code = np.zeros(len(keys), np.int64)
    for j in range(keys.shape[1]):  # lexicographic: the first column most significant
        code = code * int(span[j]) + (keys[:, j] - lo[j])
    _, first, inv = np.unique(code, return_index=True, return_inverse=True)
    return keys[first], inv


@numba.njit(cache=True, nogil=True)
def _add_neighbours(nbr, pairs):  # pragma: no cover - compiled
    """Append ``pairs[i, 1]`` to the neighbour list ``nbr[pairs[i, 0]]`` (first free slot,
    ``-1`` marks free) unless listed already, in order; (2r + 1)^2 slots always suffice."""
    for i in range(len(pairs)):
        lst = nbr[pairs[i, 0]]
        other = pairs[i, 1]
        for j in range(len(lst)):
            if lst[j] == other:
                break
            if lst[j] < 0:
                lst[j] = other
                break


@numba.njit(cache=True, nogil=True)
def _frame_perplexity(ids, inv, th, nkw, nk, beta, V):  # pragma: no cover - compiled
    """``exp(-mean log p(w))`` of a frame's words, ``p(w) = sum_k theta_ck phi_kw`` with
    ``theta`` of the word's cell (row ``inv`` of ``th``) and ``phi_kw = (n_kw + beta) /
    (n_k + V beta)``; ``1 / V`` for a word whose cell has no topic yet."""
    K = th.shape[1]
    denom = np.empty(K)
    for k in range(K):
        denom[k] = nk[k] + V * beta
    total = 0.0
    for i in range(len(ids)):
        c, w = inv[i], ids[i]
        p, mass = 0.0, 0.0
        for k in range(K):
            t = th[c, k]
            mass += t
            p += t * ((nkw[k, w] + beta) / denom[k])
        total += np.log(p if mass > 0 else 1.0 / V)
    return np.exp(-total / max(len(ids), 1))


#: the most topics a model may have (:attr:`TopicConfig.k_max`)
MAX_TOPICS = 1024


@dataclass(frozen=True)
class TopicModelConfig:
    """Hyper-parameters (the thesis' maps use Sunshine with K = 8, alpha = 0.01, beta = 1,
    gamma = 0 (Figs. 6.4, 6.7); our sampler's defaults were chosen on synthetic worlds).

    alpha : Dirichlet smoothing of the neighbourhood topic counts
    beta : Dirichlet smoothing of topic-word counts
    gamma : weight of a new topic relative to an empty one (0: never grow beyond the first)
    k_max : cap on the number of topics
    radius : neighbourhood G(c) is the (2 radius + 1)^2 cells around c (same time bin)
    time_bin_s : optional time bins (0: one bin, a purely spatial map)
    z_bin_m : optional height bins of the words' world z (0: none, a 2-D map); a cell's
        neighbourhood then also spans the bins just above and below
    prior : ``"flat"``: ``(n_G(c),k + alpha)`` and a new topic ``alpha gamma / V`` (the formula
        of the issue); ``"hdp"``: prior mass by global topic weights (see :mod:`._gibbs`)
    min_topic_words : minimum evidence for a topic: after each refinement, topics holding
        fewer words are dissolved (their words are resampled among the others, no births) and
        their slots freed.  0 keeps every birth (the issue's formula alone, which fills
        ``k_max`` with few-word topics within 10 frames); 30, about 1.5 % of a frame's words,
        by measurement (docs/design-notes.md).  See :meth:`TopicModel.prune`.
    max_words : live words kept for resampling (0: every word).  Beyond it the words of the
        cells seen longest ago are frozen (:meth:`TopicModel.freeze`): their topic counts stay
        in the cell and topic-word tables, so the map and its neighbours' mixtures keep them,
        but the words themselves are no longer stored or resampled.  Memory then stays
        bounded however long the survey (16 bytes per live word).
    """

    alpha: float = 1.0
    beta: float = 0.5
    gamma: float = 5.0
    k_max: int = 32
    radius: int = 1
    time_bin_s: float = 0.0
    z_bin_m: float = 0.0
    batch_cells: int = 32
    prior: str = "flat"
    min_topic_words: int = 30
    max_words: int = 0

    def __post_init__(self) -> None:
        positive_float(self.alpha, "alpha")
        positive_float(self.beta, "beta")
        positive_float(self.gamma, "gamma", allow_zero=True)
        if positive_int(self.k_max, "k_max") > MAX_TOPICS:
            raise ConfigError(f"k_max={self.k_max}; expected at most {MAX_TOPICS} topics (the "
                              "model keeps counts per cell and per word for every topic)")
        positive_int(self.radius, "radius", allow_zero=True)
        positive_float(self.time_bin_s, "time_bin_s", allow_zero=True)
        positive_float(self.z_bin_m, "z_bin_m", allow_zero=True)
        positive_int(self.batch_cells, "batch_cells")
        positive_int(self.min_topic_words, "min_topic_words", allow_zero=True)
        positive_int(self.max_words, "max_words", allow_zero=True)
        if self.prior not in ("flat", "hdp"):
            raise ConfigError(f"prior={self.prior!r}; expected 'flat' or 'hdp'")


@dataclass(frozen=True)
class FrameReport:
    """What :meth:`TopicModel.observe` did with one frame."""

    n_words: int
    n_dropped: int  # words without valid range or outside the grid
    n_new_cells: int
    perplexity: float  # exp(-mean log p(w | cell)) of the new words: the frame's "surprise"
    n_topics: int


class TopicModel:
    """Online topic model over a grid.  See the module docstring.

    Parameters
    ----------
    grid : the cells words fall into (words outside are dropped)
    config : :class:`TopicModelConfig`
    extractor : :class:`~reefscout.semantics.words.WordExtractor` (default:
        :func:`default_extractor`, patches of a quarter cell)
    rng : Generator for the sampler's random numbers
    """

    def __init__(self, grid: GridSpec, config: TopicModelConfig | None = None, *,
                 extractor: WordExtractor | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.grid = grid
        self.config = config or TopicModelConfig()
        self.extractor = extractor or default_extractor(grid)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.V = self.extractor.V
        K = self.config.k_max
        self.n_words = 0
        self.n_cells = 0
        self._alloc_words(1 << 16)
        self._alloc_cells(1 << 10)
        self.nkw = np.zeros((K, self.V), np.int32)
        self.nk = np.zeros(K, np.int32)
        self.cell_key = np.zeros((0, 4), np.int64)  # (time bin, z bin, row, col) of each cell
        self._key_to_id: dict[tuple[int, int, int, int], int] = {}
        self.cell_last_seen = np.zeros(0, np.int64)
        self.n_frames = 0
        self._recent: np.ndarray = np.zeros(0, np.int32)
        self.topic_history: list[int] = []  # topics in use after each frame
        self.significant_history: list[int] = []  # topics with >= 1 % of the words
        self.perplexity_history: list[float] = []
        self.words_refined = 0
        self.refine_seconds = 0.0
        #: frozen words (:meth:`freeze`): how many, and their topic-word and cell-topic tallies
        self.n_frozen = 0
        self.frozen_nkw = np.zeros((K, self.V), np.int32)
        self.frozen_nck = np.zeros((0, K), np.int32)

    # pickling (a mission's checkpoint): the word arrays are kept only as far as they are used
    # and refilled to their capacity on loading, as :meth:`_alloc_words` fills them
    _WORD_FILL: ClassVar[dict[str, int]] = {"word": 0, "cell": 0, "z": 0, "nxt": -1}

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_word_capacity"] = len(self.word)
        for name in self._WORD_FILL:
            state[name] = self.__dict__[name][: self.n_words].copy()
        return state

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        cap = state.pop("_word_capacity")
        for name, fill in self._WORD_FILL.items():
            used = state[name]
            state[name] = np.full(cap, fill, np.int32)
            state[name][: len(used)] = used
        self.__dict__.update(state)

    # -- storage --------------------------------------------------------------------------------
    def _alloc_words(self, cap: int) -> None:
        def grow(a, fill):
            out = np.full(cap, fill, np.int32)
            if a is not None:
                out[: self.n_words] = a[: self.n_words]
            return out
        self.word = grow(getattr(self, "word", None), 0)
        self.cell = grow(getattr(self, "cell", None), 0)
        self.z = grow(getattr(self, "z", None), 0)
        self.nxt = grow(getattr(self, "nxt", None), -1)

    def _alloc_cells(self, cap: int) -> None:
        K = self.config.k_max
        m = (2 * self.config.radius + 1) ** 2 * (3 if self.config.z_bin_m else 1)
        old_head = getattr(self, "head", None)
        head = np.full(cap, -1, np.int32)
        nck = np.zeros((cap, K), np.int32)
        nbr = np.full((cap, m), -1, np.int32)
        if old_head is not None:
            head[: self.n_cells] = old_head[: self.n_cells]
            nck[: self.n_cells] = self.nck[: self.n_cells]
            nbr[: self.n_cells] = self.nbr[: self.n_cells]
        self.head, self.nck, self.nbr = head, nck, nbr
        frozen = getattr(self, "frozen_nck", None)
        if frozen is not None and len(frozen):  # frozen tallies grow with the cells
            grown = np.zeros((cap, K), np.int32)
            grown[: len(frozen)] = frozen
            self.frozen_nck = grown

    def _cells_for(self, keys: np.ndarray) -> tuple[np.ndarray, int]:
        """Cell ids of ``keys (n, 4)`` (time bin, z bin, row, col), creating (and linking the
        neighbourhoods of) new ones, numbered in the keys' lexicographic order."""
        uniq, inv = _unique_rows(keys)
        ids = np.empty(len(uniq), np.int32)
        new = []
        for j, key in enumerate(map(tuple, uniq.tolist())):
            cid = self._key_to_id.get(key)
            if cid is None:
                cid = self.n_cells + len(new)
                self._key_to_id[key] = cid
                new.append(key)
            ids[j] = cid
        if new:
            if self.n_cells + len(new) > len(self.head):
                self._alloc_cells(max(2 * len(self.head), self.n_cells + len(new)))
            self.cell_key = np.concatenate([self.cell_key, np.array(new, np.int64)])
            self.cell_last_seen = np.concatenate([self.cell_last_seen,
                                                  np.zeros(len(new), np.int64)])
            start = self.n_cells
            self.n_cells += len(new)
            self._link(range(start, self.n_cells))
        return ids[inv.reshape(-1)], len(new)

    def _link(self, new_ids: range) -> None:
        """Neighbourhood lists: each cell lists itself first, then existing neighbours; new cells
        are added to their neighbours' lists (symmetric)."""
        r = self.config.radius
        dzs = (-1, 0, 1) if self.config.z_bin_m else (0,)
        offsets = [(dz, dr, dc) for dz in dzs for dr in range(-r, r + 1)
                   for dc in range(-r, r + 1) if (dz, dr, dc) != (0, 0, 0)]
        pairs = []  # (cell, neighbour) in the order they are listed
        get = self._key_to_id.get
        for cid in new_ids:
            t, zb, row, col = self.cell_key[cid].tolist()
            self.nbr[cid, 0] = cid
            for dz, dr, dc in offsets:
                other = get((t, zb + dz, row + dr, col + dc))
                if other is not None:
                    pairs += ((cid, other), (other, cid))
        if pairs:
            _add_neighbours(self.nbr, np.array(pairs, np.int32))

    # -- observing --------------------------------------------------------------------------
    def observe(self, frame: Frame) -> FrameReport:
        """Extract words from ``frame``, project them into cells and give them initial topics.

        Needs ``frame.pose`` and ``frame.intrinsics``; raises
        :class:`~reefscout.errors.InputError` for frames without them or without valid range.
        """
        if not isinstance(frame, Frame):
            raise ShapeError(f"observe() takes a reefscout Frame, not {type(frame).__name__}")
        if frame.pose is None or frame.intrinsics is None:
            raise ValueRangeError("frame has no pose or intrinsics; expected both to place its "
                                  "words in the world")
        if not frame.valid.any():
            raise ValueRangeError("frame has no valid range pixel; expected a range map to "
                                  "project words into the world")
        words = self.extractor(frame.image, metres_per_px=self._metres_per_px(frame))
        n_total = len(words)
        ids, xyz = self._project(frame, words)
        rc = self.grid.world_to_cell(xyz[:, :2]) if len(ids) else np.zeros((0, 2), np.int64)
        inside = self.grid.contains(rc) if len(ids) else np.zeros(0, bool)
        ids, rc, z = ids[inside], rc[inside], xyz[inside, 2]
        n = len(ids)
        if n == 0:
            self.n_frames += 1
            self.topic_history.append(self.n_topics)
            self.significant_history.append(self.n_significant_topics())
            self.perplexity_history.append(float("nan"))
            return FrameReport(0, n_total, 0, float("nan"), self.n_topics)
        tb = int(frame.timestamp_s // self.config.time_bin_s) if self.config.time_bin_s else 0
        zb = (np.floor(z / self.config.z_bin_m).astype(np.int64) if self.config.z_bin_m
              else np.zeros(n, np.int64))
        keys = np.column_stack([np.full(n, tb, np.int64), zb, rc])
        cells, n_new = self._cells_for(keys)
        order = np.argsort(cells, kind="stable")  # consecutive words share a cell
        ids, cells = ids[order], cells[order]
        perp = self._perplexity(ids, cells)
        if self.n_words + n > len(self.word):
            self._alloc_words(max(2 * len(self.word), self.n_words + n))
        a, b = self.n_words, self.n_words + n
        self.word[a:b] = ids
        self.cell[a:b] = cells
        c = self.config
        _gibbs.add_words(a, b, self.word, self.cell, self.z, self.nxt, self.head, self.nkw,
                         self.nk, self.nck, self.nbr, c.alpha, c.beta, c.gamma, self.V,
                         self.rng.random(n), c.prior == "hdp")
        self.n_words = b
        self.n_frames += 1
        touched = np.unique(cells)
        self.cell_last_seen[touched] = self.n_frames
        self._recent = touched
        self.topic_history.append(self.n_topics)
        self.significant_history.append(self.n_significant_topics())
        self.perplexity_history.append(perp)
        if self.config.max_words and self.n_words > self.config.max_words:
            self.freeze(int(0.75 * self.config.max_words))
        return FrameReport(n, n_total - n, n_new, perp, self.n_topics)

    @staticmethod
    def _metres_per_px(frame: Frame) -> float:
        """Sea floor per pixel at the frame's median valid range (for metric word patches)."""
        r = frame.range_m[::4, ::4][frame.valid[::4, ::4]]  # a 1/16 sample is plenty
        r = r if len(r) else frame.range_m[frame.valid]
        return float(np.median(r)) / float(frame.intrinsics.fx)

    def _project(self, frame: Frame, words) -> tuple[np.ndarray, np.ndarray]:
        """Word ids with valid range at their pixel, and their world ``(x, y, z)``."""
        h, w = frame.shape
        u = np.clip(np.round(words.uv[:, 0]).astype(np.int64), 0, w - 1)
        v = np.clip(np.round(words.uv[:, 1]).astype(np.int64), 0, h - 1)
        ok = frame.valid[v, u]
        cam = frame.intrinsics.backproject(words.uv[ok], frame.range_m[v[ok], u[ok]])
        return words.ids[ok], frame.pose.apply(cam)

    def freeze(self, keep: int) -> int:
        """Freeze the words of the cells seen longest ago (never those of the last frame)
        until at most ``keep`` live words remain; returns how many were frozen.

        A frozen word leaves the word arrays (they are compacted, links renumbered) but its
        topic stays counted in ``nck`` (its cell), ``nkw`` and ``nk``, and in ``frozen_nck`` /
        ``frozen_nkw``; a frozen cell seen again gets new live words beside its frozen counts.
        Topics are never dissolved below their frozen words (:meth:`prune` moves live words
        only), and :meth:`cell_perplexity` is NaN where a cell holds no live word."""
        keep = positive_int(keep, "keep", allow_zero=True)
        n, C = self.n_words, self.n_cells
        if n <= keep:
            return 0
        per_cell = np.bincount(self.cell[:n], minlength=C)
        order = np.argsort(self.cell_last_seen[:C], kind="stable")
        protect = np.zeros(C, bool)
        protect[self._recent] = True
        order = order[(per_cell[order] > 0) & ~protect[order]]
        k = int(np.searchsorted(np.cumsum(per_cell[order]), n - keep)) + 1
        frozen = np.zeros(C, bool)
        frozen[order[:k]] = True
        fw = frozen[self.cell[:n]]
        if not fw.any():
            return 0
        if not len(self.frozen_nck):  # the first freeze: from now on grown with the cells
            self.frozen_nck = np.zeros((len(self.head), self.config.k_max), np.int32)
        z, w, c = self.z[:n][fw], self.word[:n][fw], self.cell[:n][fw]
        np.add.at(self.frozen_nkw, (z, w), 1)
        np.add.at(self.frozen_nck, (c, z), 1)
        live = ~fw
        new_index = np.cumsum(live) - 1
        nxt = self.nxt[:n][live]
        nxt = np.where(nxt >= 0, new_index[np.maximum(nxt, 0)], -1)
        m = int(live.sum())
        for name in ("word", "cell", "z"):
            a = getattr(self, name)
            a[:m] = a[:n][live]
        self.nxt[:m] = nxt
        self.nxt[m:n] = -1
        head = self.head[:C]
        self.head[:C] = np.where((head >= 0) & ~frozen, new_index[np.maximum(head, 0)], -1)
        self.n_words = m
        self.n_frozen += n - m
        return n - m

    # -- refinement ---------------------------------------------------------------------------
    def refine(self, budget_s: float = 0.05, *, max_sweeps: int | None = None) -> int:
        """Gibbs-resample words for about ``budget_s`` seconds; returns words resampled.

        Each batch mixes the newest cells (those the last frame touched) with older cells drawn
        with a bias towards the recently seen (an index drawn as ``n (1 - u^2)`` in order of
        last sighting), as ROST's online refinement does.  ``max_sweeps`` bounds the number of
        batches (for reproducible tests) instead of the clock.
        """
        budget_s = positive_float(budget_s, "budget_s", allow_zero=True)  # NaN: never ended
        if max_sweeps is not None:
            max_sweeps = positive_int(max_sweeps, "max_sweeps", allow_zero=True)
        if self.n_cells == 0:
            return 0
        c = self.config
        t0 = time.perf_counter()
        done = 0
        sweeps = 0
        order = None
        while True:
            if max_sweeps is not None and sweeps >= max_sweeps:
                break
            if max_sweeps is None and time.perf_counter() - t0 >= budget_s:
                break
            half = max(1, c.batch_cells // 2)
            recent = self._recent
            if recent.size > half:
                recent = self.rng.choice(recent, half, replace=False)
            if order is None:
                order = np.argsort(self.cell_last_seen[: self.n_cells], kind="stable")
                if self.n_frozen:  # cells with live words only
                    order = order[self.head[order] >= 0]
            pick = (len(order) * (1 - self.rng.random(c.batch_cells - len(recent)) ** 2))
            older = order[np.minimum(pick.astype(np.int64), len(order) - 1)]
            cells = np.concatenate([recent, older]).astype(np.int32)
            # one per word in these cells (at most: frozen counts need none)
            u = self.rng.random(int(self.nck[cells].sum()))
            done += _gibbs.resample_cells(cells, self.word, self.z, self.nxt, self.head,
                                          self.nkw, self.nk, self.nck, self.nbr, c.alpha,
                                          c.beta, c.gamma, self.V, u, c.prior == "hdp")
            sweeps += 1
        self.prune()
        self.words_refined += done
        self.refine_seconds += time.perf_counter() - t0
        return done

    def sweep(self, n: int = 1) -> int:
        """``n`` full Gibbs sweeps over every cell (offline refinement); returns the words
        resampled."""
        n = positive_int(n, "n", allow_zero=True)
        done = 0
        c = self.config
        for _ in range(n):
            cells = self.rng.permutation(self.n_cells).astype(np.int32)
            done += _gibbs.resample_cells(cells, self.word, self.z, self.nxt, self.head,
                                          self.nkw, self.nk, self.nck, self.nbr, c.alpha,
                                          c.beta, c.gamma, self.V,
                                          self.rng.random(self.n_words), c.prior == "hdp")
        self.prune()
        self.words_refined += done
        return done

    def prune(self, min_words: int | None = None) -> int:
        """Dissolve topics holding fewer than ``min_words`` words (default
        ``config.min_topic_words``; 0 does nothing); returns how many were dissolved.

        With the flat birth term ``alpha gamma / V`` a word that no topic of its neighbourhood
        has seen founds a topic of its own often enough that few-word topics fill every slot up
        to ``k_max`` within the first frames, whatever gamma is.  Requiring a minimum evidence
        keeps the births that take hold: each word of a dissolved topic is Gibbs-resampled among
        the remaining topics (same conditional, no birth term), so the counts stay consistent,
        and the freed slots are open to new births.  The largest topic is never dissolved.  The
        last entries of ``topic_history`` and ``significant_history`` are updated.
        """
        m = positive_int(self.config.min_topic_words if min_words is None else min_words,
                         "min_words", allow_zero=True)
        small = (self.nk > 0) & (self.nk < m)
        small[int(np.argmax(self.nk))] = False
        if not small.any():
            return 0
        idx = _gibbs.words_in_topics(self.z, self.n_words, small)
        c = self.config
        _gibbs.reassign_words(idx, self.word, self.cell, self.z, self.nkw, self.nk, self.nck,
                              self.nbr, ~small, c.alpha, c.beta, c.gamma, self.V,
                              self.rng.random(len(idx)), c.prior == "hdp")
        if self.topic_history:
            self.topic_history[-1] = self.n_topics
        if self.significant_history:
            self.significant_history[-1] = self.n_significant_topics()
        return int(small.sum())

    # -- outputs ------------------------------------------------------------------------------
    @property
    def cell_rc(self) -> np.ndarray:
        """``(n_cells, 2)`` grid (row, col) of each cell (time and z bins dropped)."""
        return self.cell_key[: self.n_cells, 2:]

    @property
    def n_topics(self) -> int:
        """Topics holding at least one word."""
        return int(np.count_nonzero(self.nk))

    def n_significant_topics(self, min_share: float = 0.01) -> int:
        """Topics holding at least ``min_share`` of all words (births that took hold)."""
        return int(np.count_nonzero(self.nk >= min_share * max(1, self.n_words)))

    def active_topics(self) -> np.ndarray:
        return np.flatnonzero(self.nk > 0)

    def descriptors(self) -> np.ndarray:
        """``(K, V)`` topic-word distributions phi_k of the active topics (rows sum to 1)."""
        act = self.active_topics()
        phi = self.nkw[act].astype(np.float64) + self.config.beta
        return phi / phi.sum(1, keepdims=True)

    def _theta(self, cells: np.ndarray) -> np.ndarray:
        """Neighbourhood-smoothed topic mixtures ``(n, K_max)`` of cells."""
        a = self.config.alpha
        nb = self.nbr[cells]  # (n, M)
        counts = np.where(nb[..., None] >= 0, self.nck[np.maximum(nb, 0)], 0).sum(1)
        act = (self.nk > 0).astype(np.float64)
        th = (counts + a) * act
        s = th.sum(1, keepdims=True)
        return np.divide(th, s, out=np.zeros_like(th), where=s > 0)

    def _perplexity(self, ids: np.ndarray, cells: np.ndarray) -> float:
        if self.n_topics == 0:
            return float(self.V)  # nothing known: uniform over the vocabulary
        uniq, inv = np.unique(cells, return_inverse=True)
        th = self._theta(uniq)  # per cell once, not per word
        return _frame_perplexity(ids, inv.reshape(-1).astype(np.int64), th, self.nkw, self.nk,
                                 float(self.config.beta), self.V)

    def cell_perplexity(self) -> np.ndarray:
        """Per-cell perplexity of its words under the current model: ``(rows, cols)``, NaN
        where unobserved (averaged over time and z bins)."""
        out = np.full(self.grid.shape, np.nan)
        if self.n_words == 0:
            return out
        ids, cells = self.word[: self.n_words], self.cell[: self.n_words]
        # theta per cell once, then per word in chunks: temporaries stay bounded however
        # many words the model holds (per word it would be (words, neighbours, K))
        step = 1 << 16
        th_c = np.concatenate([self._theta(np.arange(a, min(a + step, self.n_cells)))
                               for a in range(0, self.n_cells, step)])
        denom = self.nk + self.V * self.config.beta
        logp = np.empty(len(ids))
        for a in range(0, len(ids), step):
            w, c = ids[a:a + step], cells[a:a + step]
            phi = (self.nkw[:, w].T + self.config.beta) / denom
            logp[a:a + step] = np.log((th_c[c] * phi).sum(1))
        flat = self.grid.ravel(self.cell_rc[cells])
        s = np.bincount(flat, logp, minlength=self.grid.n_cells)
        n = np.bincount(flat, minlength=self.grid.n_cells)
        with np.errstate(invalid="ignore", divide="ignore"):
            out.reshape(-1)[:] = np.exp(-s / n)
        return out

    def semantic_map(self, truth: np.ndarray | None = None,
                     class_names: tuple[str, ...] | None = None) -> SemanticMap:
        """Per-cell topic distributions over the active topics (own counts plus alpha; time and
        z bins merged); the ML label is the most frequent topic.  ``truth`` (rows, cols) is
        attached."""
        act = self.active_topics()
        counts = np.zeros((self.grid.n_cells, len(act)), np.float64)
        if self.n_cells:
            flat = self.grid.ravel(self.cell_rc)
            np.add.at(counts, flat, self.nck[: self.n_cells][:, act])
        observed = counts.sum(1) > 0
        P = np.zeros_like(counts)
        P[observed] = (counts[observed] + self.config.alpha) / (
            counts[observed].sum(1, keepdims=True) + self.config.alpha * len(act))
        rows, cols = self.grid.shape
        return SemanticMap(self.grid, P.reshape(rows, cols, len(act)).astype(np.float32),
                           observed.reshape(rows, cols), truth, class_names,
                           tuple(f"topic{k}" for k in act))

    def check_counts(self) -> None:
        """Raise if the count tables disagree with the word assignments (a debugging aid)."""
        n, K = self.n_words, self.config.k_max
        z, w, c = self.z[:n], self.word[:n], self.cell[:n]
        nkw = np.zeros_like(self.nkw)
        np.add.at(nkw, (z, w), 1)
        nck = np.zeros((self.n_cells, K), np.int64)
        np.add.at(nck, (c, z), 1)
        nkw += self.frozen_nkw
        if self.n_frozen:
            nck += self.frozen_nck[: self.n_cells]
        if not (np.array_equal(nkw, self.nkw) and np.array_equal(self.nk, nkw.sum(1))
                and np.array_equal(nck, self.nck[: self.n_cells])):
            raise AssertionError("topic model counts are inconsistent with the assignments")

    @property
    def bytes_per_word(self) -> int:
        """Bytes each stored word costs (word id, cell, topic and list link arrays); everything
        else is per cell or per topic, so memory grows linearly with the words seen."""
        return sum(a.itemsize for a in (self.word, self.cell, self.z, self.nxt))

    # -- persistence --------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        from ..io.files import save_npz

        n, C = self.n_words, self.n_cells
        arrays = {"word": self.word[:n], "cell": self.cell[:n], "z": self.z[:n],
                  "nxt": self.nxt[:n], "head": self.head[:C], "nck": self.nck[:C],
                  "nbr": self.nbr[:C], "nkw": self.nkw, "nk": self.nk,
                  "cell_key": self.cell_key, "cell_last_seen": self.cell_last_seen,
                  "vocabulary": self.extractor.vocabulary.centres}
        if self.n_frozen:
            arrays.update(frozen_nkw=self.frozen_nkw, frozen_nck=self.frozen_nck[:C])
        meta = {"config": asdict(self.config), "grid": self.grid.to_dict(), "V": self.V,
                "extractor": self.extractor.settings(),
                "n_frames": self.n_frames, "topic_history": self.topic_history,
                "perplexity_history": self.perplexity_history, "n_frozen": self.n_frozen}
        npz, _ = save_npz(path, arrays, meta, "topic_model")
        return npz

    @classmethod
    def load(cls, path: str | Path, *, rng: np.random.Generator | None = None) -> TopicModel:
        from ..io.files import load_npz
        from .vocabulary import BinaryVocabulary

        arrays, meta = load_npz(path, "topic_model")
        try:
            # files written before the saturation gate extracted hue words from every pixel
            settings = {**WordExtractor.LEGACY,
                        **meta.get("extractor", {"min_saturation": 0})}
            model = cls(GridSpec.from_dict(meta["grid"]),
                        TopicModelConfig(**{"min_topic_words": 0, **meta["config"]}),
                        extractor=WordExtractor(BinaryVocabulary(arrays["vocabulary"]),
                                                **settings), rng=rng)
        except (KeyError, TypeError) as exc:
            raise CorruptFileError(f"topic model {path}: bad metadata ({exc})") from None
        if model.V != meta["V"]:
            raise CorruptFileError(f"topic model {path}: vocabulary size {model.V} != "
                                   f"{meta['V']}")
        n, C = len(arrays["word"]), len(arrays["head"])
        model.n_words, model.n_cells = 0, 0
        model._alloc_words(max(n, 16))
        model._alloc_cells(max(C, 16))
        for k in ("word", "cell", "z", "nxt"):
            getattr(model, k)[:n] = arrays[k]
        model.head[:C], model.nck[:C], model.nbr[:C] = arrays["head"], arrays["nck"], \
            arrays["nbr"]
        model.nkw[:], model.nk[:] = arrays["nkw"], arrays["nk"]
        model.n_words, model.n_cells = n, C
        key = arrays["cell_key"]
        if key.shape[1] == 3:  # files from before z bins: (time bin, row, col)
            key = np.insert(key, 1, 0, axis=1)
        model.cell_key = key
        model.cell_last_seen = arrays["cell_last_seen"]
        model._key_to_id = {tuple(int(v) for v in k): i for i, k in enumerate(model.cell_key)}
        model.n_frames = int(meta["n_frames"])
        model.n_frozen = int(meta.get("n_frozen", 0))
        if model.n_frozen:
            model.frozen_nkw[:] = arrays["frozen_nkw"]
            model.frozen_nck = np.zeros((len(model.head), model.config.k_max), np.int32)
            model.frozen_nck[:C] = arrays["frozen_nck"]
        model.topic_history = list(meta["topic_history"])
        model.perplexity_history = list(meta["perplexity_history"])
        return model

