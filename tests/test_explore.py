"""Exploration: reward models, extrapolation, planners, link timing, query values, missions."""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import integrate, stats

from reefscout.errors import ShapeError
from reefscout.explore import (
    AcousticLink,
    BetaConcentration,
    GreedyPlanner,
    HotspotPlanner,
    KNNExtrapolator,
    LogisticReward,
    boustrophedon_cells,
)
from reefscout.explore.mission import (
    MissionConfig,
    dilate,
    mission_targets,
    survey_baseline,
)
from reefscout.explore.planner import chain, connect, path_length, reachable, two_opt
from reefscout.explore.query import EBRMSelector, QueryContext
from reefscout.explore.simulate import make_mission, run_mission
from reefscout.explore.valuation import PlanValuation, SampleValuation, top_samples
from reefscout.world.reef import generate_world


def test_beta_update_is_the_exact_posterior_for_one_hot_features():
    """With one-hot z the likelihood is rho_k^y (1 - rho_k)^(1-y): check the analytic update
    against numerical Bayes on the concentration of that class."""
    m = BetaConcentration(3, alpha0=2.0, beta0=3.0)
    labels = [(0, 1), (0, 0), (0, 1), (2, 0)]
    for k, y in labels:
        m.update(np.eye(3)[k], y)
    ys = [y for k, y in labels if k == 0]

    def post(r):
        return stats.beta(2, 3).pdf(r) * np.prod([r if y else 1 - r for y in ys])

    z = integrate.quad(post, 0, 1)[0]
    mean = integrate.quad(lambda r: r * post(r), 0, 1)[0] / z
    var = integrate.quad(lambda r: r**2 * post(r), 0, 1)[0] / z - mean**2
    a, b = m.alpha[0], m.beta[0]
    assert a / (a + b) == pytest.approx(mean, abs=1e-10)
    assert a * b / ((a + b) ** 2 * (a + b + 1)) == pytest.approx(var, abs=1e-10)
    assert m.alpha[1] == 2 and m.beta[1] == 3  # untouched class keeps its prior
    assert m.predict(np.array([0.5, 0.5, 0.0])) == pytest.approx(0.5 * (m.mean[0] + m.mean[1]))


def test_reward_models_reject_bad_input():
    m = BetaConcentration(2)
    with pytest.raises(Exception, match="shape"):
        m.update(np.ones(3), 1)
    with pytest.raises(Exception, match="label"):
        m.update(np.ones(2) / 2, 2)


def test_logistic_model_learns_and_its_laplace_fit_is_the_map():
    rng = np.random.default_rng(0)
    m = LogisticReward(3, prior_sd=2.0)
    w_true = np.array([2.0, -2.0, 0.0])
    for _ in range(200):
        z = rng.dirichlet(np.ones(3))
        m.update(z, float(rng.random() < 1 / (1 + np.exp(-w_true @ z))))
    X, y = np.array(m.Phi), np.array(m.y)
    p = 1 / (1 + np.exp(-X @ m.w))
    grad = X.T @ (p - y) + m.w / 4.0
    assert np.abs(grad).max() < 1e-6  # the MAP's gradient vanishes
    assert m.predict(np.array([1.0, 0, 0])) > 0.5 > m.predict(np.array([0, 1.0, 0]))


def test_knn_extrapolation_is_inverse_square_weighted_mean():
    Z = np.zeros((5, 5, 2))
    obs = np.zeros((5, 5), bool)
    for (r, c), z in {(0, 0): (1, 0), (0, 4): (0, 1), (4, 0): (1, 0), (4, 4): (0, 1)}.items():
        Z[r, c] = z
        obs[r, c] = True
    out = KNNExtrapolator(3)(Z, obs)
    assert np.allclose(out[obs], Z[obs])
    # cell (0, 1): neighbours (0,0) d=1, (0,4) d=3, (4,0) d=sqrt(17)
    w = np.array([1, 1 / 9, 1 / 17])
    expect = (w[0] * np.array([1, 0]) + w[1] * np.array([0, 1]) + w[2] * np.array([1, 0])) / w.sum()
    assert np.allclose(out[0, 1], expect)
    assert np.allclose(out.sum(-1), 1)


def _knn_reference(Z, obs, nu):
    """Eq. (6.4.10) by brute force: each unobserved cell sorts every observed cell by
    (squared distance, row-major index) and averages the first ``nu``, weights 1 / d^2."""
    out = Z * obs[..., None]
    pts = np.argwhere(obs)
    flat = np.ravel_multi_index(pts.T, obs.shape)
    for q in np.argwhere(~obs) if len(pts) else []:  # nothing seen: zeros
        d2 = ((pts - q) ** 2).sum(1)
        near = np.lexsort((flat, d2))[:nu]
        w = 1.0 / d2[near]
        out[tuple(q)] = (w[:, None] * Z[pts[near, 0], pts[near, 1]]).sum(0) / w.sum()
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12), st.integers(1, 12), st.integers(1, 4),
       st.sampled_from([1, 2, 1000]), st.sampled_from([0, 1, 8]), st.booleans())
def test_knn_kept_neighbours_match_a_search_from_scratch(seed, rows, cols, nu, tree_min,
                                                         extra, reuse):
    """The neighbours carried from call to call (growing masks, a shrunk one, new values at
    the same cells or at some of them), merged one by one or through the KD-tree with few
    extra neighbours (so that ties cut off by it must be completed), and with
    ``reuse_output`` the result updated in place row by row, give exactly the brute-force
    extrapolation, and the same bits as a fresh extrapolator."""
    rng = np.random.default_rng(seed)
    knn = KNNExtrapolator(nu, reuse_output=reuse)
    knn._TREE_MIN, knn._TREE_EXTRA = tree_min, extra
    obs = np.zeros((rows, cols), bool)
    assert not knn(rng.random((rows, cols, 2)), obs).any()  # nothing seen: zeros
    for step in range(6):
        if step == 4:  # a mask that is not a superset starts again
            obs &= rng.random(obs.shape) < 0.5
        else:
            obs |= rng.random(obs.shape) < rng.uniform(0, 0.3)
        Z = rng.dirichlet(np.ones(3), (rows, cols))
        for i in range(3):  # same mask, other values (a learned map changes), or a few
            if i == 1:
                Z = rng.dirichlet(np.ones(3), (rows, cols))
            elif i == 2:
                Z = Z.copy()
                Z[rng.random((rows, cols)) < 0.2] = rng.dirichlet(np.ones(3))
            got = knn(Z, obs)
            np.testing.assert_allclose(got, _knn_reference(Z, obs, nu), rtol=1e-12,
                                       atol=1e-15)
            np.testing.assert_array_equal(got, KNNExtrapolator(nu)(Z, obs))


