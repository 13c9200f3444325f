"""Semantic map extrapolation (Sec. 6.4.3): predict the class distribution of unvisited cells.

:class:`KNNExtrapolator` implements Eq. (6.4.10): observed cells keep their distribution; an
unvisited cell gets the inverse-squared-distance weighted mean of its ``nu = 3`` nearest
observed cells (distances in cells; ties to the first in row-major order), found through a
KD-tree and kept from call to call as the observed cells grow.
:class:`OracleExtrapolator` knows the whole map (the "Oracle" columns of Tables 6.1-6.2).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

from .._validate import positive_int
from ..errors import ShapeError

__all__ = ["KNNExtrapolator", "OracleExtrapolator"]


class KNNExtrapolator:
    """``nu`` nearest observed cells, weights ``|u - v|^-2`` (Eq. 6.4.10).

    "Nearest" is exact and deterministic: the ``nu`` smallest ``(squared distance, flat index)``
    pairs, so among equidistant cells (common on a grid) the one first in row-major order wins,
    on every machine and scipy version (a KD-tree returns ties in the order of its traversal).

    A mission calls this after every few newly seen cells, so the instance keeps the
    neighbours it found: when ``observed`` only grew since the last call, each cell's new
    nearest set is the nearest among its old one and the new cells (exact, as the ``nu``
    nearest of a union lie among the ``nu`` nearest of each part).  A few new cells are
    compared with every unobserved cell (``O(cells x new)``); many (the first call, a long
    transit) go through a scipy KD-tree over them.  Any other change of the mask starts again.
    The result is a function of the arguments alone, whatever came before.

    ``reuse_output=True`` (what a mission uses) keeps the result too and returns it, read-only:
    the next call updates it in place, recomputing only the rows whose nearest list took in a
    new cell or holds an observed cell whose distribution changed (on a 1000 x 1000 map a few
    new cells touch a few percent of the rows; copying 64 MB would cost more than the update).
    A result kept past the next call must then be copied.  The values are the same bits as
    without it.
    """

    name = "KNN"
    _TREE_MIN = 400  # new cells from which a KD-tree over them beats all pairs (~10 ms)
    _TREE_EXTRA = 8  # neighbours asked of it beyond nu, to see past ties
    _TILE = 16  # reuse_output: cells a side of the tiles skipped whole when no new cell is near

    def __init__(self, nu: int = 3, *, reuse_output: bool = False):
        self.nu = positive_int(nu, "nu")
        self.reuse_output = bool(reuse_output)
        self._mask: np.ndarray | None = None  # the observed mask the keys are for
        self._keys: np.ndarray | None = None  # (cells, nu) int64: d2 << shift | index, sorted
        self._out: np.ndarray | None = None  # (cells, K) the last result (reuse_output)
        self._seen: np.ndarray | None = None  # (n,) int64 observed cells the result is for
        self._seen_z: np.ndarray | None = None  # (n, K) their distributions then

    def __call__(self, Z_obs: np.ndarray, observed: np.ndarray) -> np.ndarray:
        """``Z_obs (R, C, K)`` (values at unobserved cells ignored), ``observed (R, C)`` bool
        -> ``Z~ (R, C, K)``; all zeros where nothing has been observed yet."""
        Z_obs = np.asarray(Z_obs, np.float64)
        observed = np.asarray(observed, bool)
        if Z_obs.ndim != 3 or Z_obs.shape[:2] != observed.shape:
            raise ShapeError(f"map {Z_obs.shape} is not (R, C, K) over the observed mask "
                             f"{observed.shape}")
        if not observed.any() or observed.all():
            return Z_obs * observed[..., None]
        flat = observed.ravel()
        Z2 = np.ascontiguousarray(Z_obs.reshape(observed.size, -1))
        if self.reuse_output:
            return self._update(Z2, observed).reshape(Z_obs.shape)
        new, _ = self._neighbours(observed)
        out = np.empty_like(Z_obs)
        # one pass over the map: observed cells copied, the others' nearest lists merged with
        # the few new cells and their weighted mean taken (memory-bound on large maps)
        _merge_and_mean(Z2, flat, self._keys, new, observed.shape[1],
                        out.reshape(observed.size, -1))
        return out

    def _update(self, Z: np.ndarray, observed: np.ndarray) -> np.ndarray:
        """``reuse_output``: bring ``self._out`` up to date in place; returns a read-only view."""
        flat, ncols = observed.ravel(), observed.shape[1]
        if self._out is None or self._out.shape != Z.shape:
            self._out, self._mask = np.empty_like(Z), None  # every row below
        new, every_row = self._neighbours(observed)
        if every_row:
            # every row: the first call, a mask that shrank, or many new cells (a KD-tree)
            _merge_and_mean(Z, flat, self._keys, new, ncols, self._out)
            t = self._TILE
            self._tmax = np.empty((-(-observed.shape[0] // t), -(-ncols // t)), np.int64)
            _tile_max(self._keys, flat, ncols, t, self._tmax)
            self._seen = np.flatnonzero(flat)
        else:
            old, old_z = self._seen, self._seen_z
            dirty = old[(Z[old] != old_z).any(axis=1)] if len(old) else old
            self._out[new] = Z[new]
            self._out[dirty] = Z[dirty]
            mark = np.zeros(flat.size if len(dirty) else 0, bool)
            mark[dirty] = True
            _update_rows(Z, flat, self._keys, new, mark, ncols, self._TILE, self._tmax,
                         self._out)
            self._seen = np.concatenate([old, new])
        self._seen_z = Z[self._seen]
        view = self._out.view()
        view.flags.writeable = False
        return view

    def _neighbours(self, observed: np.ndarray) -> tuple[np.ndarray, bool]:
        """Update ``self._keys``, ``(cells, nu)`` sorted keys ``d2 << shift | index`` of the
        nearest observed cells of each unobserved cell (``_NONE`` where fewer exist), from the
        last call when ``observed`` only grew.  Returns the new cells still to be merged (a
        few: the compiled passes merge them; many went through a tree) and whether every
        row's list changed (a fresh start, or the tree)."""
        reset = self._mask is None or self._mask.shape != observed.shape
        if not reset:  # one pass: the new cells, and whether any was dropped
            new, reset = _grown(self._mask.ravel(), observed.ravel())
        if reset:
            self._keys = np.full((observed.size, self.nu), _NONE, np.int64)
            new = np.flatnonzero(observed.ravel())
        tree = len(new) >= self._TREE_MIN
        if tree:
            self._merge_from_tree(np.flatnonzero(~observed.ravel()), new, observed.shape[1])
            new = new[:0]
        self._mask = observed.copy()
        return new, reset or tree

    def _merge_from_tree(self, query: np.ndarray, new: np.ndarray, ncols: int) -> None:
        """Merge many new cells through a KD-tree over them: its ``nu + extra`` nearest of
        each query cell, exact integer keys, and for the rows where equidistant cells may
        have been cut off (the last returned is as near as the ``nu``-th) every new cell."""
        s = _shift(self._keys.shape[0])
        k = min(self.nu + self._TREE_EXTRA, len(new))
        pts = np.stack(np.divmod(new, ncols), axis=1)
        qs = np.stack(np.divmod(query, ncols), axis=1)
        _, j = cKDTree(pts).query(qs, k=k)
        j = j.reshape(len(query), k)
        d2 = ((qs[:, None, :] - pts[j]) ** 2).sum(-1)
        cand = np.sort((d2 << s) | new[j], axis=1)
        if k < len(new):  # complete where the k-th is no farther than the nu-th
            cut = cand[:, -1] >> s == cand[:, min(self.nu, k) - 1] >> s
            cand[cut] = _NONE
            _merge_nearest(self._keys, query[cut], new, ncols)
        _merge_sorted(self._keys, query, cand)


