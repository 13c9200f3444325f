"""Fleet missions: several robots, one supervisor, shared labels / map / link."""

import itertools

import numpy as np
import pytest

from reefscout.errors import ConfigError, InputError
from reefscout.explore.mission import MissionConfig, dilate, mission_targets
from reefscout.explore.query import QueryContext
from reefscout.explore.reward import BetaConcentration
from reefscout.explore.simulate import run_mission, survey_baseline
from reefscout.explore.survey import rect_cells, survey_spec
from reefscout.fleet import Fleet, FleetConfig, fleet_survey_baseline, run_fleet
from reefscout.world.reef import generate_world


@pytest.fixture(scope="module")
def world():
    return generate_world("small", 4)


def _cfg(**kw):
    """The thesis' model (its fixed prior, observed at the cell): these tests are about the
    fleet's mechanics, and on this small site its decisions are ~5x cheaper than the learned
    prior's, which withholds queries worth nothing and so re-values every step."""
    return MissionConfig.thesis(**{"duration_s": 500.0, "bandwidth_bps": 6600.0, **kw})


@pytest.mark.parametrize(("selector", "model"), [("ebrm", "default"), ("ebrm", "thesis"),
                                                 ("recent", "thesis"),
                                                 ("diversity", "thesis")])
def test_a_fleet_of_one_is_the_single_robot_mission(world, selector, model):
    """Same generator, same draws in the same order: the same mission, query by query (with
    the thesis' model and with MissionConfig's defaults: the learned prior, image
    features)."""
    cfg = _cfg(selector=selector) if model == "thesis" else \
        MissionConfig(duration_s=500.0, bandwidth_bps=6600.0, selector=selector)
    solo = run_mission(world, cfg, np.random.default_rng(3))
    fleet = run_fleet(world, cfg, FleetConfig(1), np.random.default_rng(3))
    one = fleet.robots[0]
    assert np.array_equal(solo.path, one.path) and np.array_equal(solo.times, one.times)
    assert solo.found_t == one.found_t == fleet.found_t and fleet.found == solo.found
    assert len(solo.queries) == len(one.queries) > 2
    for a, b in zip(solo.queries, one.queries, strict=True):
        b = {k: v for k, v in b.items() if k != "fleet_id"}
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]), k  # NaN: no value
    base = fleet_survey_baseline(world, cfg, FleetConfig(1), np.random.default_rng(3))
    s1 = survey_baseline(world, cfg, np.random.default_rng(3))
    assert np.array_equal(base.robots[0].path, s1.path) and base.found == s1.found


@pytest.fixture(scope="module")
def shared_run(world):
    cfg = _cfg(selector="ebrm", reward="beta")  # the thesis' update, checked below
    return cfg, run_fleet(world, cfg, FleetConfig(3, "all"), np.random.default_rng(1))


def _truth(world):
    """What the missions count and the simulated supervisor answers (the image rule)."""
    return mission_targets(world, _cfg())


def _target_cells(world, res):
    truth = _truth(world)
    return {c for r in res.robots for c in map(tuple, r.path) if truth[c]}


def test_a_shared_map_counts_every_target_once(world, shared_run):
    _, res = shared_run
    distinct = _target_cells(world, res)
    assert res.found == len(distinct) == sum(r.found for r in res.robots) > 0
    assert res.found_t == sorted(res.found_t)
    for r in res.robots:  # each robot flies 8-connected steps inside the site, in time order
        assert np.all(np.abs(np.diff(r.path, axis=0)).max(1) == 1)
        assert np.all(np.diff(r.times) > 0) and r.times[-1] <= 500.0


def test_without_a_shared_map_the_fleet_still_counts_distinct_targets(world):
    cfg = _cfg(selector="recent")
    res = run_fleet(world, cfg, FleetConfig(3, "none"), np.random.default_rng(2))
    assert res.found == len(_target_cells(world, res))
    assert sum(r.found for r in res.robots) >= res.found  # robots re-find each other's