def test_knn_ties_go_to_the_first_cell_in_row_major_order():
    Z = np.zeros((3, 3, 2))
    obs = np.zeros((3, 3), bool)
    obs[0, 1] = obs[1, 0] = obs[1, 2] = obs[2, 1] = True  # all at distance 1 from (1, 1)
    Z[0, 1] = Z[1, 0] = (1, 0)
    Z[1, 2] = Z[2, 1] = (0, 1)
    for order in ([(2, 1), (1, 2), (1, 0), (0, 1)], [(0, 1), (1, 0), (1, 2), (2, 1)]):
        knn = KNNExtrapolator(2)
        seen = np.zeros_like(obs)
        for cell in order:  # the same cells seen in another order: the same neighbours
            seen[cell] = True
            out = knn(Z, seen)
        np.testing.assert_array_equal(out[1, 1], (1, 0))  # (0, 1) and (1, 0) come first
    with pytest.raises(ShapeError, match="observed mask"):
        KNNExtrapolator()(np.zeros((3, 3, 2)), np.zeros((3, 4), bool))


@st.composite
def _maps(draw):
    rows, cols = draw(st.integers(4, 20)), draw(st.integers(4, 20))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    R = rng.random((rows, cols)) ** 3
    area = rng.random((rows, cols)) < draw(st.floats(0.3, 1.0))
    pos = tuple(int(v) for v in rng.integers((rows, cols)))
    area[pos] = True
    return R, area, pos, draw(st.floats(1, 60))


@settings(max_examples=60, deadline=None)
@given(_maps())
def test_hotspot_plan_stays_in_the_area_and_covers_its_hotspots(case):
    R, area, pos, horizon = case
    from scipy import ndimage

    # the area must be connected for every cell to be reachable: keep pos's component
    lab, _ = ndimage.label(area, structure=np.ones((3, 3)))
    area = lab == lab[pos]
    plan = HotspotPlanner().plan(R, area, pos, horizon)
    if len(plan):
        assert area[plan.cells[:, 0], plan.cells[:, 1]].all()
        steps = np.abs(np.diff(np.vstack([np.array(pos)[None], plan.cells]), axis=0)).max(1)
        assert np.all(steps == 1)  # 8-connected moves
        on_path = {tuple(c) for c in plan.cells} | {pos}  # the current cell is covered
        for i, hot in enumerate(plan.hotspots):
            assert {tuple(c) for c in hot} <= on_path
            assert np.all(R[hot[:, 0], hot[:, 1]] >= plan.threshold)
            # the cells labelled as covering hotspot i include all of it (bar the current cell)
            mine = {tuple(c) for c in plan.cells[plan.segments == i]} | {pos}
            assert {tuple(c) for c in hot} <= mine
        seg = plan.segments[plan.segments >= 0]
        assert len(plan.segments) == len(plan.cells) and np.all(np.diff(seg) >= 0)
        # the threshold admits at least `horizon` cells unless the area has fewer (6.4.16)
        n_ok = (area & (R >= plan.threshold) & (R > 0)).sum()
        assert n_ok >= min(np.ceil(horizon), (area & (R > 0)).sum())
    g = GreedyPlanner().plan(R, area, pos, horizon)
    if len(g):
        assert area[g.cells[:, 0], g.cells[:, 1]].all()


def _reference_coverage(hotspots, pos, area):
    """Sec. 6.4.4's stage-2 path written plainly: for each hotspot in order, rows of its
    cells in order with every other row reversed, entered at the nearer end, reached by
    :func:`connect` and walked with :func:`chain`."""
    cur, cells, segs = np.asarray(pos), [], []
    for i, hot in enumerate(hotspots):
        rows = []
        for k, r in enumerate(np.unique(hot[:, 0])):
            row = hot[hot[:, 0] == r]
            row = row[np.argsort(row[:, 1])]
            rows.append(row if k % 2 == 0 else row[::-1])
        cover = np.vstack(rows)
        if np.abs(cover[-1] - cur).max() < np.abs(cover[0] - cur).max():
            cover = cover[::-1]
        transit = connect(cur, cover[0], area)
        body = chain(cover, area, start=cover[0])
        cells += [transit, body]
        segs += [-np.ones(len(transit), int), np.full(len(body), i)]
        if len(transit):
            segs[-2][-1] = i
        cur = cover[-1]
    return np.vstack(cells), np.concatenate(segs)


@settings(max_examples=60, deadline=None)
@given(_maps())
def test_hotspot_path_is_the_plain_boustrophedon_coverage(case):
    """The compiled path builder against the plain construction, on the planner's own
    meta-trajectory.  Over an area in pieces, a hotspot the robot cannot reach is a clear
    error."""
    from scipy import ndimage

    from reefscout.errors import ValueRangeError

    R, area, pos, horizon = case
    lab, n = ndimage.label(area, structure=np.ones((3, 3)))
    mine = lab == lab[pos]
    plan = HotspotPlanner().plan(R, mine, pos, horizon)
    if plan.hotspots:
        cells, segs = _reference_coverage(plan.hotspots, pos, mine)
        assert np.array_equal(plan.cells, cells) and np.array_equal(plan.segments, segs)
    if n > 1:
        try:
            whole = HotspotPlanner().plan(R, area, pos, horizon)
        except ValueRangeError as e:
            assert "cannot be reached" in str(e)
        else:
            assert all(mine[h[:, 0], h[:, 1]].all() for h in whole.hotspots)


def test_hotspot_replan_finishes_the_hotspot_being_covered_only_while_it_stays_hot():
    """The robot has swept row 1 of a long hotspot A (rows 1-4) and stands at its east end
    when a label makes a small nearby hotspot B much richer.  A fresh plan goes to B first and
    comes back for A; with ``keep`` (the rest of A's coverage) A is finished first, once."""
    planner = HotspotPlanner()
    area = np.ones((10, 30), bool)
    R = np.zeros((10, 30))
    R[2:5, 1:26] = 1.0  # what is left of A
    pos = (1, 25)
    keep = planner.plan(R, area, pos, 200).cells  # A's remaining coverage, in order
    R[6:8, 24:27] = 5.0  # B
    fresh = planner.plan(R, area, pos, 200)
    b_cells = {tuple(c) for c in np.argwhere(R == 5.0)}
    assert {tuple(c) for c in fresh.hotspots[0]} == b_cells  # off to B first
    kept = planner.plan(R, area, pos, 200, keep=keep)
    assert np.array_equal(kept.cells[:len(keep)], keep) and np.all(kept.segments[:len(keep)]
                                                                    == 0)
    assert {tuple(c) for c in kept.hotspots[1]} == b_cells
    assert not {tuple(c) for c in keep} & {tuple(c) for h in kept.hotspots[1:] for c in h}
    # A no longer above the new threshold (B alone fills a 5-cell horizon): the fresh plan
    assert np.array_equal(planner.plan(R, area, pos, 5, keep=keep).cells,
                          planner.plan(R, area, pos, 5).cells)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**31))
