"""MissionConfig.query_retry_s: after a decision that sends nothing the selector is asked
again only once the interval has passed or a label has arrived; None asks at every step."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from reefscout.errors import ConfigError
from reefscout.explore.config import MissionConfig
from reefscout.explore.mission import Mission
from reefscout.explore.query import QueryDecision
from reefscout.fleet import FleetConfig
from reefscout.fleet.mission import run_fleet


class _Sends:
    """Sends the most recent image on the first ``n`` calls, then nothing; records when it
    was asked."""

    needs_valuation = False

    def __init__(self, n: int = 0):
        self.n, self.asked = n, []

    def select(self, ctx, rng):
        self.asked.append(ctx.t)
        if len(self.asked) <= self.n:
            i = int(np.flatnonzero(ctx.available)[-1])
            return QueryDecision(i, [i], [1.0], [0.0])
        return QueryDecision(None)


class _Late:
    """Answers "not" ``delay`` s after each delivery."""

    def __init__(self, delay=100.0):
        self.delay, self.waiting = delay, []

    def deliver(self, q):
        self.waiting.append((q["delivered_s"] + self.delay, q["id"]))

    def answers(self, t):
        out = [(i, 0.0) for due, i in self.waiting if due <= t]
        self.waiting = [w for w in self.waiting if w[0] > t]
        return out


def _fly(world, retry, sel, supervisor=None):
    cfg = MissionConfig(duration_s=600.0, bandwidth_bps=13_200.0, query_retry_s=retry)
    m = Mission(world, cfg, np.random.default_rng(2), selector=sel, supervisor=supervisor)
    steps = []
    while m.step():
        steps.append(m.t)
    return m, np.array(steps)


def test_without_an_interval_the_selector_is_asked_at_every_idle_step(small_world):
    sel = _Sends()
    m, steps = _fly(small_world, None, sel)
    assert len(sel.asked) == len(steps) + 1 > 100  # every step, from t = 0
    assert m.queries == []


def test_a_decision_that_sends_nothing_holds_for_the_interval(small_world):
    sel = _Sends()
    _, steps = _fly(small_world, 30.0, sel)
    asked = np.array(sel.asked)
    assert asked[0] == 0.0 and np.all(np.diff(asked) >= 30.0 - 1e-9)
    # ... and no longer: each ask is the first step at or after the interval
    for a, b in itertools.pairwise(asked):
        assert not np.any((steps >= a + 30.0 + 1e-9) & (steps < b))
    assert len(asked) >= int(steps[-1] // 40)  # steps are < 10 s apart


def test_a_label_lifts_the_hold(small_world):
    sel = _Sends(n=1)  # one query at t = 0, then nothing
    m, _ = _fly(small_world, 10_000.0, sel, supervisor=_Late(100.0))
    (q,) = m.queries
    assert q["status"] == "answered" and q["label_s"] >= q["delivered_s"] + 100.0
    # asked at 0 (sent), when the link is next idle (nothing: hold), and when the label is in
    assert len(sel.asked) == 3 and sel.asked[1] < q["label_s"] == sel.asked[2]


class _TeamSendsNothing:
    needs_valuation = False

    def __init__(self):
        self.asked = []

    def select(self, ctx, rng):  # pragma: no cover - a team selector is asked as a team
        raise AssertionError("select_team is the fleet's entry point")

    def select_team(self, ctxs, rngs, holders):
        self.asked.append(ctxs[0].t)
        return None


@pytest.mark.parametrize("retry", [None, 1e9])
def test_a_fleet_holds_its_team_decision_too(small_world, retry):
    sel = _TeamSendsNothing()
    cfg = MissionConfig(duration_s=300.0, bandwidth_bps=13_200.0, query_retry_s=retry)
    res = run_fleet(small_world, cfg, FleetConfig(2), np.random.default_rng(5), selector=sel)
    assert not res.queries
    if retry is None:  # at every step of either robot while the shared link is idle
        assert len(sel.asked) > 50
    else:  # once: no label ever lifts the hold
        assert sel.asked == [0.0]


def test_an_impossible_interval_is_refused():
    with pytest.raises(ConfigError, match="query_retry_s"):
        MissionConfig(query_retry_s=0.0)
