"""``kill -9`` at seeded random points of a 3-robot mission answered over HTTP: after every
restart no acknowledged label is lost and no query is without its images, and the mission
finally flown is the one its stored answers replay offline (same queries, same plans).  The
server checkpoints every second of flying, so most lives resume from a checkpoint written by
the life before (a kill during a write leaves the one before it: one statement replaces it).
``make test`` kills a told-habitats fleet twice; ``make test-all`` a learned-topic fleet 20
times."""

import threading
import time

import httpx
import numpy as np
import pytest

from reefscout.explore.mission import MissionConfig
from reefscout.fleet import Fleet, FleetConfig
from reefscout.supervisor.live import HumanSupervisor, learned_semantics
from reefscout.supervisor.store import Store
from reefscout.world.reef import generate_world

from .test_supervisor import Server, _free_port, get, post

LABELS = ("interesting", "not", "unsure")
VALUE = {"interesting": 1.0, "not": 0.0, "unsure": None}


class Answerer:
    """Answers every delivered query (label by index) until stopped; keeps what the server
    acknowledged with 200."""

    def __init__(self, url: str, acked: dict):
        self.url, self.acked = url, acked
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            try:
                for q in get(f"{self.url}/api/missions/1/queries", timeout=5).json():
                    if q["status"] == "delivered":
                        lab = LABELS[q["idx"] % 3]
                        r = post(f"{self.url}/api/missions/1/queries/{q['idx']}/answer",
                                 json={"label": lab, "who": "crash-test"}, timeout=5)
                        if r.status_code == 200:
                            self.acked[q["idx"]] = lab
            except (httpx.HTTPError, ValueError):
                pass  # the server is down (killed) or coming up
            time.sleep(0.03)

    def close(self):
        self.stop.set()
        self.thread.join(10)


def _check_store(db, acked: dict) -> int:
    """No acknowledged label lost, no query without its images; returns the query count."""
    store = Store(db)
    try:
        qs = {q["idx"]: q for q in store.queries(1)}
        for idx, lab in acked.items():
            q = qs[idx]
            got = None if q["unsure"] else q["label"]
            assert q["status"] in ("answered", "unsure") and got == VALUE[lab], (idx, q)
        for idx in qs:
            assert store.has_images(1, idx), f"query {idx} has no image"
        return len(qs)
    finally:
        store.close()


def _crash_run(tmp_path, *, semantics: str, kills: int, duration_s: float, seed: int,
               speed: str, reward: str = MissionConfig.reward, checkpoint_s: str = "1"):
    db, port = tmp_path / "s.sqlite", _free_port()
    world_seed, mission_seed, fc = 2023, 7, FleetConfig(3, "all")
    cfg = MissionConfig(duration_s=duration_s, bandwidth_bps=13_200.0, reward=reward)
    from dataclasses import asdict

    config = asdict(cfg) | {"fleet": asdict(fc)}
    if semantics == "learned":
        config["semantics"] = "learned"
    store = Store(db)
    store.add_mission("crash", "small", world_seed, mission_seed, config)
    store.close()

    rng = np.random.default_rng(seed)
    points = np.sort(rng.uniform(0.03, 0.97, kills)) * duration_s  # simulated seconds
    acked: dict[int, str] = {}
    args = ("--no-new-mission", "--speed", speed, "--checkpoint-s", checkpoint_s)
    killed = 0
    for point in points:
        if Store(db).mission(1)["status"] == "complete":
            break  # flown to its end before this point (a slow machine): nothing to kill
        srv = Server(db, port, *args)
        ans = Answerer(srv.url, acked)
        try:
            deadline = time.time() + 300
            while time.time() < deadline:
                try:
                    st = get(f"{srv.url}/api/missions/1/state", timeout=5).json()
                    status = get(f"{srv.url}/api/missions", timeout=5).json()[0]["status"]
                except (httpx.HTTPError, ValueError, KeyError, IndexError):
                    st, status = {}, None
                if st.get("t", 0) >= point or st.get("done") or status == "complete":
                    break
                time.sleep(0.02)
            else:
                raise AssertionError(f"the mission never reached t = {point:.0f} s")
        finally:
            srv.kill()  # kill -9, wherever it is: replaying, rendering, writing
            ans.close()
        killed += 1
        n = _check_store(db, acked)
        print(f"killed at t >= {point:.0f} s: {n} queries, {len(acked)} acknowledged labels, "
              "all there")

    assert killed >= min(kills, 2), f"only {killed} of {kills} kills before the mission ended"
    srv = Server(db, port, *args)  # the last life: fly to the end
    ans = Answerer(srv.url, acked)
    try:
        deadline = time.time() + 600
        while time.time() < deadline:
            row = get(f"{srv.url}/api/missions", timeout=5).json()[0]
            if row["status"] == "complete":
                break
            time.sleep(0.1)
        assert row["status"] == "complete"
    finally:
        ans.close()
        srv.kill()
    n = _check_store(db, acked)
    assert n >= 4 and len(acked) >= 3, (n, acked)
    # lives resumed from the checkpoints of the lives before them (the server logs each)
    log = db.with_suffix(".log").read_text()
    assert log.count("resumed from its checkpoint") >= max(1, killed // 2), log[-2000:]

    store = Store(db)
    world = generate_world("small", world_seed)
    source = learned_semantics(world, mission_seed, fc) if semantics == "learned" else None
    replay = Fleet(world, cfg, fc, np.random.default_rng(mission_seed),
                   supervisor=HumanSupervisor(store, 1, live_from=np.inf), semantic_map=source)
    while replay.step():
        pass
    res = replay.result()
    stored = store.queries(1)
    assert [(q["fleet_id"], q["robot"], tuple(q["cell"])) for q in res.queries] == \
        [(s["idx"], s["robot"], (s["cell_r"], s["cell_c"])) for s in stored]
    plans = sorted((round(p["t"], 6), r) for r, robot in enumerate(replay.robots)
                   for p in robot.plans)
    # each restart re-made the same plans at the same times: no extra rows
    assert sorted((round(p["sim_t"], 6), p["robot"]) for p in store.plans(1)) == plans
    assert store.mission(1)["found"] == res.found


def test_kill_9_at_random_points_of_a_fleet_loses_nothing(tmp_path):
    # a 3-robot fleet covers the small world in ~310 s: the kill points fall inside it; two
    # kills here (each a process start), twenty in the learned-fleet test of make test-all,
    # which flies the default learned prior (here the thesis' model: half the replay's cost)
    _crash_run(tmp_path, semantics="truth", kills=2, duration_s=300, seed=1, speed="100",
               reward="beta")


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_kill_9_at_20_random_points_of_a_learned_fleet_loses_nothing(tmp_path):
    _crash_run(tmp_path, semantics="learned", kills=20, duration_s=150, seed=2, speed="100")