def test_two_opt_never_lengthens_a_tour(n, seed):
    rng = np.random.default_rng(seed)
    cen = rng.random((n, 2)) * 50
    start = rng.random(2) * 50
    order = rng.permutation(n)
    out = two_opt(order, cen, start)
    assert sorted(out) == list(range(n))

    def length(o):
        return path_length(cen[o], start)

    assert length(out) <= length(order) + 1e-9


def test_boustrophedon_is_contiguous_and_spans_the_rectangle():
    p = boustrophedon_cells((2, 12), (3, 20), 4)
    assert np.all(np.abs(np.diff(p, axis=0)).max(1) == 1)
    assert p[:, 0].min() == 2 and p[:, 0].max() == 12 and p[:, 1].min() == 3
    assert p[:, 1].max() == 20
    assert len(np.unique(p[:, 0][np.abs(np.diff(p[:, 1], prepend=p[0, 1])) > 0])) == 4


def test_link_timing_is_exact_and_loses_nothing():
    link = AcousticLink(3300.0)
    assert link.transfer_s == pytest.approx(400_000 / 3300)
    done = link.send("q1", 10.0)
    assert done == pytest.approx(10.0 + 400_000 / 3300)
    assert link.poll(done - 1e-6) == [] and not link.idle(done - 1e-6)
    with pytest.raises(RuntimeError, match="busy"):
        link.send("q2", done - 1)
    link.send("q2", done + 5)  # q1 finished but not polled yet: it must not be lost
    got = link.poll(done + 5 + link.transfer_s)
    assert [p for p, _ in got] == ["q1", "q2"]


@pytest.fixture(scope="module")
def small_world():
    return generate_world("small", 4)


def _area(world, visited):
    """The area of operations of a mission with the default length scale on ``visited``."""
    return dilate(visited, max(1, round(MissionConfig().lengthscale_m / world.grid.cell_m)))


def test_evoi_is_zero_when_no_label_can_change_the_plan(small_world):
    """With one class everywhere the reward map is a constant multiple of one field, so every
    counterfactual plan is the current plan."""
    visited = np.zeros(small_world.grid.shape, bool)
    visited[:5, :5] = True
    Zt = KNNExtrapolator(3)(np.ones((*visited.shape, 1)) * visited[..., None], visited)
    val = PlanValuation(HotspotPlanner(), Zt, visited, (2, 2), 40, area=_area(small_world, visited))
    model = BetaConcentration(1)
    ctx = QueryContext(0.0, np.ones((3, 1)), np.ones(3, bool), model, val)
    assert EBRMSelector().evoi(ctx, np.ones(1)) == 0.0


