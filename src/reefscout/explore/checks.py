"""Conformance checks for the mission's parts (:mod:`~.protocols`), as scikit-learn's
``check_estimator``: each ``check_*`` function exercises one implementation against the
protocol's contract and raises :class:`AssertionError` saying what broke.  Every part
shipped passes them (``tests/test_protocols.py``); run them on yours::

    from reefscout.explore.checks import check_query_selector
    check_query_selector(MySelector())

The checks are small and seeded (``seed``); they test contracts, not quality.
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import InputError
from .planner import Plan
from .protocols import Extrapolator, Planner, QuerySelector, RewardModel, SemanticSource, Supervisor
from .query import QueryContext, QueryDecision

__all__ = ["check_extrapolator", "check_planner", "check_query_selector", "check_reward_model",
           "check_semantic_source", "check_supervisor"]


def _fail(what: str, obj) -> str:
    return f"{type(obj).__name__}: {what}"


def check_reward_model(factory, k: int = 3, seed: int = 0) -> None:
    """``factory(k)`` makes a :class:`~.protocols.RewardModel` at its prior over ``k`` classes.

    Checked: the protocol's members; ``predict`` shapes and range; ``update`` in place and
    ``updated`` not; a positive label raises, a negative one lowers the prediction of what
    was labelled; ``copy`` is independent; ``prior`` forgets; ``belief_key`` follows the
    belief; ``grow`` keeps what was learned; ``sample_rewards`` shapes, range and common
    random numbers; ``mean``, ``interval`` and ``to_dict``; bad labels and shapes raise
    :class:`~reefscout.errors.InputError`."""
    rng = np.random.default_rng(seed)
    m = factory(k)
    assert isinstance(m, RewardModel), _fail("lacks members of the RewardModel protocol", m)
    assert m.k == k, _fail(f"k = {m.k}, expected {k}", m)
    Z = rng.dirichlet(np.ones(k), (4, 5))
    p = np.asarray(m.predict(Z))
    assert p.shape == (4, 5), _fail(f"predict((4, 5, k)) has shape {p.shape}", m)
    assert np.all((p >= 0) & (p <= 1)), _fail("predict outside [0, 1]", m)
    key0 = m.belief_key()
    z = np.eye(k)[0] * 0.8 + np.eye(k)[-1] * 0.2
    up = m.updated(z, 1.0)
    assert m.belief_key() == key0, _fail("updated() changed the model itself", m)
    assert up.belief_key() != key0, _fail("belief_key did not change with a label", m)
    assert float(up.predict(z)) >= float(m.predict(z)) - 1e-12, _fail(
        "a positive label lowered the prediction of the labelled observation", m)
    down = m.updated(z, 0.0)
    assert float(down.predict(z)) <= float(m.predict(z)) + 1e-12, _fail(
        "a negative label raised the prediction of the labelled observation", m)
    soft = m.updated(z, float(m.predict(z)))  # the asymptotic label of Eq. 6.4.24
    assert np.isfinite(soft.predict(Z)).all(), _fail("a fractional label broke predict", m)
    c = m.copy()
    assert c.update(z, 1.0) is c, _fail("update() does not return self", m)
    assert m.belief_key() == key0, _fail("copy() shares state with the original", m)
    assert c.prior().belief_key() == key0, _fail("prior() does not forget the labels", m)
    g = up.copy()
    g.grow(k + 2)
    assert g.k == k + 2, _fail("grow() did not add the classes", m)
    zg = np.concatenate([z, np.zeros(2)])
    np.testing.assert_allclose(g.predict(zg), up.predict(z), atol=1e-9,
                               err_msg=_fail("grow() changed what was learned", m))
    ZT = Z.reshape(-1, k).T.copy()
    u = rng.uniform(0.01, 0.99, (6, k))
    r = np.asarray(up.sample_rewards(ZT, u))
    assert r.shape == (6, ZT.shape[1]), _fail(f"sample_rewards gave {r.shape}", m)
    assert np.all((r >= -1e-12) & (r <= 1 + 1e-12)), _fail("sample_rewards outside [0, 1]", m)
    np.testing.assert_array_equal(r, up.sample_rewards(ZT, u), err_msg=_fail(
        "sample_rewards is not a function of the quantiles", m))
    mean = np.asarray(up.mean)
    lo, hi = (np.asarray(v) for v in up.interval(0.9))
    assert mean.shape == lo.shape == hi.shape == (k,), _fail("mean / interval shapes", m)
    assert np.all((0 <= lo) & (lo <= hi) & (hi <= 1)), _fail("interval not inside [0, 1]", m)
    json.dumps(up.to_dict())
    for bad_y in (1.5, -0.1):
        try:
            m.updated(z, bad_y)
        except InputError:
            pass
        else:
            raise AssertionError(_fail(f"label {bad_y} was accepted", m))
    try:
        m.updated(np.ones(k + 1) / (k + 1), 1.0)
    except InputError:
        pass
    else:
        raise AssertionError(_fail("a class distribution of the wrong length was accepted", m))


def _steps_ok(cells: np.ndarray, pos) -> bool:
    path = np.vstack([np.asarray(pos, int)[None], cells])
    return bool(np.all(np.abs(np.diff(path, axis=0)).max(1) <= 1)) if len(cells) else True


def check_planner(planner, seed: int = 0) -> None:
    """A :class:`~.protocols.Planner` on random reward maps: a :class:`~.planner.Plan` of
    ``(N, 2)`` integer cells, each an 8-neighbour of the one before (from ``pos``), all
    inside the area; the same plan for the same input; ``keep`` flown first when it is worth
    finishing (every kept cell holds the map's largest reward)."""
    rng = np.random.default_rng(seed)
    assert isinstance(planner, Planner), _fail("lacks plan()", planner)
    for trial in range(4):
        R = rng.random((12, 15)) * (rng.random((12, 15)) < 0.4)
        area = np.ones_like(R, bool)
        area[:, :2] = trial % 2 == 0  # sometimes a strip outside the area of operations
        pos = (6, 7)
        plan = planner.plan(R, area, pos, 40.0)
        assert isinstance(plan, Plan), _fail("plan() did not return a Plan", planner)
        cells = np.asarray(plan.cells)
        assert cells.ndim == 2 and cells.shape[1] == 2 and cells.dtype.kind in "iu", _fail(
            f"plan cells have shape {cells.shape} and dtype {cells.dtype}", planner)
        assert _steps_ok(cells, pos), _fail("the plan jumps (not 8-connected)", planner)
        assert area[cells[:, 0], cells[:, 1]].all(), _fail("the plan leaves the area", planner)
        again = planner.plan(R, area, pos, 40.0)
        np.testing.assert_array_equal(again.cells, cells,
                                      err_msg=_fail("not deterministic", planner))
    R = np.zeros((10, 10))
    keep = np.array([[5, 6], [5, 7], [5, 8]])
    R[keep[:, 0], keep[:, 1]] = 1.0
    R[1, 1] = 0.5
    plan = planner.plan(R, np.ones_like(R, bool), (5, 5), 30.0, keep=keep)
    np.testing.assert_array_equal(np.asarray(plan.cells)[:3], keep,
                                  err_msg=_fail("keep is not flown first", planner))


def check_extrapolator(factory, seed: int = 0) -> None:
    """``factory(Z_true)`` makes an :class:`~.protocols.Extrapolator` (``Z_true (R, C, k)``
    is what an oracle would know; others ignore it).  Checked: shape; observed cells keep
    their distribution; unobserved rows are distributions when observed ones are; the
    result depends on the arguments alone (the same after a call on a smaller mask)."""
    rng = np.random.default_rng(seed)
    Z = rng.dirichlet(np.ones(4), (9, 11))
    ex = factory(Z)
    assert isinstance(ex, Extrapolator), _fail("is not callable", ex)
    small = rng.random((9, 11)) < 0.15
    big = small | (rng.random((9, 11)) < 0.2)
    ex(Z * small[..., None], small)
    out = np.asarray(ex(Z * big[..., None], big))
    assert out.shape == Z.shape, _fail(f"result shape {out.shape}", ex)
    np.testing.assert_allclose(out[big], Z[big], atol=1e-12,
                               err_msg=_fail("observed cells changed", ex))
    np.testing.assert_allclose(out[~big].sum(-1), 1.0, atol=1e-9,
                               err_msg=_fail("unobserved rows are not distributions", ex))
    fresh = np.asarray(factory(Z)(Z * big[..., None], big))
    np.testing.assert_allclose(out, fresh, atol=1e-12,
                               err_msg=_fail("the result depends on earlier calls", ex))


def _context(rng, n: int, k: int, valuation=None) -> QueryContext:
    from .reward import BetaConcentration

    z = rng.dirichlet(np.ones(k), n)
    avail = rng.random(n) < 0.6
    avail[0] = True
    return QueryContext(100.0, z, avail, BetaConcentration(k), valuation, 2)


def _valuation(rng, k: int):
    from .mission import dilate
    from .planner import HotspotPlanner
    from .valuation import PlanValuation

    visited = np.zeros((10, 12), bool)
    visited[3:6, 3:8] = True
    Zt = rng.dirichlet(np.ones(k), (10, 12))
    return PlanValuation(HotspotPlanner(), Zt, visited, (4, 5), 30.0, area=dilate(visited, 3))


def check_query_selector(selector, seed: int = 0) -> None:
    """A :class:`~.protocols.QuerySelector`: ``name`` and ``needs_valuation``; ``select``
    returns a :class:`~.query.QueryDecision` whose index is None or an available
    observation; None when nothing is available; the same choice from the same generator
    state.  A selector that ``needs_valuation`` gets a real one (a hotspot plan valuation)."""
    assert isinstance(selector, QuerySelector), _fail("lacks name/needs_valuation/select",
                                                      selector)
    assert isinstance(selector.name, str) and selector.name, _fail("has no name", selector)
    rng = np.random.default_rng(seed)
    k = 3
    for _ in range(5):
        val = _valuation(rng, k) if selector.needs_valuation else None
        ctx = _context(rng, 12, k, val)
        dec = selector.select(ctx, np.random.default_rng(7))
        assert isinstance(dec, QueryDecision), _fail("select() did not return a "
                                                     "QueryDecision", selector)
        if dec.index is not None:
            assert 0 <= dec.index < len(ctx.z) and ctx.available[dec.index], _fail(
                f"chose observation {dec.index}, which is not available", selector)
        again = selector.select(ctx, np.random.default_rng(7))
        assert again.index == dec.index, _fail("not deterministic given the generator",
                                               selector)
        ctx.available[:] = False
        assert selector.select(ctx, np.random.default_rng(7)).index is None, _fail(
            "chose an observation when none was available", selector)


def check_semantic_source(source, shape: tuple[int, int], cells=None) -> None:
    """A :class:`~.protocols.SemanticSource` over a grid of ``shape``: ``current()`` is
    ``(R, C, k)`` with rows summing to 1 (mapped) or 0 (not), ``visit`` accepts the
    ``cells`` (default: a few) in time order, and a ``static`` source's map does not
    change."""
    assert isinstance(source, SemanticSource), _fail("lacks k/visit/current", source)
    Z0 = np.array(source.current(), copy=True)
    assert Z0.shape == (*shape, source.k), _fail(f"current() is {Z0.shape}, expected "
                                                 f"{(*shape, source.k)}", source)
    cells = cells if cells is not None else [(0, 0), (0, 1), (1, 1), (shape[0] - 1, 0)]
    for t, cell in enumerate(cells):
        source.visit(tuple(int(v) for v in cell), float(t))
    Z = np.asarray(source.current())
    s = Z.sum(-1)
    assert np.all(np.isclose(s, 0, atol=1e-6) | np.isclose(s, 1, atol=1e-6)), _fail(
        "rows of current() sum to neither 0 nor 1", source)
    assert np.all(Z >= -1e-12), _fail("negative class weights", source)
    if getattr(source, "static", False):
        np.testing.assert_array_equal(Z, Z0, err_msg=_fail("a static map changed", source))


def check_supervisor(supervisor, cells=((0, 0), (1, 1), (2, 2))) -> None:
    """A :class:`~.protocols.Supervisor`: after ``deliver`` of queries at ``cells``,
    ``answers(t)`` gives ``(id, label)`` pairs with labels 1, 0 or None, only for queries
    delivered, each at most once."""
    assert isinstance(supervisor, Supervisor), _fail("lacks deliver/answers", supervisor)
    ids = set()
    seen: set = set()
    for i, cell in enumerate(cells):
        q = {"id": i, "cell": tuple(cell), "sent_s": 10.0 * i, "arrival_s": 10.0 * i + 30,
             "z": [1.0], "value": 0.1, "label": None, "status": "delivered"}
        supervisor.deliver(q)
        ids.add(i)
        for qid, y in list(supervisor.answers(10.0 * i + 31)) + list(supervisor.answers(1e9)):
            assert qid in ids, _fail(f"answered query {qid}, which was never delivered",
                                     supervisor)
            assert qid not in seen, _fail(f"answered query {qid} twice", supervisor)
            assert y is None or float(y) in (0.0, 1.0), _fail(f"label {y!r}", supervisor)
            seen.add(qid)