_NONE = np.iinfo(np.int64).max  # no neighbour (fewer than nu observed cells)


@numba.njit(cache=True)
def _shift(n):  # pragma: no cover - compiled
    """Bits that hold a flat index below ``n``: a key is ``d2 << shift | index``, so it
    orders by squared distance, then by index, and splits without an integer division."""
    s = 0
    while (1 << s) < n:
        s += 1
    return s


def _grown(old: np.ndarray, now: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(cells in now but not in old, whether old holds a cell now lacks)`` of two flat
    bool masks (two vectorised passes: 3x faster than one compiled branchy pass on a
    1000 x 1000 map)."""
    if (old > now).any():
        return np.zeros(0, np.int64), True
    return np.flatnonzero(now > old), False


@numba.njit(cache=True)
def _insert(keys, q, key):  # pragma: no cover - compiled
    """Put ``key`` into the sorted row ``keys[q]`` if it is below the row's last (which
    drops out); returns whether it went in."""
    nu = keys.shape[1]
    if key >= keys[q, nu - 1]:
        return False
    k = nu - 1
    while k > 0 and keys[q, k - 1] > key:
        keys[q, k] = keys[q, k - 1]
        k -= 1
    keys[q, k] = key
    return True


@numba.njit(cache=True)
def _merge_nearest(keys, query, new, ncols):  # pragma: no cover - compiled
    """Insert every cell of ``new`` into the sorted nearest lists ``keys[q]`` of each cell
    ``q`` in ``query`` (key ``d2 << shift | index``: by distance, then by index)."""
    s = _shift(keys.shape[0])
    for qi in range(len(query)):
        q = query[qi]
        qr, qc = q // ncols, q % ncols
        for j in range(len(new)):
            p = new[j]
            dr, dc = qr - p // ncols, qc - p % ncols
            _insert(keys, q, ((dr * dr + dc * dc) << s) | p)


@numba.njit(cache=True)
def _merge_sorted(keys, query, cand):  # pragma: no cover - compiled
    """Merge each sorted candidate row ``cand[i]`` (``_NONE`` padded) into ``keys[query[i]]``;
    candidates are cells not in ``keys`` yet."""
    for i in range(len(query)):
        q = query[i]
        for key in cand[i]:
            if not _insert(keys, q, key):
                break  # sorted: no later candidate is nearer either


@numba.njit(cache=True)
def _mean_rows(Z, keys, rows, s, out):  # pragma: no cover - compiled
    """``out[q]`` for each ``q`` in ``rows``: the weighted mean of the rows of ``Z`` in the
    nearest list ``keys[q]``, ``w = 1 / d2`` (Eq. 6.4.10), summed in the order of the list.
    The sums go to a scratch row allocated here, apart from ``out`` and ``Z``, so that the
    compiler keeps them in registers: 3-4x faster than summing in ``out[q]`` (or in a scratch
    row passed in), the same bits."""
    nu = keys.shape[1]
    low = (1 << s) - 1
    K = Z.shape[1]
    acc = np.empty(K)
    for i in range(len(rows)):
        q = rows[i]
        for k in range(K):
            acc[k] = 0.0
        total = 0.0
        for j in range(nu):
            key = keys[q, j]
            if key == _NONE:
                break
            w = 1.0 / (key >> s)
            total += w
            zp = Z[key & low]
            for k in range(K):
                acc[k] += w * zp[k]
        oq = out[q]
        for k in range(K):
            oq[k] = acc[k] / total


@numba.njit(cache=True)
def _merge_and_mean(Z, observed, keys, new, ncols, out):  # pragma: no cover - compiled
    """Every cell in one pass: an observed cell's row of ``out`` is its ``Z``; another's
    nearest list ``keys[q]`` takes in the cells of ``new`` and its row is the weighted mean
    of its neighbours (:func:`_mean_rows`, a row of the map at a time)."""
    n = keys.shape[0]
    s = _shift(n)
    K = Z.shape[1]
    rows = np.empty(ncols, np.int64)
    for qr in range(n // ncols):
        m = 0
        for qc in range(ncols):
            q = qr * ncols + qc
            if observed[q]:
                for k in range(K):
                    out[q, k] = Z[q, k]
                continue
            for j in range(len(new)):
                p = new[j]
                dr, dc = qr - p // ncols, qc - p % ncols
                _insert(keys, q, ((dr * dr + dc * dc) << s) | p)
            rows[m] = q
            m += 1
        _mean_rows(Z, keys, rows[:m], s, out)


@numba.njit(cache=True)
def _tile_max(keys, observed, ncols, tile, tmax):  # pragma: no cover - compiled
    """``tmax[i, j]``: the largest last key (farthest ``nu``-th neighbour) over the unobserved
    cells of tile ``(i, j)`` (``tile`` x ``tile`` cells); 0 where every cell is observed."""
    n, nu = keys.shape
    nrows = n // ncols
    for ti in range(tmax.shape[0]):
        for tj in range(tmax.shape[1]):
            best = 0
            for qr in range(ti * tile, min((ti + 1) * tile, nrows)):
                for qc in range(tj * tile, min((tj + 1) * tile, ncols)):
                    q = qr * ncols + qc
                    if not observed[q] and keys[q, nu - 1] > best:
                        best = keys[q, nu - 1]
            tmax[ti, tj] = best


@numba.njit(cache=True)
def _update_rows(Z, observed, keys, new, dirty, ncols, tile, tmax, out):  # pragma: no cover
    """In place, the unobserved rows of ``out`` whose nearest list ``keys[q]`` takes in a cell
    of ``new`` or holds a cell marked in ``dirty`` (empty: none); each recomputed as
    :func:`_merge_and_mean` does.  Without dirty cells, a tile whose every cell's last
    neighbour (``tmax``, an upper bound: keys only fall) is nearer than the new cells'
    bounding box is skipped unread, and a row when its own is (exact: keys compare as
    distance, then index); ``tmax`` is refreshed for the tiles read."""
    n, nu = keys.shape
    nrows = n // ncols
    s = _shift(n)
    low = (1 << s) - 1
    rows = np.empty(tile * tile, np.int64)  # a tile's rows to recompute
    m = len(new)
    pr = np.empty(m, np.int64)
    pc = np.empty(m, np.int64)
    for j in range(m):
        pr[j], pc[j] = new[j] // ncols, new[j] % ncols
    r0 = r1 = c0 = c1 = 0
    if m:
        r0, r1, c0, c1 = pr.min(), pr.max(), pc.min(), pc.max()
    check = len(dirty) > 0
    for ti in range(tmax.shape[0]):
        a0, a1 = ti * tile, min((ti + 1) * tile, nrows) - 1
        tr = r0 - a1 if a1 < r0 else (a0 - r1 if a0 > r1 else 0)
        for tj in range(tmax.shape[1]):
            b0, b1 = tj * tile, min((tj + 1) * tile, ncols) - 1
            tc = c0 - b1 if b1 < c0 else (b0 - c1 if b0 > c1 else 0)
            if not check and (m == 0 or ((tr * tr + tc * tc) << s) > tmax[ti, tj]):
                continue
            best = 0
            todo = 0
            for qr in range(a0, a1 + 1):
                br = r0 - qr if qr < r0 else (qr - r1 if qr > r1 else 0)
                for qc in range(b0, b1 + 1):
                    q = qr * ncols + qc
                    if observed[q]:
                        continue
                    changed = False
                    if m:
                        bc = c0 - qc if qc < c0 else (qc - c1 if qc > c1 else 0)
                        if ((br * br + bc * bc) << s) <= keys[q, nu - 1]:
                            for j in range(m):
                                dr, dc = qr - pr[j], qc - pc[j]
                                if _insert(keys, q, ((dr * dr + dc * dc) << s) | new[j]):
                                    changed = True
                    if keys[q, nu - 1] > best:
                        best = keys[q, nu - 1]
                    if not changed and check:
                        for j in range(nu):
                            key = keys[q, j]
                            if key == _NONE:
                                break
                            if dirty[key & low]:
                                changed = True
                                break
                    if changed:
                        rows[todo] = q
                        todo += 1
            _mean_rows(Z, keys, rows[:todo], s, out)
            tmax[ti, tj] = best


class OracleExtrapolator:
    """The complete semantic map, known in advance: ``Z_true (R, C, k)``, or a semantic source
    (``current()``) whose whole map, as it stands at each call, is taken as known."""

    name = "Oracle"

    def __init__(self, Z_true):
        self._source = Z_true if hasattr(Z_true, "current") else None
        self._Z = None if self._source is not None else np.asarray(Z_true, np.float64)

    @property
    def Z_true(self) -> np.ndarray:
        if self._source is not None:
            return np.asarray(self._source.current(), np.float64)
        return self._Z

    def __call__(self, Z_obs: np.ndarray, observed: np.ndarray) -> np.ndarray:
        return self.Z_true