def _walked(cells, start, horizon) -> int:
    """Brute force for :func:`reachable`: step along the path until the horizon is passed."""
    walked, length, prev = 0, 0.0, np.asarray(start)
    for c in cells:
        length += float(np.hypot(*(c - prev)))
        prev = c
        if length > horizon + 1e-9:
            break
        walked += 1
    return walked


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0, 60))
def test_reachable_is_the_longest_prefix_within_the_horizon(seed, horizon):
    """Against a walk that adds one step at a time: the prefix fits, one more cell does not."""
    rng = np.random.default_rng(seed)
    steps = rng.integers(-1, 2, (int(rng.integers(0, 40)), 2))
    start = np.array([5, 5])
    cells = start + np.cumsum(steps, axis=0) if len(steps) else np.zeros((0, 2), int)
    n = reachable(cells, start, horizon)
    assert n == _walked(cells, start, horizon)
    assert path_length(cells[:n], start) <= horizon + 1e-9
    if n < len(cells):
        assert path_length(cells[:n + 1], start) > horizon


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_connect_takes_a_shortest_path_inside_the_area(seed):
    """Against scipy's unweighted shortest paths on the 8-connected grid graph of the area:
    the path stays inside, moves one cell at a time, and has the shortest step count; an
    unreachable cell is a clear error."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    from reefscout.errors import ValueRangeError

    rng = np.random.default_rng(seed)
    R, C = (int(v) for v in rng.integers(3, 12, 2))
    area = rng.random((R, C)) < 0.7
    cells = np.argwhere(area)
    assume(len(cells) >= 2)
    a, b = cells[rng.choice(len(cells), 2, replace=False)]
    ids = -np.ones((R, C), int)
    ids[area] = np.arange(len(cells))
    src, dst = [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                for r, c in cells:
                    if 0 <= r + dr < R and 0 <= c + dc < C and area[r + dr, c + dc]:
                        src.append(ids[r, c])
                        dst.append(ids[r + dr, c + dc])
    graph = coo_matrix((np.ones(len(src)), (src, dst)), shape=(len(cells),) * 2)
    d = shortest_path(graph, unweighted=True, indices=[ids[tuple(a)]])[0, ids[tuple(b)]]
    if not np.isfinite(d):
        with pytest.raises(ValueRangeError, match="cannot be reached"):
            connect(a, b, area)
        return
    path = connect(a, b, area)
    assert np.array_equal(path[-1], b) and area[path[:, 0], path[:, 1]].all()
    assert np.abs(np.diff(np.vstack([a[None], path]), axis=0)).max() == 1
    assert len(path) == d


@settings(max_examples=40, deadline=None)
@given(_maps(), st.integers(0, 2**31))
def test_hotspot_plans_do_not_depend_on_rewards_outside_the_area(case, seed):
    """The planner works on the area's bounding box: rewards elsewhere (noise, or the zeros
    a query decision's valuation gives them) change nothing, nor does more map beyond it.
    (Not at an offset: line drawing rounds half-cells to even, so paths are not translation
    invariant.)"""
    R, area, pos, horizon = case
    from scipy import ndimage

    lab, _ = ndimage.label(area, structure=np.ones((3, 3)))
    area = lab == lab[pos]
    rng = np.random.default_rng(seed)
    a = HotspotPlanner().plan(R, area, pos, horizon)
    noisy = np.where(area, R, rng.random(R.shape))
    b = HotspotPlanner().plan(noisy, area, pos, horizon)
    big_R = rng.random((R.shape[0] + 7, R.shape[1] + 9))
    big_area = np.zeros(big_R.shape, bool)
    big_R[: R.shape[0], : R.shape[1]] = R
    big_area[: R.shape[0], : R.shape[1]] = area
    c = HotspotPlanner().plan(big_R, big_area, pos, horizon)
    for p in (b, c):
        assert np.array_equal(p.cells, a.cells) and p.threshold == a.threshold
        assert np.array_equal(p.segments, a.segments)
        assert [h.tolist() for h in p.hotspots] == [h.tolist() for h in a.hotspots]


def test_a_valuation_reads_rewards_only_where_its_plans_go(small_world):
    """PlanValuation predicts rewards only on the rows the area spans: its plans and values
    are the floats a whole-map reward (Eq. 6.4.11) gives."""
    k = small_world.n_classes
    visited = np.zeros(small_world.grid.shape, bool)
    visited[2:4, 3:15] = True
    Zt = KNNExtrapolator(3)(small_world.fractions * visited[..., None], visited)
    area = _area(small_world, visited)
    assert area.any(1).sum() < area.shape[0]  # rows outside the area exist
    model, other = BetaConcentration(k), BetaConcentration(k)
    other.update(small_world.fractions[3, 8], 1.0)
    pos, horizon = (3, 14), 30
    val = PlanValuation(HotspotPlanner(), Zt, visited, pos, horizon, area=area)
    whole = {id(m): np.where(visited, 0.0, m.predict(Zt)) for m in (model, other)}
    for m in (model, other):
        assert np.array_equal(val._reward(m)[area], whole[id(m)][area])
        plan = val._plan(m)
        assert len(plan) and np.array_equal(
            plan.cells, HotspotPlanner().plan(whole[id(m)], area, pos, horizon).cells)
        reached = plan.cells[:reachable(plan.cells, pos, horizon)]
        idx = np.unique(np.ravel_multi_index(reached.T, area.shape))  # distinct, sorted
        for e in (model, other):
            assert val.plan_value(m, e) == float(whole[id(e)].ravel()[idx].sum())


def test_plan_value_counts_only_what_the_robot_reaches(small_world):
    """A plan that runs past the horizon (its last hotspot covered whole) is valued on its
    feasible prefix: the brute-force sum of the reward over the distinct cells reached."""
    k = small_world.n_classes
    visited = np.zeros(small_world.grid.shape, bool)
    visited[::2, ::2] = True
    Zt = KNNExtrapolator(3)(small_world.fractions * visited[..., None], visited)
    model = BetaConcentration(k)
    planner = HotspotPlanner()
    area = _area(small_world, visited)
    full = PlanValuation(planner, Zt, visited, (1, 1), 1e6, area=area)._plan(model)
    horizon = path_length(full.cells, (1, 1)) / 3
    val = PlanValuation(planner, Zt, visited, (1, 1), horizon, area=area)
    plan = val._plan(model)
    assert path_length(plan.cells, (1, 1)) > horizon  # the case this test is about
    R = np.where(visited, 0.0, Zt @ model.mean)
    reached = {tuple(c) for c in plan.cells[:_walked(plan.cells, (1, 1), horizon)]}
    want = sum(R[c] for c in reached)
    assert val.plan_value(model, model) == pytest.approx(want)
    assert want < sum(R[c] for c in {tuple(c) for c in plan.cells})


def test_evoi_is_positive_when_a_label_changes_the_plan(small_world):
    k = small_world.n_classes
    visited = np.zeros(small_world.grid.shape, bool)
    visited[::2, ::2] = True
    Z = small_world.fractions * visited[..., None]
    Zt = KNNExtrapolator(3)(Z, visited)
    val = PlanValuation(HotspotPlanner(), Zt, visited, (1, 1), 30, area=_area(small_world, visited))
    model = BetaConcentration(k)
    ctx = QueryContext(0.0, np.eye(k), np.ones(k, bool), model, val)
    values = [EBRMSelector().evoi(ctx, np.eye(k)[j]) for j in range(k)]
    assert min(values) >= 0 and max(values) > 0
    # values() sums over the robots a label informs: two identical robots, twice the value
    sel, zs = EBRMSelector(), [np.eye(k)[j] for j in range(k)]
    ev1, av1 = sel.values(zs, [ctx], np.random.default_rng(0))
    ev2, av2 = sel.values(zs, [ctx, ctx], np.random.default_rng(0))
    assert ev1 == values and max(av1) > 0
    np.testing.assert_allclose(ev2, 2 * np.array(ev1), rtol=1e-12)
    np.testing.assert_allclose(av2, 2 * np.array(av1), rtol=1e-12)


@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.integers(0, 35), st.integers(1, 4))
@settings(max_examples=60, deadline=None)
def test_sample_valuation_matches_a_brute_force_greedy_selection(seed, m, left, k):
    """Sec. 6.5.2: a belief's sample plan is the ``left`` cells of highest expected reward;
    its value under another belief is Eq. (6.5.1) over them; ``best_values`` is the best such
    sum per concentration draw."""
    rng = np.random.default_rng(seed)
    Zt = rng.dirichlet(np.ones(k), (6, 7))
    cand = np.sort(rng.choice(42, m, replace=False))
    model = BetaConcentration(k, alpha=rng.uniform(0.5, 5, k), beta=rng.uniform(0.5, 5, k))
    other = BetaConcentration(k, alpha=rng.uniform(0.5, 5, k), beta=rng.uniform(0.5, 5, k))
    val = SampleValuation(Zt, cand, left)
    Zc = Zt.reshape(-1, k)[cand]
    n = min(left, m)
    chosen = sorted(range(m), key=lambda i: -Zc[i] @ model.mean)[:n]  # brute force
    assert val.plan_value(model, other) == pytest.approx(sum(Zc[i] @ other.mean for i in chosen))
    u = rng.uniform(0.01, 0.99, (5, k))
    rho = stats.beta(other.alpha, other.beta).ppf(u)  # the draws at those quantiles
    want = [sum(sorted(Zc @ r, reverse=True)[:n]) for r in rho]
    np.testing.assert_allclose(val.best_values(other, u), want, atol=1e-9)
    assert val.plan_value(model, model) >= val.plan_value(other, model) - 1e-12


def test_sample_evoi_is_the_closed_form_and_zero_when_every_cell_is_sampled():
    """Two classes, ``m`` candidate cells of each, budget ``m``.  Class 0 is believed at 0.6,
    class 1 at 0.5 (flat): the plan samples the class-0 cells.  A "yes" on class 1 makes it
    2/3 and the plan switches, worth m (2/3 - 0.6) under that belief; a "no" changes nothing.
    EVoI = 1/2 * m / 15.  With the budget for every cell, or none, no label changes the plan."""
    m = 4
    Zt = np.zeros((2, m, 2))
    Zt[0, :, 0] = Zt[1, :, 1] = 1.0
    model = BetaConcentration(2, alpha=np.array([3.0, 1.0]), beta=np.array([2.0, 1.0]))
    ctx = QueryContext(0.0, np.eye(2), np.ones(2, bool), model,
                       SampleValuation(Zt, np.arange(2 * m), m))
    assert EBRMSelector().evoi(ctx, np.eye(2)[1]) == pytest.approx(0.5 * m / 15)
    assert EBRMSelector().evoi(ctx, np.eye(2)[0]) == 0.0  # class 0 stays on top either way
    for left in (0, 2 * m, 3 * m):
        ctx.valuation = SampleValuation(Zt, np.arange(2 * m), left)
        assert EBRMSelector().evoi(ctx, np.eye(2)[1]) == 0.0


def test_sample_queries_are_valued_on_the_samples_their_label_can_still_change(small_world):
    """The candidates are the distinct cells the fixed path first reaches after the label
    arrives and before the mission ends, less those sampled; the budget left for them is what
    the current belief has not committed before then (checked by walking the path by hand)."""
    import math


    cfg = MissionConfig(mission="sample", duration_s=900, bandwidth_bps=6600, selector="ebrm",
                        sample_budget=40, value_at_arrival=True)
    m = make_mission(small_world, cfg, np.random.default_rng(3))
    wait = 400_000 / 6600
    cell_s = small_world.grid.cell_m / cfg.speed_mps
    checked = 0
    while m.step():
        if m.idx < m.t1_idx or not m.link.idle(m.t) or m.samples == [] or checked > 2:
            continue
        v = m._valuation(m.t)
        pos, t, first = m.pos, m.t, {}
        for c in m.stage1[m.idx:]:
            t += cell_s * math.hypot(c[0] - pos[0], c[1] - pos[1])
            pos = (int(c[0]), int(c[1]))
            if t > cfg.duration_s:
                break
            first.setdefault(pos, t)
        first = {c: w for c, w in first.items() if c not in m.samples}
        R = {c: m._extrapolated()[c] @ m.model.mean for c in first}
        order = sorted(first, key=lambda c: np.ravel_multi_index(c, m.visited.shape))
        left = cfg.sample_budget - len(m.samples)
        plan = [order[i] for i in top_samples(np.array([R[c] for c in order]), left)]
        committed = sum(first[c] <= m.t + wait for c in plan)
        after = [c for c in order if first[c] > m.t + wait]
        assert [tuple(np.unravel_index(i, m.visited.shape)) for i in v.cand] == after
        assert v.left == min(left - committed, len(after))
        assert 0 < committed and 0 < v.left < len(after)  # the case this test is about
        checked += 1
    assert checked == 3 and len(m.samples) == cfg.sample_budget


def test_same_seed_same_mission_and_log_is_consistent(small_world):
    cfg = MissionConfig(duration_s=400, bandwidth_bps=6600, selector="ebrm")
    a = run_mission(small_world, cfg, np.random.default_rng(9))
    b = run_mission(small_world, cfg, np.random.default_rng(9))
    assert np.array_equal(a.path, b.path) and a.found == b.found
    assert [q["cell"] for q in a.queries] == [q["cell"] for q in b.queries]
    for q in a.queries:  # link timing in the log
        assert q["arrival_s"] - q["sent_s"] == pytest.approx(400_000 / 6600)
    truth = mission_targets(small_world, cfg)  # the image rule: what the supervisor sees
    assert all(q["label"] == float(truth[q["cell"]]) for q in a.queries
               if q["label"] is not None)
    assert np.all(np.diff(a.times) > 0) and a.times[-1] <= cfg.duration_s
    steps = np.abs(np.diff(a.path, axis=0)).max(1)
    assert np.all(steps == 1)
    s1 = survey_baseline(small_world, cfg, np.random.default_rng(9))
    assert tuple(s1.path[0]) == tuple(a.path[0])  # the baseline starts where the robot did


def _plans_made_early(world, cfg, seed) -> tuple[int, int]:
    """(stage-2 plans, plans made while the previous plan still had cells ahead)."""
    m = make_mission(world, cfg, np.random.default_rng(seed))
    early = 0
    while True:
        n, ahead = len(m.plans), m.plan_i < len(m.plan_cells)
        if not m.step():
            break
        early += len(m.plans) > n and ahead
    assert all(q["status"] == "in flight" for q in m.queries)  # no label ever arrived
    return len(m.plans), early


def test_search_replans_only_when_beliefs_change_or_the_plan_runs_out(small_world):
    """Without labels (a link too slow to deliver any) the robot keeps its stage-2 plan to the
    end; a periodic ``replan_s`` re-plans mid-way (the check can fail)."""
    cfg = MissionConfig(duration_s=900, bandwidth_bps=10, selector="recent")
    plans, early = _plans_made_early(small_world, cfg, 3)
    assert plans >= 1 and early == 0
    plans, early = _plans_made_early(small_world, MissionConfig(
        duration_s=900, bandwidth_bps=10, selector="recent", replan_s=30), 3)
    assert early > 0


def test_sample_selection_respects_budget_and_waits_for_the_survey(small_world):
    cfg = MissionConfig(mission="sample", duration_s=600, sample_budget=20,
                        selector="recent", bandwidth_bps=13_200)
    r = run_mission(small_world, cfg, np.random.default_rng(1))
    assert len(r.samples) <= 20 and len(set(r.samples)) == len(r.samples)
    assert r.found == sum(bool(small_world.targets[c]) for c in r.samples)
    b = survey_baseline(small_world, cfg, np.random.default_rng(1))
    assert len(b.samples) <= 600 / 10


def test_class_order_of_a_fixed_map_is_shuffled_and_changes_nothing_order_free(small_world):
    """Ground-truth semantics reach the robot in a random class order (as a topic model's
    would); a selector that ignores class indices (Most Recent) then runs the same mission."""

    kw = dict(duration_s=400, bandwidth_bps=6600, selector="recent",
              image_features=False)  # the map as it is, to find its class order in
    on = make_mission(small_world, MissionConfig(**kw), np.random.default_rng(3))
    Z, F = on.source.current(), small_world.fractions
    k = F.shape[-1]
    perm = [next(i for i in range(k) if np.array_equal(Z[..., j], F[..., i])) for j in range(k)]
    assert sorted(perm) == list(range(small_world.n_classes))  # a permutation of the classes
    assert perm != sorted(perm)  # and, for this seed, not the identity
    a = run_mission(small_world, MissionConfig(**kw), np.random.default_rng(3))
    b = run_mission(small_world, MissionConfig(**kw, shuffle_classes=False),
                    np.random.default_rng(3))
    assert tuple(a.path[0]) == tuple(b.path[0])
    assert a.found == b.found and np.array_equal(a.path, b.path)


def test_perception_pipeline_is_reproducible_for_a_seed(small_world):
    """The simulated pipeline refines a fixed number of batches per frame (not a wall-clock
    budget), so the same seed gives the same semantic map on any machine and load."""
    from reefscout.explore.pipeline import PerceptionPipeline

    cells = [(r, c) for r in range(2, 6) for c in range(3, 7)]
    maps = []
    for _ in range(2):
        p = PerceptionPipeline(small_world, width=160, height=120, calibration_frames=3,
                               calibration_iters=10, rng=np.random.default_rng(5),
                               keep_images=False)
        for i, cell in enumerate(cells):
            p.visit(cell, float(i))
        maps.append(p.current().copy())
    assert maps[0].any() and np.array_equal(maps[0], maps[1])


def test_queries_are_valued_where_the_robot_will_be_when_their_label_arrives(small_world):
    """``value_at_arrival``: a label sent now can only change plans made after its transfer,
    so counterfactual plans start where the current plan takes the robot by then."""
    import dataclasses
    import math


    cfg = MissionConfig(duration_s=1200, bandwidth_bps=6600, selector="recent",
                        value_at_arrival=True)
    m = make_mission(small_world, cfg, np.random.default_rng(5))
    wait = 400_000 / 6600  # 60.6 s
    cell_s = small_world.grid.cell_m / cfg.speed_mps  # s per straight step

    # while surveying, a label due before the survey ends is valued from the survey's end
    v = m._valuation(m.t)
    end = tuple(int(c) for c in m.stage1[m.t1_idx - 1])
    rest = np.vstack([[m.pos], m.stage1[m.idx:m.t1_idx]])
    t_end = m.t + cell_s * np.hypot(*np.diff(rest, axis=0).T).sum()
    assert t_end > m.t + wait and v.pos == end
    assert v.horizon == pytest.approx(cfg.speed_mps * (1200 - t_end) / 0.5)
    assert v.visited[rest[:, 0], rest[:, 1]].all()

    while not m.stage2 or m.plan_i < 3:
        assert m.step()
    v = m._valuation(m.t)
    pos, t, walked = m.pos, m.t, []  # walk the current plan by hand
    for c in m.plan_cells[m.plan_i:]:
        step = cell_s * math.hypot(c[0] - pos[0], c[1] - pos[1])
        if t + step > m.t + wait:
            break
        t, pos = t + step, (int(c[0]), int(c[1]))
        walked.append(pos)
    assert len(walked) > 10 and v.pos == pos
    assert all(v.visited[c] for c in walked) and v.visited[m.visited].all()
    assert v.horizon == pytest.approx(cfg.speed_mps * (1200 - m.t - wait) / 0.5)
    # counterfactual plans finish the hotspot the robot will be half-way through by then
    seg, j = m.plan_segments, m.plan_i + len(walked)
    run = j
    while run < len(seg) and seg[run] == seg[j]:
        run += 1
    want = m.plan_cells[j:run] if seg[j - 1] == seg[j] >= 0 else None
    assert want is not None and np.array_equal(v.keep, want)

    m.cfg = dataclasses.replace(cfg, value_at_arrival=False)  # the label valued as if instant
    v = m._valuation(m.t)
    assert v.pos == m.pos and np.array_equal(v.visited, m.visited)
    assert v.horizon == pytest.approx(cfg.speed_mps * (1200 - m.t) / 0.5)
    assert (v.keep is None) == (m._rest_of_hotspot() is None)
    while m._rest_of_hotspot() is None:  # on to where the robot is covering a hotspot
        assert m.step()
    v = m._valuation(m.t)
    assert len(v.keep) and np.array_equal(v.keep, m._rest_of_hotspot())


def test_first_query_waits_out_the_survey_without_losing_a_label(small_world):
    """``first_query="survey"``: the first query goes out at ``t_end - n (transfer + one
    diagonal step)``, ``n = floor(t_end / transfer)`` (``t_end`` the coarse survey's end,
    walked by hand here), and as many labels arrive before the survey ends as sending at
    t = 0 gives; on a link fast enough that the margin eats the slack it is sent at once."""
    from reefscout.errors import ConfigError

    with pytest.raises(ConfigError, match="first_query"):
        MissionConfig(first_query="later")
    cell_s = small_world.grid.cell_m / 0.5
    for bps in (2000, 13_200):
        runs = {}
        for first in ("asap", "survey"):
            m = make_mission(small_world, MissionConfig(duration_s=900, bandwidth_bps=bps,
                                                        selector="recent",
                                                        first_query=first),
                             np.random.default_rng(2))
            path = np.vstack([[m.pos], m.stage1[:m.t1_idx]])
            t_end = cell_s * np.hypot(*np.diff(path, axis=0).T).sum()
            while not m.stage2:
                assert m.step()
            runs[first] = (m.queries, t_end)
        (fast, t_end), (held, _) = runs["asap"], runs["survey"]
        transfer = 400_000 / bps
        n = int(t_end // transfer)
        expect = max(t_end - n * (transfer + np.sqrt(2) * cell_s), 0.0)
        assert fast[0]["sent_s"] == 0.0
        # sent at the first step at or after the hold (a step lasts at most a diagonal)
        assert expect <= held[0]["sent_s"] < expect + np.sqrt(2) * cell_s + 1e-9
        before = [sum(q.get("label_s", np.inf) <= t_end for q in qs) for qs in (fast, held)]
        assert before[0] == before[1] == n >= 1, (bps, before, n)
    assert expect == 0.0  # 13.2 kbit/s: 30 s transfers, the step margin exceeds the slack


def test_image_scale_targets_match_a_brute_force_window_count(small_world):
    """Sec. 6.5.1's labels: a location is a target when fans cover >= 5 % of its image."""
    from scipy import ndimage

    from reefscout.errors import ConfigError
    from reefscout.explore.mission import image_scale_targets

    w = small_world
    got = image_scale_targets(w, (2.9, 2.2), 0.05)  # 5 x 5 cells of 0.5 m
    T = w.targets.astype(float)
    fan = np.pi * w.config.fan_radius_m**2 / w.grid.cell_m**2  # one fan's share of a cell
    want = np.zeros_like(got)
    for r in range(T.shape[0]):
        for c in range(T.shape[1]):
            win = T[max(r - 2, 0):r + 3, max(c - 2, 0):c + 3]
            want[r, c] = win.mean() * fan >= 0.05
    assert np.array_equal(got, want)
    assert 0 < got.sum() and not np.array_equal(got, w.targets)
    anyfan = image_scale_targets(w, (2.9, 2.2), 1e-9)  # any fan in the image
    assert np.array_equal(anyfan, ndimage.maximum_filter(w.targets, size=5, mode="constant"))
    cfg = MissionConfig(duration_s=400, bandwidth_bps=13_200, selector="recent",
                        image_targets=(2.9, 2.2))
    res = run_mission(w, cfg, np.random.default_rng(2))  # the supervisor answers by that rule
    assert res.queries and all(q["label"] == float(got[q["cell"]]) for q in res.queries
                               if q["label"] is not None)
    assert res.found == len({tuple(c) for c in res.path if got[tuple(c)]})
    for bad in ({"image_targets": (0.0, 2.0)}, {"image_targets": (3.0,)},
                {"image_target_fraction": 0.0}):
        with pytest.raises(ConfigError):
            MissionConfig(**bad)


