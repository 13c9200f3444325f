"""The supervisor's page and store with a fleet: one person answering several robots, a
restart mid-mission, databases from before fleets, and a real browser."""

import sqlite3
import time

import numpy as np
from typer.testing import CliRunner

from reefscout.errors import InputError
from reefscout.explore.mission import MissionConfig
from reefscout.fleet import Fleet, FleetConfig
from reefscout.supervisor.app import NewMission, Supervisor
from reefscout.supervisor.live import HumanSupervisor
from reefscout.supervisor.store import Store
from reefscout.world.reef import generate_world

from .test_supervisor import TOKEN, get, needs_chromium, supervisor_page

LABELS = (1, 0, None)  # by query id mod 3: interesting, not, unsure


def _answer_delivered(store: Store, mid: int) -> int:
    n = 0
    for q in store.queries(mid):
        if q["status"] == "delivered":
            n += store.answer(mid, q["idx"], LABELS[q["idx"] % 3], "script")
    return n


def answer_then_leave_one(sup: Supervisor, mid: int, n: int, t_min: float,
                          timeout: float = 60) -> int:
    """Answer delivered queries (:func:`_answer_delivered`) until ``n`` are answered and the
    mission is past ``t_min`` simulated seconds, then wait for the next query to be delivered
    and leave it unanswered; returns how many were answered."""
    lm, answered = sup.live[mid], 0
    deadline = time.time() + timeout
    while time.time() < deadline and not (answered >= n and lm.mission.t > t_min):
        answered += _answer_delivered(sup.store, mid)
        time.sleep(0.01)
    assert answered >= n, "no queries reached the supervisor"
    while time.time() < deadline and not any(q["status"] == "delivered"
                                             for q in sup.store.queries(mid)):
        time.sleep(0.01)
    return answered


def finish_answering(sup: Supervisor, mid: int, answer, timeout: float = 120) -> list:
    """Answer the delivered queries with ``answer(store, mid)`` until mission ``mid`` is over;
    returns its stored queries."""
    lm = sup.live[mid]
    deadline = time.time() + timeout
    while time.time() < deadline and not lm.mission.done:
        answer(sup.store, mid)
        time.sleep(0.01)
    assert lm.mission.done
    lm.thread.join(10)
    return sup.store.queries(mid)


def test_a_fleet_restarted_mid_mission_is_the_fleet_its_stamped_answers_replay(tmp_path):
    """Three robots, one person: answer as queries arrive, stop the server part way, answer
    one more while it is down, resume in a new server and finish.  Replaying the database's
    stamped answers offline flies the same three paths and the same queries: nothing the
    person said was lost or applied at another time, and every stored query names its robot."""
    db = tmp_path / "s.sqlite"
    # Most Recent: the robots take turns, so every robot's queries are in the replay
    spec = NewMission(world="small", bandwidth_kbps=13.2, duration_s=600, robots=3, seed=5,
                      selector="recent")
    a = Supervisor(db, token=TOKEN, speed=150, images=False)
    mid = a.create(spec)
    answered = answer_then_leave_one(a, mid, 3, 120)
    a.shutdown()
    row = Store(db).mission(mid)
    assert row["status"] == "running" and 0 < row["sim_t"] < 600

    b = Supervisor(db, token=TOKEN, speed=5000, images=False)
    down = _answer_delivered(b.store, mid)  # answered while no mission ran
    assert down == 1
    assert b.resume() == [mid]
    lm = b.live[mid]
    stored = finish_answering(b, mid, _answer_delivered)
    b.shutdown()

    store = Store(db)
    world = generate_world("small", spec.world_seed)
    cfg = MissionConfig(duration_s=600.0, bandwidth_bps=13_200.0, selector="recent")
    replay = Fleet(world, cfg, FleetConfig(3, "all"), np.random.default_rng(spec.seed),
                   supervisor=HumanSupervisor(store, mid, live_from=np.inf))
    while replay.step():
        pass
    for live_r, again in zip(lm.robots, replay.robots, strict=True):
        assert live_r.path_cells == again.path_cells
    res = replay.result()
    assert len(res.queries) == len(stored) == len(lm.mission.result().queries)
    for q, s in zip(res.queries, stored, strict=True):
        assert (s["idx"], s["robot"], (s["cell_r"], s["cell_c"])) == \
            (q["fleet_id"], q["robot"], tuple(q["cell"]))
        if s["labeller"] is not None:
            assert (s["label"], bool(s["unsure"])) == (
                (None, True) if LABELS[s["idx"] % 3] is None else (LABELS[s["idx"] % 3], False))
    applied = [s for s in stored if s["label_sim_s"] is not None]
    assert len(applied) >= answered + down and {s["robot"] for s in stored} == {0, 1, 2}
    assert store.mission(mid)["found"] == res.found


