"""Supervisor missions whose robots learn their own topics (``semantics="learned"``): the
person answers a robot that sees the reef through its perception pipeline, and a restart
(from the checkpoint a stop writes) flies on to the robot its stamped answers replay."""

import time

import numpy as np
import pytest

from reefscout.explore.mission import Mission, MissionConfig
from reefscout.explore.pipeline import PerceptionPipeline
from reefscout.fleet import FusedSemantics
from reefscout.supervisor.app import NewMission, Supervisor
from reefscout.supervisor.live import HumanSupervisor, learned_semantics
from reefscout.supervisor.store import Store
from reefscout.world.reef import generate_world

from .test_supervisor import TOKEN
from .test_supervisor_fleet import finish_answering


def _answer_delivered(store: Store, mid: int) -> int:
    n = 0
    for q in store.queries(mid):
        if q["status"] == "delivered":
            n += store.answer(mid, q["idx"], q["idx"] % 2, "script")  # not, interesting, ...
    return n


@pytest.mark.slow  # over 30 s: make test-all
def test_a_learned_mission_restarted_mid_way_replays_to_the_same_robot(tmp_path):
    db = tmp_path / "s.sqlite"
    spec = NewMission(world="small", bandwidth_kbps=13.2, duration_s=500, seed=3,
                      semantics="learned")
    a = Supervisor(db, token=TOKEN, speed=300, images=False)
    mid = a.create(spec)
    lm = a.live[mid]
    assert isinstance(lm.mission.source, PerceptionPipeline)
    deadline, answered = time.time() + 120, 0
    while time.time() < deadline and not (answered >= 2 and lm.mission.t > 150):
        answered += _answer_delivered(a.store, mid)
        time.sleep(0.02)
    assert answered >= 2, "no queries reached the supervisor"
    st = lm.state()
    assert st["semantics"] == "learned"
    # the robot's map is learned only where it has been; the page's semantic layer (that map
    # extrapolated) names only topics its model has found
    Z = lm.mission.source.current()
    seen = Z.sum(-1) > 0
    assert 0 < seen.sum() < seen.size
    assert lm.layer("semantic").max() < Z.shape[-1]
    a.shutdown()

    b = Supervisor(db, token=TOKEN, speed=5000, images=False)
    assert b.resume() == [mid]
    lm = b.live[mid]
    stored = finish_answering(b, mid, _answer_delivered, timeout=240)
    # resumed from the checkpoint the stop wrote (pipelines and all), not re-flown
    assert lm.resumed_from is not None and lm.resumed_from > 150
    b.shutdown()

    # offline: the same seed, the same pipeline seeds, the stamped answers
    store = Store(db)
    world = generate_world("small", spec.world_seed)
    cfg = MissionConfig(duration_s=500.0, bandwidth_bps=13_200.0)
    replay = Mission(world, cfg, np.random.default_rng(spec.seed),
                     supervisor=HumanSupervisor(store, mid, live_from=np.inf),
                     semantic_map=learned_semantics(world, spec.seed, None))
    while replay.step():
        pass
    assert replay.path_cells == lm.mission.path_cells
    res = replay.result()
    assert [tuple(q["cell"]) for q in res.queries] == [(s["cell_r"], s["cell_c"])
                                                      for s in stored]
    assert sum(s["label_sim_s"] is not None for s in stored) >= answered
    np.testing.assert_allclose(replay.source.current(), lm.mission.source.current())


@pytest.mark.slow  # over 10 s: make test-all
def test_a_learned_fleet_flies_on_its_robots_fused_topics(tmp_path):
    sup = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=300, images=False)
    try:
        mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=300,
                                    robots=2, semantics="learned"))
        lm = sup.live[mid]
        fused = lm.mission.source
        assert isinstance(fused, FusedSemantics) and len(fused.sources) == 2
        assert all(isinstance(p, PerceptionPipeline) for p in fused.sources)
        deadline = time.time() + 120
        while time.time() < deadline and lm.mission.t < 100:
            time.sleep(0.05)
        assert lm.mission.t >= 100
        with lm.lock:
            # both robots have flown, and each pipeline has mapped the cells its robot saw
            for r, p in zip(lm.robots, fused.sources, strict=True):
                assert len(r.path_cells) > 1 and (p.current().sum(-1) > 0).any()
            st = lm.state()
        assert st["semantics"] == "learned" and len(st["robots"]) == 2
    finally:
        sup.shutdown()


def test_new_missions_refuse_unknown_semantics():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="semantics"):
        NewMission(semantics="psychic")
