"""Mission checkpoints (:mod:`reefscout.supervisor.mission_checkpoint`): a mission resumed from
its checkpoint is the mission its stamped answers replay from the start, bit for bit; a
checkpoint written by other code or damaged is ignored (the mission is re-flown, as without
checkpoints); the pickled renderer and topic model continue exactly as the originals.  The
kill -9 tests (``test_supervisor_crash.py``) resume from checkpoints written by the lives
before."""

import numpy as np
import pytest

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.explore.mission import Mission, MissionConfig
from reefscout.explore.pipeline import PerceptionPipeline
from reefscout.supervisor import mission_checkpoint as checkpoint
from reefscout.supervisor.app import NewMission, Supervisor
from reefscout.supervisor.live import CHECKPOINT_S, HumanSupervisor
from reefscout.supervisor.store import Store
from reefscout.world.reef import generate_world
from reefscout.world.render import Renderer

from .test_supervisor import TOKEN
from .test_supervisor_fleet import _answer_delivered, answer_then_leave_one, finish_answering

SPEC = NewMission(world="small", bandwidth_kbps=13.2, duration_s=500, seed=11, reward="beta",
                  selector="recent")


def _fly_part_way(db, t_stop: float) -> int:
    """Fly SPEC, answering, until ``t_stop`` simulated seconds; stop the server (which writes
    a checkpoint) leaving the next query delivered and unanswered; returns the mission id."""
    a = Supervisor(db, token=TOKEN, speed=400, images=False)
    mid = a.create(SPEC)
    answer_then_leave_one(a, mid, 2, t_stop)
    a.shutdown()
    return mid


def _replayed(store: Store, mid: int) -> Mission:
    """The mission its stored, stamped answers fly from the start (no checkpoint)."""
    world = generate_world("small", SPEC.world_seed)
    cfg = MissionConfig(duration_s=SPEC.duration_s, bandwidth_bps=13_200.0, reward="beta",
                        selector="recent")
    replay = Mission(world, cfg, np.random.default_rng(SPEC.seed),
                     supervisor=HumanSupervisor(store, mid, live_from=np.inf))
    while replay.step():
        pass
    return replay