OLD_SCHEMA = """
CREATE TABLE missions (id INTEGER PRIMARY KEY, name TEXT NOT NULL, world TEXT NOT NULL,
    world_seed INTEGER NOT NULL, seed INTEGER NOT NULL, config TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'running', sim_t REAL NOT NULL DEFAULT 0,
    found INTEGER NOT NULL DEFAULT 0, created REAL NOT NULL);
CREATE TABLE queries (mission_id INTEGER NOT NULL REFERENCES missions(id), idx INTEGER NOT NULL,
    sent_s REAL NOT NULL, arrival_s REAL NOT NULL, cell_r INTEGER NOT NULL,
    cell_c INTEGER NOT NULL, z TEXT NOT NULL, value REAL, status TEXT NOT NULL, image BLOB,
    corrected BLOB, label REAL, unsure INTEGER NOT NULL DEFAULT 0, labeller TEXT,
    answered_at REAL, label_sim_s REAL, PRIMARY KEY (mission_id, idx));
CREATE TABLE plans (mission_id INTEGER NOT NULL REFERENCES missions(id), sim_t REAL NOT NULL,
    n_hotspots INTEGER NOT NULL, threshold REAL NOT NULL, cells TEXT NOT NULL,
    PRIMARY KEY (mission_id, sim_t));
INSERT INTO missions VALUES (1, 'old', 'small', 2023, 0, '{}', 'complete', 600, 7, 0);
INSERT INTO queries VALUES (1, 0, 1, 31, 2, 3, '[1.0]', 0.5, 'answered', x'ffd8', NULL, 1.0, 0,
    'alice', 0, 40.0);
INSERT INTO plans VALUES (1, 40.0, 2, 0.25, '[[2, 3]]');
"""


def test_a_database_from_before_fleets_is_upgraded_in_place_and_loses_nothing(tmp_path):
    db = tmp_path / "old.sqlite"
    con = sqlite3.connect(db)
    con.executescript(OLD_SCHEMA)
    con.close()
    store = Store(db)
    (q,) = store.queries(1)
    assert (q["label"], q["labeller"], q["label_sim_s"], q["robot"]) == (1.0, "alice", 40.0, 0)
    assert store.query_image(1, 0, "raw") == b"\xff\xd8"
    assert store.plans(1) == [{"sim_t": 40.0, "n_hotspots": 2, "threshold": 0.25, "robot": 0}]
    store.add_plan(1, 40.0, 1, 0.5, [], robot=2)  # two robots planning at one time: both kept
    store.add_plan(1, 40.0, 9, 0.9, [], robot=2)  # a replay's repeat: kept once
    assert [(p["robot"], p["n_hotspots"]) for p in store.plans(1)] == [(0, 2), (2, 1)]
    store.close()
    assert [p["robot"] for p in Store(db).plans(1)] == [0, 2]  # opening again is a no-op


def test_serve_rejects_an_impossible_fleet_before_starting(tmp_path):
    from reefscout.cli import app

    runner = CliRunner()
    for args, what in ((["--robots", "9"], "--robots"), (["--robots", "0"], "--robots"),
                       (["--robots", "2", "--sharing", "none"], "--sharing"),
                       (["--world", "atlantis"], "--world"),
                       (["--reward", "flat"], "--reward"),
                       (["--duration-s", "-5"], "--duration-s"),
                       (["--duration-s", "nan"], "--duration-s")):
        r = runner.invoke(app, ["serve", "--db", str(tmp_path / "s.sqlite"), *args])
        assert isinstance(r.exception, InputError) and what in str(r.exception), r.output
    assert not (tmp_path / "s.sqlite").exists()


@needs_chromium
def test_browser_shows_the_fleet_and_answers_a_robots_query(tmp_path):
    # the thesis' model: the page's part is the subject, and its decisions are ~5x cheaper
    # than the learned prior's on this small site; 600 s: the mission ends within the wait
    with supervisor_page(tmp_path / "s.sqlite", "--robots", "3", "--reward", "beta",
                         "--duration-s", "600") as (srv, page):
        page.wait_for_selector(".card .robot", timeout=60_000)
        assert page.inner_text("#robots") == "3 robots, sharing labels and map"
        assert "3 robots" in page.inner_text("#mission-select")
        card = page.locator(".card").first
        idx, robot = int(card.get_attribute("data-idx")), int(card.locator(".robot")
                                                              .inner_text())
        page.click(".answer-not")
        page.wait_for_function(f"!document.querySelector('.card[data-idx=\"{idx}\"]')",
                               timeout=30_000)
        q = next(q for q in get(f"{srv.url}/api/missions/1/queries").json()
                 if q["idx"] == idx)
        assert (q["robot"], q["label"], q["labeller"]) == (robot, 0.0, "browser")
        st = get(f"{srv.url}/api/missions/1/state").json()
        assert len(st["robots"]) == 3 and st["fleet"]["sharing"] == "all"
        page.wait_for_function("document.getElementById('history').rows.length > 0",
                               timeout=30_000)
        row = page.locator("#history tr").last.inner_text().split("\t")
        assert row[:2] == [str(idx), str(robot)]
        # the mission ends (the small site is soon flown): the page and its list say so
        page.wait_for_function("document.getElementById('link-status').textContent"
                               ".includes('mission over')", timeout=90_000)
        page.wait_for_function("document.getElementById('mission-select').textContent"
                               ".includes('complete')", timeout=30_000)
        page.screenshot(path=str(tmp_path / "fleet.png"))
        assert (tmp_path / "fleet.png").stat().st_size > 20_000