def test_pipeline_maps_raw_frames_at_once_and_corrected_ones_after_calibration(small_world):
    """``color_correct=False`` feeds rendered frames straight to the topic model; the default
    holds them until DeepSeeColor is fitted on the first ``calibration_frames``."""
    from reefscout.explore.pipeline import PerceptionPipeline

    kw = dict(width=160, height=120, calibration_frames=3, calibration_iters=5,
              keep_images=False)
    raw = PerceptionPipeline(small_world, color_correct=False, rng=np.random.default_rng(1), **kw)
    cor = PerceptionPipeline(small_world, rng=np.random.default_rng(1), **kw)
    for p in (raw, cor):
        p.visit((3, 3), 0.0)
    assert raw.current()[3, 3].sum() == pytest.approx(1.0) and not cor.current().any()
    for i, cell in enumerate([(3, 4), (3, 5)]):
        cor.visit(cell, float(i + 1))
    assert cor.current()[3, 3].sum() == pytest.approx(1.0)  # the queue is mapped once fitted
    assert raw.dsc.n_updates == 0 and cor.dsc.n_updates == 5  # only the default is fitted


class _SwitchingMap:
    """A learned map that changes its mind: every cell is class 0 until ``t_switch``, then
    class 1 (as a topic model may renumber a habitat)."""

    k = 2

    def __init__(self, shape, t_switch):
        self.shape, self.t_switch, self.t = shape, t_switch, 0.0

    def visit(self, cell, t):
        self.t = t

    def current(self):
        Z = np.zeros((*self.shape, 2))
        Z[..., int(self.t >= self.t_switch)] = 1.0
        return Z