@pytest.mark.parametrize("damage", ["intact", "other code", "damaged"])
def test_a_resumed_mission_is_the_one_its_answers_replay(tmp_path, damage):
    db = tmp_path / "s.sqlite"
    mid = _fly_part_way(db, 150)
    store = Store(db)
    ck = store.checkpoint(mid)
    t_stop = store.mission(mid)["sim_t"]
    assert ck is not None and ck["sim_t"] == t_stop > 150  # written by the stop
    assert ck["code"] == checkpoint.code_digest()
    assert ck["supervisor"]["consumed"] and ck["supervisor"]["delivered"]
    if damage == "other code":
        store._exec("UPDATE checkpoints SET code = 'x' WHERE mission_id = ?", (mid,))
    elif damage == "damaged":
        store._exec("UPDATE checkpoints SET data = ? WHERE mission_id = ?",
                    (ck["data"][: len(ck["data"]) // 2], mid))
    store.close()

    b = Supervisor(db, token=TOKEN, speed=5000, images=False)
    down = [q["idx"] for q in b.store.queries(mid) if q["status"] == "delivered"]
    assert _answer_delivered(b.store, mid) == len(down) == 1  # answered while it was down
    assert b.resume() == [mid]
    lm = b.live[mid]
    stored = finish_answering(b, mid, _answer_delivered)
    assert lm.resumed_from == (t_stop if damage == "intact" else None)
    b.shutdown()

    # the answer given while the server was down reached the robot (it was delivered before
    # the checkpoint), and every other answer was applied once, at its stamped time
    assert stored[down[0]]["label_sim_s"] > t_stop
    store = Store(db)
    replay = _replayed(store, mid)
    assert replay.path_cells == lm.mission.path_cells
    assert [tuple(q["cell"]) for q in replay.result().queries] == \
        [(s["cell_r"], s["cell_c"]) for s in stored]
    assert [p["t"] for p in replay.plans] == [p["t"] for p in lm.mission.plans]
    np.testing.assert_array_equal(replay.model.to_dict()["alpha"],
                                  lm.mission.model.to_dict()["alpha"])
    assert store.mission(mid)["found"] == len(replay.found_t)
    assert store.checkpoint(mid) is None  # a finished mission keeps none


def test_no_checkpoints_are_written_or_read_when_turned_off(tmp_path):
    db = tmp_path / "s.sqlite"
    a = Supervisor(db, token=TOKEN, speed=400, images=False, checkpoint_s=0)
    mid = a.create(SPEC)
    a.live[mid].mission  # noqa: B018 - built
    a.shutdown()
    assert Store(db).checkpoint(mid) is None


def test_checkpoint_intervals_are_checked_and_the_cli_default_is_the_librarys():
    import inspect

    from reefscout.cli.serve import serve
    from reefscout.errors import ConfigError

    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="checkpoint_s"):
            Supervisor(":memory:", checkpoint_s=bad)
    default = inspect.signature(serve).parameters["checkpoint_s"].default.default
    assert default == CHECKPOINT_S


def test_the_supervisor_state_resumes_what_was_consumed(tmp_path):
    store = Store(tmp_path / "s.sqlite")
    mid = store.add_mission("m", "small", 0, 0, {})
    for i in range(3):
        store.upsert_query(mid, {"id": i, "sent_s": i, "arrival_s": i + 1.0, "cell": (0, i),
                                 "z": [1.0], "value": 0.5, "status": "delivered"})
        store.answer(mid, i, i % 2, "t")
        store.stamp_answer(mid, i, 10.0 + i)
    sup = HumanSupervisor(store, mid)
    sup.deliver({"id": 0})
    assert sup.answers(10.5) == [(0, 0)]
    again = HumanSupervisor(store, mid, resume=sup.state())
    assert again.state() == sup.state() == {"consumed": [0], "delivered": [0]}
    assert [a["idx"] for a in again.replay] == [1, 2]
    assert again.answers(20.0) == [(1, 1), (2, 0)]


def test_a_pickled_renderer_renders_the_same_frames_and_is_small():
    world = generate_world("small", 4)
    r = Renderer(world, "coastal", CameraIntrinsics.from_fov(96, 72, 60.0))
    blob = checkpoint.dumps(r, {"world": world})
    assert len(blob) < 100_000  # what it is made from, not its 40 MB of tiles
    r2 = checkpoint.loads(blob, {"world": world})
    assert r2.world is world
    pose = Pose.look_down(5.0, 6.0, float(world.seafloor_z(np.array([[5.0, 6.0]]))[0]) + 2.5)
    a = r.render(pose, np.random.default_rng(1))
    b = r2.render(pose, np.random.default_rng(1))
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.range_m, b.range_m)


def test_a_pickled_pipeline_goes_on_exactly_as_the_original():
    """Calibrated DeepSeeColor, the topic model's words and the noise generator: all of it
    continues bit-identically after a round trip."""
    world = generate_world("small", 4)
    p = PerceptionPipeline(world, width=96, height=72, calibration_frames=2,
                           calibration_iters=10, refine_sweeps=2, keep_images=False,
                           rng=np.random.default_rng(3))
    cells = [(r, c) for r in (2, 3) for c in range(2, 8)]
    for i, cell in enumerate(cells[:6]):
        p.visit(cell, float(i))
    q = checkpoint.loads(checkpoint.dumps(p, {"world": world}), {"world": world})
    assert q.topics.n_words == p.topics.n_words > 0 and len(q.topics.word) == len(p.topics.word)
    for i, cell in enumerate(cells[6:], 6):
        p.visit(cell, float(i))
        q.visit(cell, float(i))
    np.testing.assert_array_equal(p.current(), q.current())
    np.testing.assert_array_equal(p.topics.nkw, q.topics.nkw)
    np.testing.assert_array_equal(p.topics.z, q.topics.z)


def test_a_checkpoint_names_the_servers_objects_and_refuses_unknown_names():
    world, other = object(), object()
    blob = checkpoint.dumps({"w": world, "x": [1, 2]}, {"world": world})
    out = checkpoint.loads(blob, {"world": other})
    assert out["w"] is other and out["x"] == [1, 2]
    with pytest.raises(checkpoint.CheckpointError, match="'world'"):
        checkpoint.loads(blob, {})
    with pytest.raises(checkpoint.CheckpointError, match="cannot be read"):
        checkpoint.loads(blob[:-10], {"world": other})
    with pytest.raises(checkpoint.CheckpointError, match="cannot be pickled"):
        checkpoint.dumps(lambda: None, {})


def test_a_mission_that_is_slow_to_pickle_is_checkpointed_less_often(tmp_path):
    """Checkpoints hold the mission thread at most ~1/CHECKPOINT_COST_FACTOR of its time: one
    whose pickling took 1 s waits 20 s for the next, whatever checkpoint_s says."""
    from reefscout.supervisor.live import CHECKPOINT_COST_FACTOR, LiveMission

    store = Store(tmp_path / "s.sqlite")
    mid = store.add_mission("m", "small", 0, 0, {})
    lm = LiveMission(store, mid, checkpoint_s=2.0)
    t0 = lm._last_checkpoint
    assert not lm.checkpoint_due(t0 + 1.9) and lm.checkpoint_due(t0 + 2.0)
    lm._pickle_s = 1.0
    assert not lm.checkpoint_due(t0 + CHECKPOINT_COST_FACTOR - 0.1)
    assert lm.checkpoint_due(t0 + CHECKPOINT_COST_FACTOR)
    assert not LiveMission(store, mid, checkpoint_s=0).checkpoint_due(t0 + 1e9)