@pytest.mark.parametrize("sharing", ["labels", "all"])
def test_one_query_is_in_flight_for_the_whole_fleet(world, sharing):
    cfg = _cfg(selector="recent")
    res = run_fleet(world, cfg, FleetConfig(3, sharing), np.random.default_rng(4))
    q = res.queries
    assert len(q) >= 3 and len({x["robot"] for x in q}) == 3  # robots take turns
    transfer = cfg.query_bits / cfg.bandwidth_bps
    for a, b in itertools.pairwise(q):
        assert b["sent_s"] >= a["arrival_s"] - 1e-9
    assert all(x["arrival_s"] - x["sent_s"] == pytest.approx(transfer) for x in q)
    assert all(x["label"] == float(_truth(world)[x["cell"]]) for x in q
               if x["label"] is not None)


def test_independent_robots_share_the_channel_by_time_division(world):
    cfg = _cfg(selector="recent")
    res = run_fleet(world, cfg, FleetConfig(2, "none"), np.random.default_rng(4))
    transfer = 2 * cfg.query_bits / cfg.bandwidth_bps
    assert res.config["mission"]["bandwidth_bps"] == cfg.bandwidth_bps  # the channel's
    for r in res.robots:
        assert r.config["bandwidth_bps"] == cfg.bandwidth_bps / 2  # each robot's share
        assert r.queries and all(x["arrival_s"] - x["sent_s"] == pytest.approx(transfer)
                                 for x in r.queries)


def test_every_label_updates_the_one_model_of_the_fleet(world, shared_run):
    cfg, res = shared_run
    model = res.robots[0].model
    assert all(r.model is model for r in res.robots)
    ref = BetaConcentration(model.k, *cfg.prior)
    answered = [q for q in res.queries if q["status"] == "answered"]
    assert len(answered) >= 2
    for q in answered:
        ref.update(np.asarray(q["z"]), q["label"])
    np.testing.assert_allclose(model.alpha, ref.alpha, rtol=1e-12)
    np.testing.assert_allclose(model.beta, ref.beta, rtol=1e-12)


def test_ebrm_fleet_query_is_valued_by_the_sum_over_robots(world):
    """The fleet's EBRM value of a query is at least the sum over robots of each one's EVoI
    of the chosen image (Eq. 6.4.23 on its own plans), so above any one robot's alone."""
    values = []

    class Probe(Fleet):
        def _team_pick(self, t, team, ctxs):
            pick = super()._team_pick(t, team, ctxs)
            if pick is not None:
                r, i, value, _ = pick
                z = ctxs[r.i].z[i]
                own = [o.selector.evoi(QueryContext(t, o._obs_z(), o.available.copy(),
                                                    o.model, o._valuation(t)), z)
                       for o in team]
                values.append((value, own))
            return pick

    f = Probe(world, _cfg(selector="ebrm"), FleetConfig(2, "labels"), np.random.default_rng(6))
    while f.step():
        pass
    assert len(values) >= 3
    for value, own in values:
        assert value >= sum(own) - 1e-9
    assert any(min(own) > 0 for _, own in values)  # both robots' plans value the labels


def test_plans_leave_out_the_cells_other_robots_will_cover(world):
    cfg = _cfg(selector="recent")
    for claim in (True, False):
        f = Fleet(world, cfg, FleetConfig(2, "all", claim_plans=claim),
                  np.random.default_rng(5))
        for _ in range(60):
            f.step()
        a, b = f.robots
        _, R = a.current_reward_map()
        c = b.planned_cells
        assert len(c)
        ahead = R[c[:, 0], c[:, 1]]
        if claim:
            assert np.all(ahead == 0)
        else:
            assert np.any(ahead > 0)