def _flown(store: Store, mid: int, cfg: MissionConfig, fc: FleetConfig, seed: int):
    """Mission ``mid`` flown offline from its stamped answers: (queries, plan rows)."""
    replay = Fleet(generate_world("small", 2023), cfg, fc, np.random.default_rng(seed),
                   supervisor=HumanSupervisor(store, mid, live_from=np.inf))
    while replay.step():
        pass
    queries = [(q["fleet_id"], q["robot"], tuple(q["cell"])) for q in replay.result().queries]
    plans = sorted((round(p["t"], 6), r) for r, robot in enumerate(replay.robots)
                   for p in robot.plans)
    return queries, plans


def test_a_process_that_died_past_its_persisted_time_re_flies_it_before_new_answers(tmp_path):
    """The server persists ``sim_t`` every half second of wall time, so a killed process has
    usually flown (stamped answers, stored plans and queries) past it.  The next process
    must re-fly all of that before it takes in an answer that was waiting: applied at the
    first time it replays to (what it did before), the answer landed before its query's own
    image had crossed the link, and the stored queries were not the ones the stamped answers
    fly (query 7's robot here)."""
    from dataclasses import asdict

    from reefscout.supervisor.live import LiveMission

    fc, cfg, seed = FleetConfig(3, "all"), MissionConfig(duration_s=300, bandwidth_bps=13_200.0), 7
    store = Store(tmp_path / "s.sqlite")
    mid = store.add_mission("lag", "small", 2023, seed, asdict(cfg) | {"fleet": asdict(fc)})
    first = LiveMission(store, mid, images=False).build()
    while first.mission.t < 180:  # persisted only up to 100 s
        _answer_delivered(store, mid)
        first._step()
        if first.mission.t < 100:
            store.update_mission(mid, sim_t=first.mission.t)
    while not any(q["status"] == "delivered" for q in store.queries(mid)):
        first._step()
    reached = first.mission.t
    waiting = next(q for q in store.queries(mid) if q["status"] == "delivered")
    assert store.answer(mid, waiting["idx"], 1, "script")  # then the process dies
    assert store.mission(mid)["sim_t"] < 100 < waiting["arrival_s"] <= reached

    second = LiveMission(store, mid, images=False).build()
    while second._step():
        _answer_delivered(store, mid)
    stamped = {q["idx"]: q["label_sim_s"] for q in store.queries(mid)}
    assert stamped[waiting["idx"]] > max(waiting["arrival_s"], 180)
    queries, plans = _flown(store, mid, cfg, fc, seed)
    assert queries == [(s["idx"], s["robot"], (s["cell_r"], s["cell_c"]))
                       for s in store.queries(mid)]
    assert plans == sorted((round(p["sim_t"], 6), p["robot"]) for p in store.plans(mid))


def test_a_replayed_answer_is_applied_at_its_exact_stamp_not_one_ulp_early(tmp_path):
    """A fleet's robots reach times 1 ulp apart (the same distance summed in another order):
    the crash test's flake was an answer stamped at the later of two such times and replayed
    at the earlier (a 1e-9 tolerance), one robot step before it had been applied."""
    store = Store(tmp_path / "s.sqlite")
    mid = store.add_mission("ulp", "small", 2023, 0, {})
    t = 215.8994949366117
    later = float(np.nextafter(t, np.inf))
    store.upsert_query(mid, {"id": 0, "sent_s": 0.0, "arrival_s": 30.3, "cell": (1, 2),
                             "z": [1.0], "value": 0.5, "status": "delivered"})
    assert store.answer(mid, 0, 1, "script")
    store.stamp_answer(mid, 0, later)
    sup = HumanSupervisor(store, mid, live_from=np.inf)
    assert sup.answers(t) == [] and sup.replaying
    assert sup.answers(later) == [(0, 1.0)] and not sup.replaying