def test_relabel_rebuilds_the_reward_model_on_the_current_map(small_world):
    """``relabel``: the final beliefs are the prior plus every answer on the image's class
    distribution *now* (Eqs. 6.4.21-6.4.22 re-applied); without it, answers keep the class the
    image had when the label came.  A fixed map gives the same mission either way."""
    base = dict(duration_s=600.0, bandwidth_bps=13_200.0, selector="recent", reward="beta")
    res = {}
    for relabel in (False, True):
        src = _SwitchingMap(small_world.grid.shape, 250.0)
        res[relabel] = run_mission(small_world, MissionConfig(**base, relabel=relabel),
                                   np.random.default_rng(3), semantic_map=src)
    answered = [q for q in res[True].queries if q["status"] == "answered"]
    early = [q for q in res[False].queries if q["status"] == "answered" and q["label_s"] < 250]
    assert answered and early  # some labels came before the switch
    y = np.array([q["label"] for q in answered])
    m = res[True].model
    np.testing.assert_allclose(m.alpha, [1.0, 1.0 + y.sum()])
    np.testing.assert_allclose(m.beta, [1.0, 1.0 + (1 - y).sum()])
    m0 = res[False].model
    y0 = np.array([q["label"] for q in res[False].queries if q["status"] == "answered"])
    assert m0.alpha.sum() + m0.beta.sum() == pytest.approx(4 + len(y0))  # one update each
    assert m0.alpha[0] + m0.beta[0] == pytest.approx(2 + len(early))  # kept on class 0
    fixed = [run_mission(small_world, MissionConfig(**base, relabel=r), np.random.default_rng(3))
             for r in (False, True)]
    assert fixed[0].found_t == fixed[1].found_t
    assert np.array_equal(fixed[0].path, fixed[1].path)
    np.testing.assert_array_equal(fixed[0].model.alpha, fixed[1].model.alpha)


