"""Every implementation of a mission part passes its protocol's conformance checks
(reefscout.explore.checks), and the checks catch what they promise to."""

import numpy as np
import pytest

from reefscout.explore import (
    BetaConcentration,
    EBRMSelector,
    EveryObs,
    GreedyPlanner,
    HotspotPlanner,
    KNNExtrapolator,
    LogisticReward,
    MissionConfig,
    MostRecent,
    OracleExtrapolator,
    QueryDecision,
    SemanticDiversity,
    run_mission,
)
from reefscout.explore.checks import (
    check_extrapolator,
    check_planner,
    check_query_selector,
    check_reward_model,
    check_semantic_source,
    check_supervisor,
)
from reefscout.explore.hierarchical import HierarchicalBeta
from reefscout.explore.onboard import LabelInbox
from reefscout.explore.pipeline import FramePipeline
from reefscout.explore.query import NoQueries
from reefscout.explore.sources import StaticSemantics
from reefscout.explore.truth import GroundTruthSupervisor
from reefscout.grid import GridSpec


@pytest.mark.parametrize("factory", [BetaConcentration, lambda k: BetaConcentration(k, 1, 9),
                                     LogisticReward, lambda k: LogisticReward(k, prior_sd=3.0),
                                     HierarchicalBeta, lambda k: HierarchicalBeta(k, n_m=7,
                                                                                  n_nu=3)])
def test_reward_models_conform(factory):
    check_reward_model(factory)


@pytest.mark.parametrize("planner", [HotspotPlanner(), GreedyPlanner()])
def test_planners_conform(planner):
    check_planner(planner)


@pytest.mark.parametrize("factory", [lambda Z: KNNExtrapolator(3), lambda Z: KNNExtrapolator(1),
                                     OracleExtrapolator])
def test_extrapolators_conform(factory):
    check_extrapolator(factory)


@pytest.mark.parametrize("selector", [EBRMSelector(), EBRMSelector(4, min_value=0.01),
                                      EBRMSelector(score="evoi"),
                                      EBRMSelector(candidates="random"), MostRecent(),
                                      SemanticDiversity(), EveryObs(), NoQueries()])
def test_query_selectors_conform(selector):
    check_query_selector(selector)


def test_semantic_sources_conform():
    rng = np.random.default_rng(0)
    check_semantic_source(StaticSemantics(rng.dirichlet(np.ones(3), (6, 7))), (6, 7))
    grid = GridSpec(origin_xy=(0.0, 0.0), cell_m=0.5, shape=(6, 7))
    check_semantic_source(FramePipeline(grid, rng=np.random.default_rng(1)), (6, 7))


def test_supervisors_conform():
    targets = np.zeros((4, 4), bool)
    targets[1, 1] = True
    check_supervisor(GroundTruthSupervisor(targets))
    check_supervisor(GroundTruthSupervisor(targets, answer=lambda cell: cell[0] > 1))
    check_supervisor(LabelInbox())


# -- the checks fail on what breaks the contract -------------------------------------------
class _PicksUnavailable(MostRecent):
    name = "broken"

    def select(self, ctx, rng):
        return QueryDecision(int(np.flatnonzero(~ctx.available)[0])
                             if (~ctx.available).any() else 0)


class _LabelsBackwards(BetaConcentration):
    def update(self, z, y):
        return super().update(z, 1.0 - float(y))


class _Jumps(GreedyPlanner):
    def plan(self, R, area, pos, horizon, keep=None):
        p = super().plan(R, area, pos, horizon, keep)
        p.cells = p.cells[::2]
        return p


class _Forgets(KNNExtrapolator):
    def __call__(self, Z_obs, observed):
        return np.full_like(np.asarray(Z_obs, float), 1.0 / Z_obs.shape[-1])


@pytest.mark.parametrize("check, bad, why", [
    (check_query_selector, _PicksUnavailable(), "not available"),
    (check_reward_model, _LabelsBackwards, "label"),
    (check_planner, _Jumps(), "jumps"),
    (check_extrapolator, lambda Z: _Forgets(3), "observed cells changed"),
])
def test_the_checks_catch_broken_parts(check, bad, why):
    with pytest.raises(AssertionError, match=why):
        check(bad)


def test_a_logistic_reward_model_flies_an_ebrm_mission():
    """The baseline of Fig. 6.12 is a RewardModel like the thesis' own: a whole EBRM target
    search with it runs, asks valued queries, and its beliefs move with the labels."""
    from reefscout.world import generate_world

    world = generate_world("small", 11)
    cfg = MissionConfig(duration_s=400.0, bandwidth_bps=13_200.0, reward="logistic")
    res = run_mission(world, cfg, np.random.default_rng(2))
    answered = [q for q in res.queries if q["status"] == "answered"]
    assert isinstance(res.model, LogisticReward) and len(answered) >= 3
    assert np.isfinite([q["value"] for q in res.queries]).all()
    assert len(res.model.y) == len(answered)
    assert res.found > 0


def test_injected_parts_replace_the_configured_ones():
    from reefscout.explore import Mission
    from reefscout.world import generate_world

    world = generate_world("small", 11)
    cfg = MissionConfig(duration_s=900.0, bandwidth_bps=13_200.0)
    sel, planner = MostRecent(), GreedyPlanner()
    m = Mission(world, cfg, np.random.default_rng(0), selector=sel, planner=planner,
                reward_model=BetaConcentration(world.n_classes, 1.0, 9.0))
    assert m.selector is sel and m.planner is planner and m.model.beta0 == 9.0
    while m.step():
        pass
    assert m.plans and m.queries
    assert all(q["n_candidates"] == 0 for q in m.queries)  # MostRecent values no candidates


def test_the_supervisor_server_flies_the_parts_it_is_given(tmp_path):
    """Supervisor(parts=...) builds every mission's robots from the callable, single robots
    and fleets alike, and again on resume."""
    from reefscout.supervisor import Supervisor
    from reefscout.supervisor.app import NewMission

    made = []

    def parts(cfg):
        made.append(cfg.bandwidth_bps)
        return {"selector": MostRecent(), "planner": GreedyPlanner()}

    sup = Supervisor(tmp_path / "s.sqlite", token="test-token-0123456789", speed=100,
                     images=False, parts=parts)
    one = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=300))
    fleet = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=300,
                                  robots=2))
    try:
        for mid in (one, fleet):
            robots = sup.live[mid].robots if sup.live[mid].mission is not None else []
            assert robots and all(isinstance(r.selector, MostRecent)
                                  and isinstance(r.planner, GreedyPlanner) for r in robots)
        assert made == [13_200.0, 13_200.0]
    finally:
        sup.shutdown()
    again = Supervisor(tmp_path / "s.sqlite", token="test-token-0123456789", speed=100,
                       images=False, parts=parts)
    try:
        resumed = again.resume()
        for mid in resumed:
            assert again.live[mid].mission is not None  # waits for the mission's thread
            assert all(isinstance(r.selector, MostRecent) for r in again.live[mid].robots)
        assert set(resumed) == {one, fleet} and len(made) == 4
    finally:
        again.shutdown()
    with pytest.raises(Exception, match="callable"):
        Supervisor(tmp_path / "t.sqlite", token="test-token-0123456789", parts=42)
