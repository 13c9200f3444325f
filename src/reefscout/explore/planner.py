"""Path planning on the cell grid (Sec. 6.4.4): boustrophedon surveys (stage 1, Eq. 6.4.12), the
hotspot planner (stage 2, Eqs. 6.4.14-6.4.20) and the naive 8-connected greedy baseline.

Cells are ``(row, col)``; the robot moves between 8-connected neighbours, a step of length
1 or sqrt(2) cells (``cell_m`` metres each).  A path never leaves the area of operations it is
given: straight connections that would are replaced by a breadth-first shortest path inside.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import ndimage

from .._validate import positive_int
from ..errors import ShapeError, ValueRangeError

__all__ = ["GreedyPlanner", "HotspotPlanner", "Plan", "boustrophedon_cells", "chain", "connect",
           "line_cells", "path_length", "two_opt"]


@dataclass
class Plan:
    """A planned path.  ``cells (N, 2)``: cells to visit after the current one, in order;
    ``hotspots``: the meta-trajectory, one ``(n_i, 2)`` array of cells per hotspot, in visiting
    order; ``threshold``: the reward threshold ``c_n`` (Eq. 6.4.16); ``segments``: which hotspot
    each cell covers."""

    cells: np.ndarray
    hotspots: list = field(default_factory=list)
    threshold: float = 0.0
    #: (N,) int: for each cell, the index in ``hotspots`` of the hotspot it covers, -1 for
    #: cells in transit between hotspots; None when the planner does not say
    segments: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.cells)


def path_length(cells: np.ndarray, start=None) -> float:
    """Length in cells of a path of 8-connected steps (from ``start`` if given)."""
    c = np.asarray(cells, float).reshape(-1, 2)
    if start is not None:
        c = np.vstack([np.asarray(start, float)[None], c])
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()) if len(c) > 1 else 0.0


def reachable(cells: np.ndarray, start, horizon: float) -> int:
    """How many leading cells of the path ``cells (N, 2)`` from ``start`` lie within
    ``horizon`` cells of travel (Eq. 6.4.15: the robot visits at most ``h_n`` locations before
    the mission ends).  A hotspot plan may run past its horizon, since its last hotspot is
    covered whole (Eq. 6.4.20 stops adding hotspots once the horizon is exceeded); only this
    prefix is the feasible trajectory whose cells ``Omega(tau)`` Eqs. (6.4.23)-(6.4.24) sum."""
    c = np.asarray(cells, float).reshape(-1, 2)
    if not len(c):
        return 0
    steps = np.linalg.norm(np.diff(np.vstack([np.asarray(start, float)[None], c]), axis=0),
                           axis=1)
    return int(np.searchsorted(np.cumsum(steps), float(horizon) + 1e-9, side="right"))


def line_cells(a, b) -> np.ndarray:
    """Cells of a straight 8-connected line from ``a`` (excluded) to ``b`` (included)."""
    a, b = np.asarray(a, int), np.asarray(b, int)
    n = int(np.abs(b - a).max())
    if n == 0:
        return np.zeros((0, 2), int)
    t = np.arange(1, n + 1) / n
    return np.rint(a[None] + t[:, None] * (b - a)[None]).astype(int)


@numba.njit(cache=True)
def _bfs_path(a0, a1, b0, b1, area):
    """Flat indices of a shortest 8-connected path inside ``area`` from ``(a0, a1)``
    (excluded) to ``(b0, b1)`` (included), breadth first with the moves in row-major order;
    empty when ``b`` cannot be reached (or is ``a``)."""
    R, C = area.shape
    prev = np.full(R * C, -1, np.int64)
    seen = np.zeros(R * C, np.bool_)
    queue = np.empty(R * C, np.int64)
    src, dst = a0 * C + a1, b0 * C + b1
    queue[0], head, tail = src, 0, 1
    seen[src] = True
    while head < tail:
        cur = queue[head]
        head += 1
        if cur == dst:
            break
        r, c = cur // C, cur % C
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                nr, nc = r + dr, c + dc
                if (dr or dc) and 0 <= nr < R and 0 <= nc < C and area[nr, nc]:
                    k = nr * C + nc
                    if not seen[k]:
                        seen[k] = True
                        prev[k] = cur
                        queue[tail] = k
                        tail += 1
    if not seen[dst]:
        return np.empty(0, np.int64)
    n, k = 0, dst
    while k != src:
        n += 1
        k = prev[k]
    out = np.empty(n, np.int64)
    k = dst
    for i in range(n - 1, -1, -1):
        out[i] = k
        k = prev[k]
    return out


def _bfs(a, b, area: np.ndarray) -> np.ndarray:
    """Shortest 8-connected path inside ``area`` from ``a`` (excluded) to ``b`` (included)."""
    a, b = tuple(int(v) for v in a), tuple(int(v) for v in b)
    if a == b:
        return np.zeros((0, 2), int)
    area = np.ascontiguousarray(area, bool)
    flat = _bfs_path(a[0], a[1], b[0], b[1], area)
    if not len(flat):
        raise ValueRangeError(f"cell {b} cannot be reached from {a} inside the area of "
                              "operations")
    return np.stack(np.divmod(flat, area.shape[1]), axis=1).astype(int)


def connect(a, b, area: np.ndarray | None) -> np.ndarray:
    """Straight line, or a BFS path when the line would leave ``area``."""
    seg = line_cells(a, b)
    if area is None or len(seg) == 0 or area[seg[:, 0], seg[:, 1]].all():
        return seg
    return _bfs(a, b, area)


def chain(waypoints: np.ndarray, area: np.ndarray | None, start=None) -> np.ndarray:
    """Cells visiting ``waypoints (n, 2)`` in order (from ``start`` if given, excluded):
    neighbouring waypoints are joined directly, others by :func:`connect`."""
    w = np.asarray(waypoints, int).reshape(-1, 2)
    if start is not None:
        w = np.vstack([np.asarray(start, int)[None], w])
    if len(w) > 1:  # no zero-length steps
        w = w[np.concatenate([[True], np.abs(np.diff(w, axis=0)).max(1) > 0])]
    if len(w) < 2:
        return w[1:] if start is not None else w
    gap = np.abs(np.diff(w, axis=0)).max(1)
    if np.all(gap <= 1):
        return w[1:] if start is not None else w
    parts = [] if start is not None else [w[:1]]
    j0 = 0
    for j in np.flatnonzero(gap > 1):
        parts.append(w[j0 + 1:j + 1])
        parts.append(connect(w[j], w[j + 1], area))
        j0 = j + 1
    parts.append(w[j0 + 1:])
    return np.vstack(parts)


def boustrophedon_cells(rows: tuple[int, int], cols: tuple[int, int], n_arms: int,
                        *, start_corner: int = 0) -> np.ndarray:
    """Lawnmower over rows ``[r0, r1]`` x cols ``[c0, c1]`` (inclusive): ``n_arms`` east-west
    legs evenly spaced in rows, joined at alternating ends; a contiguous 8-connected path.
    ``start_corner`` 0..3 flips the pattern (bit 0: start at the east end, bit 1: start at
    the north edge)."""
    n_arms = positive_int(n_arms, "n_arms")
    r0, r1 = sorted(rows)
    c0, c1 = sorted(cols)
    legs = np.rint(np.linspace(r0, r1, n_arms)).astype(int) if n_arms > 1 else np.array([r0])
    if start_corner & 2:
        legs = legs[::-1]
    east_first = not (start_corner & 1)
    verts = []
    for i, r in enumerate(legs):
        a, b = (c0, c1) if (i % 2 == 0) == east_first else (c1, c0)
        verts += [(r, a), (r, b)]
    return chain(np.array(verts), None)


@numba.njit(cache=True)
def _tour_length(order, cen, start):
    total = 0.0
    pr, pc = start[0], start[1]
    for i in order:
        total += np.sqrt((cen[i, 0] - pr) ** 2 + (cen[i, 1] - pc) ** 2)
        pr, pc = cen[i, 0], cen[i, 1]
    return total


@numba.njit(cache=True)
def _two_opt(order, cen, start, max_passes):
    """2-opt on an open tour from ``start``: reverse ``order[i:j+1]`` while that shortens it."""
    n = order.size
    best = _tour_length(order, cen, start)
    for _ in range(max_passes):
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                cand = order.copy()
                cand[i:j + 1] = order[i:j + 1][::-1]
                length = _tour_length(cand, cen, start)
                if length < best - 1e-9:
                    order, best, improved = cand, length, True
        if not improved:
            break
    return order


def two_opt(order, centroids, start, max_passes: int = 8) -> np.ndarray:
    """2-opt ordering of hotspot centroids ``(n, 2)`` visited from ``start``; the result is
    never longer than the input order."""
    return _two_opt(np.asarray(order, np.int64), np.asarray(centroids, float),
                    np.asarray(start, float), int(max_passes))


@numba.njit(cache=True)
def _greedy_meta(rew, size, cen, start, horizon, max_passes):
    """Greedy meta-trajectory (Eqs. 6.4.17-6.4.20) with 2-opt after every insertion."""
    n = rew.size
    used = np.zeros(n, np.bool_)
    order = np.empty(0, np.int64)
    while order.size < n:
        # score gain of appending H after the current last hotspot (Eq. 6.4.17)
        if order.size == 0:
            lr, lc = start[0], start[1]
        else:
            lr, lc = cen[order[-1], 0], cen[order[-1], 1]
        best, bi = -1.0, -1
        for h in range(n):
            if used[h]:
                continue
            d = np.sqrt((cen[h, 0] - lr) ** 2 + (cen[h, 1] - lc) ** 2)  # Eq. (6.4.18)
            s = rew[h] / (size[h] + d)
            if s > best:
                best, bi = s, h
        used[bi] = True
        order = np.append(order, bi)
        order = _two_opt(order, cen, start, max_passes)
        length = _tour_length(order, cen, start)
        for h in order:
            length += size[h]
        if length >= horizon:  # Eq. (6.4.20)
            break
    return order


@numba.njit(cache=True)
def _push(buf, n, m):
    """``buf`` with room for ``m`` more rows after its first ``n`` (doubled when full)."""
    if n + m <= buf.shape[0]:
        return buf
    new = np.empty((max(2 * buf.shape[0], n + m), buf.shape[1]), np.int64)
    new[:n] = buf[:n]
    return new


@numba.njit(cache=True)
def _connect_into(buf, n, a0, a1, b0, b1, area, seg):
    """Append :func:`connect` ``(a, b)`` (``b`` included) to ``buf[:n]`` as ``(row, col,
    seg)`` rows: the straight line of :func:`line_cells` when it stays in ``area``, else the
    BFS path.  Returns ``(buf, n, ok)``; ``ok`` is False when ``b`` cannot be reached."""
    m = max(abs(b0 - a0), abs(b1 - a1))
    if m == 0:
        return buf, n, True
    buf = _push(buf, n, m)
    for i in range(1, m + 1):  # the same arithmetic as line_cells
        t = i / m
        r, c = int(np.rint(a0 + t * (b0 - a0))), int(np.rint(a1 + t * (b1 - a1)))
        if not area[r, c]:
            break
        buf[n + i - 1, 0], buf[n + i - 1, 1], buf[n + i - 1, 2] = r, c, seg
    else:
        return buf, n + m, True
    flat = _bfs_path(a0, a1, b0, b1, area)  # the line leaves the area: written over
    if flat.size == 0:
        return buf, n, False
    C = area.shape[1]
    buf = _push(buf, n, flat.size)
    for k in flat:
        buf[n, 0], buf[n, 1], buf[n, 2] = k // C, k % C, seg
        n += 1
    return buf, n, True


@numba.njit(cache=True)
def _coverage_path(cells, bounds, order, pos0, pos1, area):
    """The stage-2 path: for each hotspot ``cells[bounds[j]:bounds[j + 1]]`` (sorted by row,
    then column) with ``j = order[i]``, the transit from the current cell to the nearer end
    of its boustrophedon coverage (rows in order, every other one reversed) and
    then the coverage, consecutive cells that are not neighbours joined as :func:`connect`
    joins them.  Returns ``(path (N, 3) int: row, col, hotspot i or -1 in transit, ok)``;
    ``ok`` is False when a cell cannot be reached inside ``area``."""
    buf = np.empty((256, 3), np.int64)
    n = 0
    c0, c1 = pos0, pos1
    for i in range(order.size):
        j = order[i]
        comp = cells[bounds[j]:bounds[j + 1]]
        L = comp.shape[0]
        cover = np.empty((L, 2), np.int64)
        s, rank = 0, 0
        while s < L:  # one row of the hotspot, every other one reversed
            e = s
            while e < L and comp[e, 0] == comp[s, 0]:
                e += 1
            for q in range(s, e):
                src = q if rank % 2 == 0 else s + e - 1 - q
                cover[q, 0], cover[q, 1] = comp[src, 0], comp[src, 1]
            rank += 1
            s = e
        if max(abs(cover[L - 1, 0] - c0), abs(cover[L - 1, 1] - c1)) < \
                max(abs(cover[0, 0] - c0), abs(cover[0, 1] - c1)):
            cover = cover[::-1].copy()
        n0 = n
        buf, n, ok = _connect_into(buf, n, c0, c1, cover[0, 0], cover[0, 1], area, -1)
        if not ok:
            return buf[:0], False
        if n > n0:
            buf[n - 1, 2] = i  # cover[0] itself
        for q in range(1, L):
            a0, a1, b0, b1 = cover[q - 1, 0], cover[q - 1, 1], cover[q, 0], cover[q, 1]
            if max(abs(b0 - a0), abs(b1 - a1)) <= 1:
                buf = _push(buf, n, 1)
                buf[n, 0], buf[n, 1], buf[n, 2] = b0, b1, i
                n += 1
            else:
                buf, n, ok = _connect_into(buf, n, a0, a1, b0, b1, area, i)
                if not ok:
                    return buf[:0], False
        c0, c1 = cover[L - 1, 0], cover[L - 1, 1]
    return buf[:n], True


def area_window(area: np.ndarray) -> tuple[slice, slice]:
    """The bounding box of ``area``'s cells as two slices (empty when it has none): on a
    large site the area of operations is a small part of the map, and every whole-map pass
    of a plan (threshold, hotspot labelling) needs only this window."""
    rows, cols = np.flatnonzero(area.any(1)), np.flatnonzero(area.any(0))
    if not len(rows):
        return slice(0, 0), slice(0, 0)
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def _threshold(R: np.ndarray, area: np.ndarray, horizon: float) -> float | None:
    """Eq. (6.4.16): the largest reward c with at least ``horizon`` cells of the area at or
    above it (the smallest positive reward if fewer); None when no cell has any."""
    vals = R[area & (R > 0)]
    if vals.size == 0:
        return None
    h = max(int(np.ceil(horizon)), 1)
    return float(np.partition(vals, vals.size - h)[vals.size - h]) if vals.size > h else \
        float(vals.min())


class HotspotPlanner:
    """Stage-2 hotspot coverage planner (Sec. 6.4.4).

    ``plan(R, area, pos, horizon)``: ``R (rows, cols)`` reward map (0 at visited cells, Eq.
    6.4.11), ``area`` the area of operations ``X'_n`` (bool), ``pos`` the current cell,
    ``horizon`` ``h_n`` in cells (Eq. 6.4.15).  ``max_hotspots`` bounds the candidates (the
    richest by total reward) to keep the greedy construction fast on fragmented maps.
    """

    name = "hotspot"

    def __init__(self, max_hotspots: int = 64, two_opt_passes: int = 8):
        self.max_hotspots = positive_int(max_hotspots, "max_hotspots")
        self.two_opt_passes = positive_int(two_opt_passes, "two_opt_passes")

    def plan(self, R: np.ndarray, area: np.ndarray, pos, horizon: float,
             keep=None) -> Plan:
        """Plan from ``pos``.  ``keep (n, 2)``: the rest of the hotspot coverage the robot is
        in the middle of, in order (connecting cells included).  If every unvisited cell of
        it (``R > 0``) is still at or above the new threshold, the plan finishes it first, as
        ``hotspots[0]``, and plans the rest from its end.  Re-planning on a new label then
        does not abandon a half-covered hotspot and come back for it later."""
        R = np.asarray(R, np.float64)
        area = np.asarray(area, bool)
        if R.shape != area.shape:
            raise ShapeError(f"reward map {R.shape} and area {area.shape} differ")
        keep = None if keep is None else np.asarray(keep, int).reshape(-1, 2)
        if keep is not None and len(keep):
            win = area_window(area)
            c = _threshold(R[win], area[win], horizon)
            rk = R[keep[:, 0], keep[:, 1]]
            if c is not None and area[keep[:, 0], keep[:, 1]].all() \
                    and not np.any((rk > 0) & (rk < c)):
                R2 = R.copy()
                R2[keep[:, 0], keep[:, 1]] = 0.0
                rest = self._plan(R2, area, keep[-1], horizon - len(keep), win)
                return Plan(np.vstack([keep, rest.cells]), [keep, *rest.hotspots], c,
                            np.concatenate([np.zeros(len(keep), int),
                                            np.where(rest.segments < 0, -1,
                                                     rest.segments + 1)]))
        return self._plan(R, area, np.asarray(pos, int), horizon)

    def _plan(self, R: np.ndarray, area: np.ndarray, pos: np.ndarray, horizon: float,
              win: tuple[slice, slice] | None = None) -> Plan:
        # the whole-map passes look only at the area's bounding box (``win``, made here if
        # not given): the same cells in the same (row-major) order, so the same threshold,
        # hotspots and numbering
        win = area_window(area) if win is None else win
        Rw, aw = R[win], area[win]
        c = _threshold(Rw, aw, horizon)
        if c is None:
            return Plan(np.zeros((0, 2), int), segments=np.zeros(0, int))
        h = max(int(np.ceil(horizon)), 1)
        hot = aw & (Rw >= c) & (Rw > 0)
        lab, n = ndimage.label(hot)  # 4-connected components
        coords = np.argwhere(lab > 0)  # row-major: sorted by row, then column
        labs = lab[coords[:, 0], coords[:, 1]]
        # per hotspot: total reward, size and centroid (Eqs. 6.4.17-6.4.18)
        rew = np.bincount(labs, Rw[coords[:, 0], coords[:, 1]], n + 1)[1:]
        coords += (win[0].start, win[1].start)  # the map's cells again (exact integers)
        size = np.bincount(labs, minlength=n + 1)[1:].astype(float)
        cen = np.stack([np.bincount(labs, coords[:, j], n + 1)[1:] for j in (0, 1)],
                       axis=1) / size[:, None]
        top = np.argsort(-rew)[: self.max_hotspots]
        order = _greedy_meta(rew[top], size[top], cen[top], pos.astype(float), float(h),
                             self.two_opt_passes)
        srt = np.argsort(labs, kind="stable")
        cs = coords[srt]  # by hotspot, each still sorted by row, then column
        bounds = np.searchsorted(labs[srt], np.arange(1, n + 2))
        sel = top[order]
        comps = [cs[bounds[j]:bounds[j + 1]] for j in sel]
        path, ok = _coverage_path(cs.astype(np.int64), bounds.astype(np.int64),
                                   sel.astype(np.int64), int(pos[0]), int(pos[1]), area)
        if not ok:
            raise ValueRangeError("a hotspot cannot be reached from "
                                  f"{tuple(int(v) for v in pos)} inside the area of operations")
        return Plan(path[:, :2].astype(int), comps, c, path[:, 2].astype(int))


class GreedyPlanner:
    """Naive baseline (Sec. 6.5.3): ``horizon`` unit steps, each to the 8-neighbour (inside the
    area) of highest reward not yet on the path."""

    name = "greedy"

    def plan(self, R: np.ndarray, area: np.ndarray, pos, horizon: float, keep=None) -> Plan:
        """As :meth:`HotspotPlanner.plan`; ``keep (n, 2)`` (the rest of a coverage under way)
        is flown first, then the greedy steps from its end."""
        R = np.asarray(R, np.float64).copy()
        area = np.asarray(area, bool)
        if R.shape != area.shape:
            raise ShapeError(f"reward map {R.shape} and area {area.shape} differ")
        keep = np.zeros((0, 2), int) if keep is None else np.asarray(keep, int).reshape(-1, 2)
        if len(keep):
            R[keep[:, 0], keep[:, 1]] = 0.0
            rest = self.plan(R, area, keep[-1], horizon - len(keep))
            return Plan(np.vstack([keep, rest.cells]))
        rows, cols = R.shape
        cur = tuple(int(v) for v in pos)
        path = []
        for _ in range(max(int(horizon), 0)):
            best, nxt = -1.0, None
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    r, c = cur[0] + dr, cur[1] + dc
                    if (dr or dc) and 0 <= r < rows and 0 <= c < cols and area[r, c] \
                            and R[r, c] > best:
                        best, nxt = R[r, c], (r, c)
            if nxt is None:
                break
            path.append(nxt)
            R[nxt] = 0.0
            cur = nxt
        return Plan(np.array(path, int).reshape(-1, 2))