def test_strips_split_the_survey_into_disjoint_parts_that_cover_it(world):
    for n in (1, 2, 3, 5):
        for spec in survey_spec(world, _cfg()):
            rows, cols, arms = rect_cells(world, spec)
            parts = [rect_cells(world, spec, (i, n)) for i in range(n)]
            assert all(p[0] == rows and p[2] == arms for p in parts)
            got = np.concatenate([np.arange(p[1][0], p[1][1] + 1) for p in parts])
            assert np.array_equal(got, np.arange(cols[0], cols[1] + 1))
    with pytest.raises(ValueError, match="strip"):
        rect_cells(world, spec, (3, 3))


def test_fleet_baseline_robots_start_where_the_fleet_does_and_fly_their_strips(world):
    cfg = _cfg()
    fc = FleetConfig(3)
    f = Fleet(world, cfg, fc, np.random.default_rng(8))
    base = fleet_survey_baseline(world, cfg, fc, np.random.default_rng(8))
    assert [tuple(r.path[0]) for r in base.robots] == [r.start for r in f.robots]
    assert base.found == len(_target_cells(world, base))


def test_same_seed_same_fleet(world):
    cfg = _cfg(selector="ebrm")
    a = run_fleet(world, cfg, FleetConfig(2), np.random.default_rng(11))
    b = run_fleet(world, cfg, FleetConfig(2), np.random.default_rng(11))
    assert a.found_t == b.found_t
    assert all(np.array_equal(x.path, y.path) for x, y in zip(a.robots, b.robots, strict=True))


def test_a_fleet_flies_on_a_fixed_map_array(world):
    """An (R, C, k) array is a fixed map (an ndarray's `view` method must not make it look
    like fused per-robot sources): the world's own fractions fly the default fleet, and a map
    with the classes merged into fewer columns gives a model with that many beliefs."""
    cfg = _cfg(selector="ebrm")
    a = run_fleet(world, cfg, FleetConfig(2), np.random.default_rng(12))
    b = run_fleet(world, cfg, FleetConfig(2), np.random.default_rng(12),
                  semantic_map=np.array(world.fractions))
    assert a.found_t == b.found_t
    assert all(np.array_equal(x.path, y.path) for x, y in zip(a.robots, b.robots, strict=True))
    Z = world.fractions
    merged = np.stack([Z[..., :2].sum(-1), Z[..., 2:].sum(-1)], -1)
    c = run_fleet(world, cfg, FleetConfig(2), np.random.default_rng(12), semantic_map=merged)
    assert all(r.model.k == 2 for r in c.robots)


def test_bad_fleet_configurations_are_refused(world):
    with pytest.raises(ConfigError, match="n_robots"):
        FleetConfig(0)
    with pytest.raises(ConfigError, match="n_robots"):
        FleetConfig(2.5)
    with pytest.raises(ConfigError, match="sharing"):
        FleetConfig(2, "everything")
    with pytest.raises(ConfigError, match="search"):
        Fleet(world, _cfg(mission="sample"), FleetConfig(2), np.random.default_rng(0))
    with pytest.raises(ConfigError, match="first_query"):
        Fleet(world, _cfg(first_query="survey"), FleetConfig(2), np.random.default_rng(0))

    class Learned:
        k = 3

        def current(self):
            return np.zeros((*world.grid.shape, 3))

    with pytest.raises(ConfigError, match="fixed semantic map"):
        Fleet(world, _cfg(), FleetConfig(2), np.random.default_rng(0), semantic_map=Learned())


