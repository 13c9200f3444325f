"""Exploration benchmarks (issue targets): hotspot plan time on 120 x 90 (<= 10 ms) against the
naive greedy planner; one EBRM query decision over 2 kappa = 16 candidates (<= 0.5 s); the
beta-concentration update against logistic-regression training (>= 100x); and the wall time of
1500 missions of one table cell on 2 cores (<= 15 min), extrapolated from a measured batch; a
KNN extrapolation call against the same call from scratch; and a fleet mission against one
robot's."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from scipy import ndimage

from bench_foundation import report, timeit
from reefscout.explore.mission import Mission, MissionConfig
from reefscout.explore.planner import GreedyPlanner, HotspotPlanner
from reefscout.explore.query import QueryContext
from reefscout.explore.reward import BetaConcentration, LogisticReward
from reefscout.world.reef import generate_world

OUT = Path("bench-results/explore")
SEED = 1


def _planners(world, rng) -> list[dict]:
    visited = np.zeros(world.grid.shape, bool)
    visited[10:80, 10:110:13] = True
    area = ndimage.maximum_filter(visited.astype(np.uint8), size=15) > 0
    R = np.where(visited, 0, world.fractions @ rng.beta(1, 3, world.n_classes))
    pos = tuple(np.argwhere(visited)[0])
    hot, greedy = HotspotPlanner(), GreedyPlanner()
    hot.plan(R, area, pos, 1200)
    th = timeit(lambda: hot.plan(R, area, pos, 1200), 30)
    tg = timeit(lambda: greedy.plan(R, area, pos, 1200), 30)
    return [dict(name="hotspot plan, 120 x 90 cells, horizon 1200 cells", value=th * 1e3,
                 unit="ms", baseline=f"naive greedy {tg * 1e3:.1f} ms",
                 ratio=f"{th / tg:.2f}x greedy; {th / 0.010:.2f}x target 10 ms")]


def _smooth_classes(shape, k, rng) -> np.ndarray:
    f = ndimage.gaussian_filter(rng.normal(size=(*shape, k)), (6, 6, 0)) * 12
    e = np.exp(f - f.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


def _ebrm_decision(world, rng) -> list[dict]:
    """A mission on an 8-class map run into stage 2, then one decision over 16 candidates,
    with the thesis' reward model and with the hierarchical one (issue #28: <= 0.1 s)."""
    Z = _smooth_classes(world.grid.shape, 8, rng)
    rows = []
    for reward in ("beta", "hier"):
        rows += _ebrm_decision_with(world, Z, reward)
    return rows


def _ebrm_decision_with(world, Z, reward) -> list[dict]:
    cfg = MissionConfig(bandwidth_bps=825.0, reward=reward)  # few queries: many candidates
    m = Mission(world, cfg, np.random.default_rng(SEED), semantic_map=Z)
    while m.t < 800 and m.step():
        pass
    ctx = QueryContext(m.t, m._obs_z(), np.array(m.available), m.model,
                       m._valuation(m.t), m.n_sent)
    n_cand = len(m.selector.candidates(ctx, np.random.default_rng(0)))

    def decide():
        ctx.valuation = m._valuation(m.t)  # fresh caches: the full cost of a decision
        m.selector.select(ctx, np.random.default_rng(0))

    dt = timeit(decide, 5)
    return [dict(name=f"EBRM query decision, {n_cand} candidates (2 kappa, kappa = 8), "
                      f"120 x 90, reward model {reward}", value=dt, unit="s",
                 baseline="target 0.1 s (issue #28)", ratio=f"{dt / 0.1:.2f}x target")]


def _scratch_knn(Z, observed, nu=3):
    """The baseline: Eq. (6.4.10) from scratch through a KD-tree over all observed cells (the
    previous implementation; its ties follow the tree)."""
    from scipy.spatial import cKDTree

    out = Z * observed[..., None]
    pts, query = np.argwhere(observed), np.argwhere(~observed)
    d, idx = cKDTree(pts).query(query, k=nu)
    w = 1.0 / d**2
    out[query[:, 0], query[:, 1]] = (w[..., None] * Z[pts[idx, 0], pts[idx, 1]]).sum(1) / \
        w.sum(1, keepdims=True)
    return out