def test_hard_pipeline_map_is_the_one_hot_of_the_soft_maps_most_frequent_topic(small_world):
    from reefscout.explore.pipeline import PerceptionPipeline

    kw = dict(width=160, height=120, color_correct=False, keep_images=False)
    soft = PerceptionPipeline(small_world, rng=np.random.default_rng(2), hard=False, **kw)
    hard = PerceptionPipeline(small_world, rng=np.random.default_rng(2), **kw)  # the default
    for i, cell in enumerate([(3, 3), (3, 4), (4, 4), (8, 8)]):
        for p in (soft, hard):
            p.visit(cell, float(i))
    S, H = soft.current(), hard.current()
    obs = S.sum(-1) > 0
    assert obs.sum() > 4 and np.array_equal(obs, H.sum(-1) > 0)
    assert np.all(H[obs].max(-1) == 1.0) and np.all(H[obs].sum(-1) == 1.0)
    np.testing.assert_array_equal(H[obs].argmax(-1), S[obs].argmax(-1))
    assert S[obs].max(-1).min() < 1.0  # the soft map is not one-hot already


_THREADS_SCRIPT = """
import hashlib, numpy as np, torch
from reefscout.world.reef import generate_world
from reefscout.explore.pipeline import PerceptionPipeline
p = PerceptionPipeline(generate_world("small", 3), calibration_frames=6, calibration_iters=150,
                       rng=np.random.default_rng(8), keep_images=False)
for i, cell in enumerate([(r, c) for r in range(2, 5) for c in range(3, 6)]):
    p.visit(cell, float(i))
v = torch.cat([t.flatten() for m in (p.dsc.bs, p.dsc.ac) for t in m.state_dict().values()])
print(hashlib.sha1(v.numpy().tobytes() + p.current().tobytes()).hexdigest())
"""


@pytest.mark.slow  # over 10 s: make test-all
def test_pipeline_does_not_depend_on_the_thread_count():
    """DeepSeeColor runs single-threaded inside the pipeline, so a mission seed gives the same
    colour model and map in a plain run (all cores) as in a single-threaded worker.  (Left to
    torch's default, its parallel reductions round differently: the fitted parameters differ
    in their last bits between 1 and 2 threads, and a long mission amplifies that.)"""
    digests = []
    for n in ("1", "2"):
        env = dict(os.environ, OMP_NUM_THREADS=n, NUMBA_NUM_THREADS=n, MKL_NUM_THREADS=n)
        out = subprocess.run([sys.executable, "-c", _THREADS_SCRIPT], env=env, check=True,
                             capture_output=True, text=True, timeout=300)
        digests.append(out.stdout.strip())
    assert len(digests[0]) == 40 and digests[0] == digests[1]


def test_knn_reused_output_is_read_only_and_updated_in_place():
    """``reuse_output``: the result is the extrapolator's own buffer, read-only, and the next
    call updates it (a caller keeping a result past it must copy); without it every call
    returns a new array."""
    rng = np.random.default_rng(3)
    Z = rng.dirichlet(np.ones(3), (20, 30))
    obs = np.zeros((20, 30), bool)
    obs[:3, :5] = True
    knn = KNNExtrapolator(3, reuse_output=True)
    first = knn(Z, obs)
    kept = first.copy()
    with pytest.raises(ValueError, match="read-only"):
        first[0, 0, 0] = 1.0
    obs[3, 5] = True
    second = knn(Z, obs)
    assert np.shares_memory(first, second)
    assert not np.array_equal(kept, second)  # the new cell is nearer to some cells
    np.testing.assert_array_equal(second, KNNExtrapolator(3)(Z, obs))
    plain = KNNExtrapolator(3)
    assert not np.shares_memory(plain(Z, obs), plain(Z, obs))