def test_fleet_experiment_rows_are_the_paired_means_of_its_missions(tmp_path):
    import csv
    import json

    from reefscout.experiments.fleet import fleet_cells, run_fleet_experiment

    cells = fleet_cells(("small",), (1, 2), ("none", "all"), ("recent",), (6600.0,),
                        duration_s=300.0)
    assert [(c.n_robots, c.sharing) for c in cells] == [(1, "all"), (2, "none"), (2, "all")]
    out = run_fleet_experiment(tmp_path / "f", cells=cells, missions=4, seed=2, chunk=3,
                               world_seed=4)
    rows = list(csv.DictReader((out / "results.csv").open()))
    per = list(csv.DictReader((out / "missions.csv").open()))
    assert len(rows) == 3 and len(per) == 12 and all(int(r["missions"]) == 4 for r in rows)
    by = {(int(m["robots"]), m["sharing"]): [] for m in per}
    for m in per:
        by[int(m["robots"]), m["sharing"]].append((int(m["targets"]), int(m["survey_targets"])))
    for r in rows:
        a, b = np.array(by[int(r["robots"]), r["sharing"]]).T
        assert float(r["increase_pct"]) == pytest.approx(100 * (a.mean() - b.mean()) / b.mean())
    none, shared = (np.array(by[2, s]) for s in ("none", "all"))
    assert np.array_equal(none[:, 1], shared[:, 1])  # the same survey: same start cells
    diff = 100 * (shared[:, 0] - none[:, 0]) / none[:, 1].mean()
    half = 1.959964 * diff.std(ddof=1) / 2
    assert rows[2]["vs_independent"] == f"{diff.mean():+.1f} +- {half:.1f}"
    assert rows[1]["vs_independent"] == ""
    # a fleet of one on the split-free survey is the single-robot table's mission
    solo = [run_mission(generate_world("small", 4), cells[0].configs()[0],
                        np.random.default_rng(np.random.SeedSequence(2, spawn_key=(i,)))).found
            for i in range(4)]
    assert solo == [a for a, _ in by[1, "all"]]
    assert json.loads((out / "meta.json").read_text())["seed"] == 2
    assert (out / "figures" / "fleet_gain.png").stat().st_size > 0


def test_fleet_cli_run_writes_a_report_and_refuses_bad_input(tmp_path):
    import json

    from typer.testing import CliRunner

    from reefscout.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["fleet", "run", "--world", "small", "--world-seed", "4",
                            "--robots", "2", "--duration-s", "300", "--selector", "recent",
                            "-o", str(tmp_path / "run")])
    assert r.exit_code == 0, r.output
    log = json.loads((tmp_path / "run" / "log.json").read_text())
    assert len(log["robots"]) == 2 and log["found"] == len(log["found_t_s"])
    assert log["fleet"]["sharing"] == "all" and (tmp_path / "run" / "fleet.png").exists()
    r = runner.invoke(app, ["fleet", "run", "--world", "small", "--world-seed", "4",
                            "--robots", "2", "--duration-s", "300", "--no-claims",
                            "--no-split-survey", "-o", str(tmp_path / "abl")])
    assert r.exit_code == 0, r.output
    fleet = json.loads((tmp_path / "abl" / "log.json").read_text())["fleet"]
    assert fleet["claim_plans"] is False and fleet["split_survey"] is False
    r = runner.invoke(app, ["fleet", "run", "--robots", "0", "-o", str(tmp_path / "x")])
    assert isinstance(r.exception, ConfigError) and "n_robots" in str(r.exception)
    r = runner.invoke(app, ["fleet", "reproduce", "--sharing", "some", "-o",
                            str(tmp_path / "y")])
    assert isinstance(r.exception, InputError) and "sharing" in str(r.exception)
    r = runner.invoke(app, ["fleet", "reproduce", "--bandwidths-kbps", "3.3,x", "-o",
                            str(tmp_path / "y")])
    assert isinstance(r.exception, InputError) and "bandwidths" in str(r.exception)
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