def _extrapolation(world, rng) -> list[dict]:
    """KNN extrapolation on 120 x 90 cells, 8 classes, after a 1500-cell lawnmower: a call
    with 5 new cells (what a robot sees between two decisions at 13.2 kbit/s is ~30) against
    the same call from scratch."""
    from reefscout.explore.extrapolate import KNNExtrapolator

    Z = _smooth_classes(world.grid.shape, 8, rng)
    R, C = world.grid.shape
    order = [(r, c if (r // 6) % 2 == 0 else C - 1 - c) for r in range(0, R, 6)
             for c in range(C)]
    base = np.zeros((R, C), bool)
    base[tuple(np.array(order[:1500]).T)] = True
    KNNExtrapolator(3)(Z, base)  # compiled
    knn = KNNExtrapolator(3)
    t0 = time.perf_counter()
    knn(Z, base)  # all 1500 cells are new: through the KD-tree
    first = time.perf_counter() - t0
    steps = iter(range(1500, len(order) - 5, 5))

    def grow():
        i = next(steps)
        obs = base.copy()
        obs[tuple(np.array(order[1500:i + 5]).T)] = True
        knn(Z, obs)

    grow()  # compiled (the all-pairs merge)
    t_inc = timeit(grow, 30)
    t_scr = timeit(lambda: _scratch_knn(Z, base), 30)
    return [dict(name="KNN extrapolation, 120 x 90, 1500 cells seen, 5 new", value=t_inc * 1e3,
                 unit="ms", baseline=f"from scratch (KD-tree) {t_scr * 1e3:.1f} ms; first "
                 f"call here {first * 1e3:.0f} ms", ratio=f"{t_scr / t_inc:.1f}x faster")]


def _reward_models(rng) -> list[dict]:
    zs = rng.dirichlet(np.ones(5) * 0.3, 50)
    ys = (rng.random(50) < 0.3).astype(float)
    beta = BetaConcentration(5)
    tb = timeit(lambda: beta.update(zs[-1], ys[-1]), 200)  # in place, as on the robot

    def train():
        m = LogisticReward(5)
        m.Phi, m.y = list(zs[:-1]), list(ys[:-1])
        m.update(zs[-1], ys[-1])

    tl = timeit(train, 50)
    return [dict(name="reward-model update with 50 labels: beta-concentration", value=tb * 1e6,
                 unit="us", baseline=f"logistic (Laplace) training {tl * 1e6:.0f} us",
                 ratio=f"{tl / tb:.0f}x faster (target >= 100x)")]


def _table_cell() -> list[dict]:
    """The cheapest kind of cell (Most Recent) and the dearest (EBRM on the fastest link it
    is run on, 13.2 kbit/s: a query decision every 30 s).  The estimate for 1500 missions is
    the mean time per mission inside the workers (both running at once), times 1500 / 2
    cores: a short run's wall time is mostly process start-up and world generation (once per
    chunk of 25 missions in a table run), which 1500 missions amortise.  Measured end to end,
    the 13.2 kbit/s EBRM cell with 1500 missions took ~11 min of the 17 min that it and its
    two baseline cells took together (0.90 s per mission)."""
    import csv
    import tempfile

    from reefscout.experiments.explore import TableCell, run_tables

    rows = []
    for cell, n in ((TableCell("tektite", "oracle", "search", "recent", 3_300.0), 40),
                    (TableCell("tektite", "knn", "search", "ebrm", 13_200.0), 40)):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            folder = run_tables(Path(tmp) / "t", cells=[cell], missions=n, seed=SEED,
                                chunk=n // 2)
            wall = time.perf_counter() - t0
            with (folder / "results.csv").open() as fh:
                per_mission = float(next(csv.DictReader(fh))["s_per_mission"])
        full = per_mission * 1500 / 2
        rows.append(dict(name=f"1500 missions of one table cell (tektite, {cell.predictor}, "
                              f"search, {cell.selector}, {cell.bandwidth_bps / 1000:g} kbit/s),"
                              f" 2 cores: {per_mission:.3f} s per mission over {n} "
                              f"({wall:.0f} s wall)", value=full, unit="s",
                         baseline="target 900 s", ratio=f"{full / 900:.2f}x target"))
    return rows


def _fleet(world) -> list[dict]:
    """A fleet mission's cost against one robot's (EBRM, 3.3 kbit/s, the same start cells):
    with shared labels each query decision values every robot's plans, so a fleet of n costs
    more than n robots flying alone (measured: 1.1x with two, 1.4x with four); independent
    robots cost less (0.6x, 0.4x), each deciding queries on 1/n of the channel."""
    from reefscout.experiments.explore import _mission_rng
    from reefscout.fleet import FleetConfig, run_fleet

    cfg = MissionConfig(selector="ebrm", bandwidth_bps=3_300.0)

    def per_mission(n: int, sharing: str, k: int = 6) -> float:
        t0 = time.perf_counter()
        for i in range(k):
            run_fleet(world, cfg, FleetConfig(n, sharing), _mission_rng(SEED, i))
        return (time.perf_counter() - t0) / k

    per_mission(1, "all", 1)  # compile and warm the kernels
    one = per_mission(1, "all")
    rows = []
    for n in (2, 4):
        for sharing in ("none", "all"):
            t = per_mission(n, sharing)
            rows.append(dict(name=f"fleet mission, {n} robots, sharing {sharing}, EBRM 3.3 "
                                  "kbit/s (tektite, 6 missions)", value=t, unit="s",
                             baseline=f"one robot {one:.3f} s",
                             ratio=f"{t / (n * one):.2f}x {n} robots alone"))
    return rows


def _large_map(R: int, C: int, rng) -> tuple[dict, float]:
    """One map size of :func:`_large_maps`: ``({knn, plan, dec}: seconds, map MB)``."""
    from reefscout.explore.components import make_reward_model, make_selector
    from reefscout.explore.extrapolate import KNNExtrapolator
    from reefscout.explore.mission import dilate
    from reefscout.explore.valuation import PlanValuation

    cfg = MissionConfig()
    Z = _smooth_classes((R, C), 8, rng)
    width = min(C, 250)
    order = [(r, c if (r // 6) % 2 == 0 else width - 1 - c)
             for r in range(0, R, 6) for c in range(width)]
    seen = np.zeros((R, C), bool)
    seen[tuple(np.array(order[:1500]).T)] = True
    obs = seen.copy()

    def timed(knn, repeat: int = 10, q: float = 50) -> float:
        """Seconds per update of ``knn`` by 5 new cells along the lawnmower: the ``q``-th
        percentile of ``repeat`` consecutive updates (fewer where the lawnmower ends)."""
        obs[:] = seen
        knn(Z, obs)
        times = []
        for i in range(1500, len(order) - 5, 5)[:repeat + 1]:  # the first compiles
            obs[tuple(np.array(order[i:i + 5]).T)] = True
            t0 = time.perf_counter()
            knn(Z, obs)
            times.append(time.perf_counter() - t0)
        return float(np.percentile(times[1:], q))

    t_copy = timed(KNNExtrapolator(3))  # a new array per call
    t_knn = timed(KNNExtrapolator(3, reuse_output=True))  # what a mission uses
    # 60 updates take the lawnmower to its row's end, where each new cell is the nearest
    # seen cell of the whole unseen map beside it (up to 80 % of the rows change)
    t_p90 = timed(KNNExtrapolator(3, reuse_output=True), 60, 90)
    Zt = KNNExtrapolator(3)(Z, seen)
    area = dilate(seen, round(cfg.lengthscale_m / 0.5))
    model = make_reward_model(cfg, 8)
    idx = np.flatnonzero(seen.ravel())
    for j in idx[:: max(len(idx) // 6, 1)][:6]:  # six answered queries
        model.update(Z.reshape(-1, 8)[j], float(j % 3 == 0))
    Rmap = np.where(seen, 0.0, model.predict(Zt))
    pos = tuple(np.argwhere(seen)[-1])
    hot = HotspotPlanner()
    hot.plan(Rmap, area, pos, 1200)
    t_plan = timeit(lambda: hot.plan(Rmap, area, pos, 1200), 10)
    sel = make_selector(cfg)
    z_obs = Z[seen]
    avail = np.ones(len(z_obs), bool)

    def decide():
        val = PlanValuation(hot, Zt, seen, pos, 1200.0, area=area)
        sel.select(QueryContext(800.0, z_obs, avail, model, val, 6), np.random.default_rng(0))

    decide()
    t_dec = timeit(decide, 3)
    mb = sum(a.nbytes for a in (Z, Zt, Rmap, seen, area)) / 2**20
    return {"knn": t_knn, "knn_p90": t_p90, "knn_new": t_copy, "plan": t_plan,
            "dec": t_dec}, mb


def _large_maps(rng, sizes=((90, 120), (250, 250), (500, 500), (1000, 1000))) -> list[dict]:
    """Real sites are large (issue #25): the parts of one decision on maps from 120 x 90 to
    1000 x 1000 cells (500 m at 0.5 m), 8 classes, KNN extrapolation.  What a mission has seen
    is what it can fly: a 1500-cell lawnmower (rows 6 cells apart) in one corner, whatever the
    map's size; the area of operations is that grown by r = 3.5 m (Sec. 6.4.4).  Timed: a
    KNN extrapolation update with 5 new cells (median of 10, and the 90th percentile of 60
    consecutive updates, which reach the lawnmower row's end), a hotspot plan over the area
    (horizon 1200 cells), and one EBRM query decision (16 samples, the default) with a fresh
    valuation (:class:`PlanValuation`); memory is the map arrays a mission holds (Z, Zt, R,
    masks)."""
    rows, first = [], None
    what = {"knn": ("KNN extrapolation update, 5 new cells", 0.010, "ms"),
            "knn_p90": ("  the same, 90th percentile of 60 updates (a row's end)", 0.010, "ms"),
            "knn_new": ("  the same, a new array each call (reuse_output=False)", 0.010, "ms"),
            "plan": ("hotspot plan, horizon 1200 cells", 0.050, "ms"),
            "dec": ("EBRM query decision (16 samples, fresh valuation)", 1.0, "s")}
    for R, C in sizes:
        t, mb = _large_map(R, C, rng)
        first = first or t
        for k, (name, target, unit) in what.items():
            sc = 1e3 if unit == "ms" else 1.0
            rows.append(dict(name=f"{name}, {C} x {R} cells (1500 seen; map arrays {mb:.0f} "
                                  "MB)", value=t[k] * sc, unit=unit,
                             baseline=f"{sizes[0][1]} x {sizes[0][0]}: {first[k] * sc:.3g} "
                                      f"{unit}",
                             ratio=f"{t[k] / first[k]:.1f}x the small map; "
                                   f"{t[k] / target:.2f}x target {target * sc:g} {unit}"))
    return rows


def main() -> int:
    console = Console()
    rng = np.random.default_rng(SEED)
    world = generate_world("tektite", 2023)
    rows = _planners(world, rng) + _extrapolation(world, rng) + _ebrm_decision(world, rng)
    rows += _reward_models(rng)
    rows += _large_maps(rng)
    rows += _fleet(world)
    rows += _table_cell()
    report(rows, "reefscout exploration benchmarks", OUT, {"world": "tektite 2023"}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