def test_ebrm_scores_and_candidate_pools(monkeypatch):
    """``score``: the candidate with the largest max(EVoI, AVoI) (Alg. 2), EVoI or AVoI;
    ``candidates="random"``: the most recent image and 2 kappa - 1 others drawn at random,
    as many as the thesis' pool, which holds each class's exemplar."""
    from reefscout.errors import ConfigError

    k, n = 3, 40
    rng = np.random.default_rng(4)
    z = rng.dirichlet(np.ones(k) * 0.3, n)
    ctx = QueryContext(0.0, z, np.ones(n, bool), BetaConcentration(k))
    thesis = EBRMSelector().candidates(ctx, np.random.default_rng(0))
    pool = EBRMSelector(candidates="random").candidates(ctx, np.random.default_rng(0))
    assert len(thesis) == len(pool) == 2 * k and n - 1 in pool and len(set(pool)) == 2 * k
    assert {int(np.argmax(z[:, j])) for j in range(k)} <= set(thesis)
    draws = [EBRMSelector(candidates="random").candidates(ctx, np.random.default_rng(s))
             for s in range(200)]
    seen = np.bincount(np.concatenate(draws), minlength=n)  # n - 1 always, the rest uniform
    assert seen[n - 1] == 200 and (seen[:-1] > 0).all()

    ev, av = [1.0, 3.0, 2.0], [4.0, 0.0, 2.5]
    monkeypatch.setattr(EBRMSelector, "candidates", lambda self, c, g: [7, 8, 9])
    monkeypatch.setattr(EBRMSelector, "values", lambda self, zs, h, g: (ev, av))
    picks = {s: EBRMSelector(score=s).select(ctx, rng).index for s in EBRMSelector.SCORES}
    assert picks == {"max": 7, "evoi": 8, "avoi": 7}
    assert [EBRMSelector(score=s).select(ctx, rng).value for s in EBRMSelector.SCORES] == [
        4.0, 3.0, 4.0]
    with pytest.raises(ConfigError, match="score"):
        EBRMSelector(score="mean")
    with pytest.raises(ConfigError, match="candidates"):
        EBRMSelector(candidates="all")
    with pytest.raises(ConfigError, match="ebrm_candidates"):
        MissionConfig(ebrm_candidates="all")


def test_a_users_fixed_map_is_checked_before_the_mission_starts():
    """A semantic map given as an array must be (rows, cols, K) on the world's grid with
    finite non-negative class fractions: a 1-D one failed inside scipy, a NaN one only at
    the first query, deep in the reward model."""
    from reefscout.errors import ValueRangeError

    world = generate_world("small", 1)
    R, C = world.grid.rows, world.grid.cols
    cfg = MissionConfig(duration_s=60.0)
    for Z, err, match in ((np.ones(5), ShapeError, r"shape \(5,\)"),
                          (np.ones((R, C + 1, 2)), ShapeError, "world grid"),
                          (np.full((R, C, 3), np.nan), ValueRangeError, "NaN"),
                          (-np.ones((R, C, 2)), ValueRangeError, "negative"),
                          (np.ones((R, C, 2), complex), ValueRangeError, "dtype")):
        with pytest.raises(err, match=match):
            run_mission(world, cfg, np.random.default_rng(0), semantic_map=Z)
    ok = run_mission(world, cfg, np.random.default_rng(0), semantic_map=world.fractions)
    assert ok.found == run_mission(world, cfg, np.random.default_rng(0)).found


def test_exemplar_ties_first_recent_and_random():
    """Among observations equally pure in a class (one-hot maps: many), the exemplar is the
    first seen, the most recent, or one drawn uniformly from the tied ones: over 600 draws
    among 4 tied images each is drawn 150 times in expectation (binomial sd 10.6; all within
    [100, 200]), and never an image that is not tied."""
    from reefscout.errors import ConfigError
    from reefscout.explore.query import _exemplars

    z = np.zeros((10, 2))
    z[[1, 4, 6, 8], 0] = 1.0  # class 0: four tied pure images
    z[[0, 2, 3, 5, 7, 9], 1] = 1.0
    z[2] = (0.5, 0.5)  # a mixed one, tied with nothing
    ctx = QueryContext(0.0, z, np.ones(10, bool), BetaConcentration(2))
    assert _exemplars(ctx, "first") == [1, 0]
    assert _exemplars(ctx, "recent") == [8, 9]
    rng = np.random.default_rng(0)
    draws = np.array([_exemplars(ctx, "random", rng)[0] for _ in range(600)])
    counts = np.bincount(draws, minlength=10)
    assert set(np.flatnonzero(counts)) == {1, 4, 6, 8}
    assert ((counts[[1, 4, 6, 8]] > 100) & (counts[[1, 4, 6, 8]] < 200)).all(), counts
    assert EBRMSelector(ties="random").candidates(ctx, np.random.default_rng(1))[0] in {1, 4,
                                                                                        6, 8}
    with pytest.raises(ConfigError, match="ties"):
        EBRMSelector(ties="middle")


def test_footprint_mean_over_seen_cells_is_the_mean_over_the_seen_cells_of_each_window(rng):
    """A learned map's image features (``MissionConfig.image_features``): each cell's mean
    over the seen cells of its footprint window, by brute force; with every cell seen, the
    fixed map's footprint mean bit for bit; rows are distributions where the window saw
    anything."""
    from reefscout.explore.truth import footprint_mean

    Z = rng.dirichlet(np.ones(4), size=(9, 11))
    np.testing.assert_array_equal(footprint_mean(Z, (5, 3), seen=np.ones((9, 11), bool)),
                                  footprint_mean(Z, (5, 3)))
    seen = rng.random((9, 11)) < 0.3
    Zs = np.where(seen[..., None], Z, 0.0)
    got = footprint_mean(Zs, (5, 3), seen=seen)
    for r in range(9):
        for c in range(11):
            win = seen[max(r - 2, 0):r + 3, max(c - 1, 0):c + 2]
            cells = Z[max(r - 2, 0):r + 3, max(c - 1, 0):c + 2][win]
            want = cells.mean(0) if len(cells) else np.zeros(4)
            np.testing.assert_allclose(got[r, c], want, atol=1e-12)
    assert np.allclose(got.sum(-1)[got.sum(-1) > 0], 1.0)


def test_a_learned_map_is_observed_at_image_scale_as_a_fixed_one_is():
    """Under ``image_features`` a mission observes a learned source's footprint means, the
    same features it takes from the same map given as a fixed one (before, a learned map was
    read at the cell alone, so the pipeline flew on cell features while ground truth flew on
    image features); without ``image_features`` both are the cell's own row."""
    from reefscout.explore.simulate import run_mission
    from reefscout.world import generate_world

    world = generate_world("small", 3)

    class Learned:  # the world's classes, as a learned source that says it may change
        static = False
        k = world.fractions.shape[-1]

        def visit(self, cell, t):
            pass

        def current(self):
            return np.asarray(world.fractions, np.float64)

    for image_features in (True, False):
        cfg = MissionConfig(duration_s=200.0, bandwidth_bps=13_200.0, shuffle_classes=False,
                            image_features=image_features)
        a = run_mission(world, cfg, np.random.default_rng(1), semantic_map=Learned())
        b = run_mission(world, cfg, np.random.default_rng(1))
        np.testing.assert_array_equal(a.path, b.path)
        assert [q["cell"] for q in a.queries] == [q["cell"] for q in b.queries]
        np.testing.assert_allclose([q["z"] for q in a.queries], [q["z"] for q in b.queries],
                                   atol=1e-12)