@pytest.mark.parametrize("selector", ["ebrm", "recent"])
def test_a_crowded_fleet_sends_only_its_robots_own_images(world, selector):
    """Eight robots on a 24 x 20 cell site: some see nothing first (every cell they enter
    another robot saw), so they have no image of their own to offer; the fleet carries on
    and sends each query from the robot that took the image, finding every target there is."""
    cfg = _cfg(selector=selector, duration_s=300.0)
    f = Fleet(world, cfg, FleetConfig(8, "all"), np.random.default_rng(0))
    while f.step():
        pass
    res = f.result()
    assert res.found == int(_truth(world).sum())
    for r in f.robots:
        own = set(r.obs_cells)
        assert all(q["cell"] in own for q in r.queries)


@pytest.mark.parametrize("selector", ["ebrm", "recent"])
def test_a_robot_without_images_of_its_own_leaves_the_query_to_the_others(world, selector):
    """A robot whose every cell another robot saw first has no image to offer (its list of
    observations is empty); the fleet's choice goes on without it."""
    f = Fleet(world, _cfg(selector=selector, image_features=False), FleetConfig(2, "all"),
              np.random.default_rng(0))
    a, b = f.robots
    for _ in range(40):
        f.step()
    while not a.link.idle(a.t):
        f.step()
    b.obs_cells.clear()
    b._avail[:] = False
    f._query(a.t, a)
    assert a.queries and a.queries[-1]["sent_s"] == a.t


def _flood(mask, start):
    """The 8-connected piece of ``mask`` holding ``start``, by breadth-first search."""
    seen, todo = {start}, [start]
    while todo:
        i, j = todo.pop()
        for di, dj in itertools.product((-1, 0, 1), repeat=2):
            c = (i + di, j + dj)
            if (0 <= c[0] < mask.shape[0] and 0 <= c[1] < mask.shape[1] and mask[c]
                    and c not in seen):
                seen.add(c)
                todo.append(c)
    out = np.zeros_like(mask)
    out[tuple(np.array(sorted(seen)).T)] = True
    return out


@pytest.mark.parametrize("sharing", ["all", "labels"])
def test_with_one_map_a_robot_plans_only_in_the_piece_of_the_area_it_can_reach(world, sharing):
    """Two seen patches far apart, robot 0 in the west one: with a shared map its area of
    operations X'_n is the west patch grown by the lengthscale (as found by a flood fill),
    not the east one it cannot fly to; with its own map it is the whole grown area."""
    f = Fleet(world, _cfg(), FleetConfig(2, sharing), np.random.default_rng(5))
    r = f.robots[0]
    r.visited[:] = False
    r.visited[8:11, 1:3] = True
    r.visited[8:11, 20:23] = True
    r.pos = (9, 2)
    grown = dilate(r.visited, r.r_cells)
    assert grown[:, 1].any() and grown[:, 21].any() and not grown[:, 11].any()
    expect = _flood(grown, r.pos) if sharing == "all" else grown
    assert np.array_equal(r.area_of_operations(), expect)
    assert expect[9, 21] == (sharing == "labels")


class _SlowSupervisor:
    """Answers each delivered fleet query ``delay`` s after delivery, from the ground truth,
    and 'unsure' for every third; records what it was handed."""

    def __init__(self, targets, delay=40.0):
        self.targets, self.delay, self.waiting, self.delivered = targets, delay, [], []

    def deliver(self, q):
        self.delivered.append(q["id"])
        self.waiting.append((q["delivered_s"] + self.delay, q["id"], tuple(q["cell"])))

    def answers(self, t):
        out = [(gid, None if gid % 3 == 2 else float(self.targets[c]))
               for due, gid, c in self.waiting if due <= t]
        self.waiting = [w for w in self.waiting if w[0] > t]
        return out


@pytest.mark.parametrize("sharing", ["all", "labels", "none"])
def test_a_fleet_takes_a_supervisor_and_tells_its_observer_everything(world, sharing):
    """The fleet's own supervisor answers by fleet query id, late and sometimes unsure; the
    observer sees every query (as the result records it), delivery, label and plan, each with
    its robot; the live count of targets is the result's."""
    cfg = _cfg(selector="ebrm", duration_s=700.0)
    events, sup = [], _SlowSupervisor(world.targets)
    f = Fleet(world, cfg, FleetConfig(3, sharing), np.random.default_rng(4), supervisor=sup,
              observer=events.append)
    n_live = []
    while f.step():
        n_live.append(f.n_found())
    res = f.result()
    assert f.done and f.t == max(r.times[-1] for r in res.robots)
    assert n_live[-1] == f.n_found() == res.found and n_live == sorted(n_live)
    kinds = {k: [e for e in events if e["type"] == k] for k in ("query", "delivered", "label",
                                                               "plan")}
    assert [e["id"] for e in kinds["query"]] == list(range(len(res.queries))) != []
    for e, q in zip(kinds["query"], res.queries, strict=True):
        assert (e["robot"], e["cell"], e["sent_s"]) == (q["robot"], q["cell"], q["sent_s"])
    assert [e["id"] for e in kinds["delivered"]] == sup.delivered
    assert all(res.queries[e["id"]]["status"] != "in flight" for e in kinds["delivered"])
    for e in kinds["label"]:
        q = res.queries[e["id"]]
        assert e["robot"] == q["robot"] and e["t"] >= q["delivered_s"] + sup.delay
        assert (e["label"] is None) == (e["id"] % 3 == 2) == (q["status"] == "unsure")
        assert e["label"] in (None, float(world.targets[tuple(q["cell"])]))
    assert len(kinds["label"]) >= 3
    for i, r in enumerate(res.robots):
        assert sum(e["robot"] == i for e in kinds["plan"]) == len(r.plans)


def test_a_fleet_takes_a_plain_answer_function_as_its_supervisor(world):
    """As a single mission does: ``supervisor(cell) -> 0/1`` answers every query at once."""
    contrary = run_fleet(world, _cfg(selector="recent"), FleetConfig(2, "labels"),
                         np.random.default_rng(6),
                         supervisor=lambda cell: 1.0 - float(world.targets[cell]))
    answered = [q for q in contrary.queries if q["status"] == "answered"]
    assert len(answered) >= 3
    assert all(q["label"] == 1.0 - world.targets[tuple(q["cell"])] for q in answered)
    assert all(q["label_s"] >= q["delivered_s"] for q in answered)


class _Silent:
    """A supervisor who never answers (a person away from the page)."""

    def deliver(self, query):
        pass

    def answers(self, t):
        return []


def test_a_robot_whose_mission_is_over_is_not_valued_by_the_team(monkeypatch):
    """Fleet EBRM sums a label's value over the robots holding the model; a robot that has
    finished can fly no plan the label would change, so it gets no valuation (before, each
    idle-link decision valued it as if it flew the rest of the mission).  Unanswered, the
    small site is flown out by some robots long before the others."""
    from reefscout.fleet import mission as fleet_mission

    valued = []
    orig = fleet_mission._Robot._valuation

    def spy(self, t):
        valued.append((t, self.i, self.done))
        return orig(self, t)

    monkeypatch.setattr(fleet_mission._Robot, "_valuation", spy)
    cfg = MissionConfig(duration_s=600, reward="beta", bandwidth_bps=13_200.0)
    f = Fleet(generate_world("small", 2023), cfg, FleetConfig(3, "all"),
              np.random.default_rng(0), supervisor=_Silent())
    done_at = {}
    while f.step():
        for r in f.robots:
            if r.done:
                done_at.setdefault(r.i, f.t)
    assert done_at and min(done_at.values()) < f.t - 100  # one finished well before the end
    assert {i for _, i, _ in valued} == {0, 1, 2}  # all were valued while they flew
    assert not any(done for _, _, done in valued)
    late = [(t, i) for t, i, _ in valued if i in done_at and t > done_at[i]]
    assert late == []
    assert any(t > min(done_at.values()) for t, _, _ in valued)  # decisions went on
