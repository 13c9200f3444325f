"""Missions whose supervisor is a person: the simulated robot runs in (scaled) real time in a
thread; its queries appear on the web page when their image has crossed the acoustic link, and
the person's answers reach the robot at the simulated time they are read.

Persistence and resumption: every query is written to the
:class:`~reefscout.supervisor.store.Store` together with its rendered images, in one statement,
as it happens (so no query is ever without its image); answers and plans likewise, and each
applied answer is stamped with the simulated time it took effect.  A mission is deterministic
given its configuration, seed and those stamped answers, so after a restart (even ``kill -9``)
it is rebuilt by replaying them at full speed up to the last persisted simulated time, then
continues live; answers given while the server was down, or not yet applied, are applied on
resumption.  No label is lost, and a query stored by an older version without its image gets
one when the mission resumes.  The replay starts from the mission's latest checkpoint (the mission
pickled every :data:`CHECKPOINT_S` wall seconds:
:mod:`reefscout.supervisor.mission_checkpoint`) when the code that wrote it is the code
running, and from the start otherwise; either way the mission flown is the same.

The replay runs on the mission's thread, taking the mission lock one step at a time; readers
never wait for it: :meth:`LiveMission.state_json` serves a snapshot the mission thread
publishes every :data:`SNAPSHOT_S` wall seconds (marked ``resuming``, with its progress,
during a replay), and :meth:`LiveMission.layer` a cached map when the lock is busy.

A mission whose configuration holds a ``fleet`` (:class:`~reefscout.fleet.FleetConfig` fields)
is several robots answered by the one person: their queries share one numbering (the fleet's)
and each records the robot that sent it.  With ``"semantics": "learned"`` the robots see the
reef through their perception pipelines (rendered frames, DeepSeeColor, the online topic model;
a fleet's topics fused by CLEAR) instead of being told its habitat classes; the pipelines are
seeded from the mission's seed, so a restart replays them too.  With ``"semantics": "map"`` they
fly on the topics of a surveyed semantic map (its path, ``"semantic_map"``, is stored with the
mission and read again on a restart).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque

import numpy as np

from ..explore.mission import Mission, MissionConfig
from ..explore.simulate import make_mission
from ..fleet import Fleet, FleetConfig
from ..world.files import load_world
from ..world.reef import generate_world
from .store import Store

__all__ = ["Busy", "HumanSupervisor", "LiveMission"]

log = logging.getLogger(__name__)

#: wall seconds between the state snapshots a mission thread publishes for readers
SNAPSHOT_S = 0.2

#: wall seconds of flying between two checkpoints of a mission (a learned 3-robot fleet's
#: is 2-5 MB; pickling it holds the mission ~0.1 s, and a writer thread stores it)
CHECKPOINT_S = 10.0

#: a mission whose pickling takes longer (a large site's maps) is checkpointed less often:
#: at least this many times its last pickling time apart, so that checkpoints hold the
#: mission thread at most ~5 % of its time
CHECKPOINT_COST_FACTOR = 20.0

#: pixels per DeepSeeColor update of a query image.  4096 instead of the library's 16384:
#: 2.2x less CPU (0.084 s against 0.187 s an image of 20 iterations), and no worse on 48 query
#: images of worlds 101-103, the ones this was chosen on (median angular error against the
#: true colour 9.1 against 9.6 degrees, MAE 0.114 against 0.115; scripts/query_image_dsc.py)
QUERY_DSC_SAMPLES = 4096

#: DeepSeeColor iterations on a mission's first query image, and on each later one (warm
#: started).  5 after the first: 2.2x less CPU than 20 each (0.039 s against 0.086 s), and on
#: worlds 104-106 (fresh after the choice was made on 101-103) 7.5 against 10.0 degrees, MAE
#: 0.092 against 0.118 (scripts/query_image_dsc.py)
QUERY_DSC_ITERS = (20, 5)


class Busy(RuntimeError):
    """A view that needs the mission lock could not get it in time (the mission is replaying
    or stepping) and has nothing cached yet; ask again shortly."""


class HumanSupervisor:
    """The supervisor protocol of :class:`~reefscout.explore.mission.Mission`, backed by the
    store: first the answers already applied before a restart (at their stamped times), then
    live answers from the page, stamped with the simulated time they are applied.

    A live answer is taken in only after its query was delivered in this simulation and
    strictly after ``live_from`` (default: :meth:`Store.last_event_s
    <reefscout.supervisor.store.Store.last_event_s>`, the latest time anything of the
    mission was stored at), so a resumed mission re-flies what its previous process stored
    before it hears anything new.  Answers taken in at one time are applied in query order,
    the order :meth:`~reefscout.supervisor.store.Store.applied_answers` replays them in.

    ``resume``: the :meth:`state` saved with a checkpoint, for a mission loaded from it: the
    answers it had applied are not replayed again, and the queries it had delivered stay
    delivered."""

    def __init__(self, store: Store, mid: int, live_from: float | None = None,
                 resume: dict | None = None):
        self.store, self.mid = store, mid
        #: the queries whose answers the mission has applied
        self.consumed: set[int] = set(resume["consumed"]) if resume else set()
        self.replay = deque(a for a in store.applied_answers(mid)
                            if a["idx"] not in self.consumed)
        self.live_from = store.last_event_s(mid) if live_from is None else float(live_from)
        self._delivered: set[int] = set(resume["delivered"]) if resume else set()

    def state(self) -> dict:
        """What a checkpoint keeps of this supervisor (JSON): the queries delivered and those
        whose answers were applied."""
        return {"consumed": sorted(self.consumed), "delivered": sorted(self._delivered)}

    @property
    def replaying(self) -> bool:
        return bool(self.replay)

    def deliver(self, query: dict) -> None:
        # the live mission's observer marks the query delivered in the store
        self._delivered.add(int(query["id"]))

    def answers(self, t: float) -> list:
        out = []
        # exact: a stamp is the float ``t`` it was applied at (SQLite keeps doubles), and a
        # fleet's robots reach times 1 ulp apart, so a tolerance pops it one call early
        while self.replay and self.replay[0]["label_sim_s"] <= t:
            out.append(self.replay.popleft())
        if not self.replay and t > self.live_from:
            for a in self.store.unapplied_answers(self.mid):
                if a["idx"] in self._delivered:
                    self.store.stamp_answer(self.mid, a["idx"], t)
                    out.append(a)
        out.sort(key=lambda a: a["idx"])
        self.consumed.update(a["idx"] for a in out)
        return [(a["idx"], None if a["unsure"] else a["label"]) for a in out]


def learned_semantics(world, seed: int, fleet_cfg: FleetConfig | None):
    """The semantic source of a ``learned`` mission: one
    :class:`~reefscout.explore.pipeline.PerceptionPipeline` (seeded ``[seed, 1]``, as
    ``mission reproduce pipeline`` seeds it), or for a fleet one per robot (``[seed, 4099, r]``)
    fused by CLEAR (:class:`~reefscout.fleet.FusedSemantics`)."""
    from ..explore.pipeline import PerceptionPipeline
    from ..fleet import FusedSemantics

    if fleet_cfg is None:
        return PerceptionPipeline(world, keep_images=False, rng=np.random.default_rng([seed, 1]))
    return FusedSemantics([PerceptionPipeline(world, keep_images=False,
                                              rng=np.random.default_rng([seed, 4099, r]))
                           for r in range(fleet_cfg.n_robots)])


class LiveMission:
    """One mission run by a thread at ``speed`` simulated seconds per wall second.

    Construction only reads and checks the stored configuration; the world, the robots and
    their perception pipelines (seconds of CPU for a learned fleet) are built by
    :meth:`build`, which :meth:`start` runs on the mission's thread unless it was called
    first.  Until then readers get a ``starting`` snapshot, and :attr:`mission` waits.

    ``checkpoint_s``: wall seconds of flying between checkpoints (:data:`CHECKPOINT_S`;
    ``None`` or 0: none written or read).  A mission flown with ``parts`` (a user's own robot
    parts, which the checkpoint's code digest does not cover) has none."""

    def __init__(self, store: Store, mid: int, *, speed: float = 20.0, images: bool = True,
                 parts=None, foxglove=None, checkpoint_s: float | None = CHECKPOINT_S):
        row = store.mission(mid)
        self.foxglove = foxglove  # a FoxgloveLog to show the mission on, or None
        self._fox = None
        self._n_steps = 0
        self.parts = parts  # callable(cfg) -> the robots' parts, or None (cfg's own)
        self.checkpoint_s = float(checkpoint_s or 0) if parts is None else 0.0
        self._last_checkpoint = time.monotonic()
        #: the simulated time of the checkpoint this mission was loaded from (None: built)
        self.resumed_from: float | None = None
        self._observer = self._on_event  # one object: checkpoints name it
        self._writer: threading.Thread | None = None  # the checkpoint being stored
        self._pickle_s = 0.0  # how long the last checkpoint's pickling held the mission
        if row is None:
            raise KeyError(f"no mission {mid}")
        self.store, self.mid, self.speed = store, mid, float(speed)
        self.row = row
        conf = dict(row["config"])
        self._world_dir = conf.pop("world_dir", None)
        self._world = None  # made by load_world
        fleet = conf.pop("fleet", None)
        self.semantics = conf.pop("semantics", "truth")
        self._map_path = conf.pop("semantic_map", None)
        self._map = None  # (R, C, K) topic mixtures of a "map" mission, read by load_world
        self.cfg = MissionConfig(**{k: tuple(v) if isinstance(v, list) else v
                                    for k, v in conf.items()})
        self.fleet_cfg = None if fleet is None else FleetConfig(**fleet)
        self.images = images
        self._renderer = None
        self._dsc = None
        self._render_lock = threading.Lock()
        self.lock = threading.RLock()
        self.version = 0
        self.paused = row["status"] == "paused"
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._failed: str | None = None
        self._mission: Mission | Fleet | None = None
        self._resume_to = float(row["sim_t"])
        self.thread = threading.Thread(target=self._run, name=f"mission-{mid}", daemon=True)
        self._layers: dict[str, tuple[int, np.ndarray]] = {}
        self._snap: tuple[float, int, bytes] = (time.monotonic(), -1, json.dumps({
            "id": mid, "name": row["name"], "world": row["world"], "starting": True,
            "t": float(row["sim_t"]), "duration_s": self.cfg.duration_s, "done": False,
            "paused": self.paused, "resuming": self._resume_to > 0, "resume_progress": 0.0,
            # stored answers are replayed once the mission is built: not live yet
            "replaying": self._resume_to > 0, "version": -1}).encode())

    def load_world(self) -> LiveMission:
        """Make the world: a preset, or the folder given to the server, and read a ``map``
        mission's semantic map (a missing or broken folder or map raises
        :class:`~reefscout.errors.InputError` here)."""
        if self._world is None:
            row = self.row
            self._world = (generate_world(row["world"], row["world_seed"])
                           if self._world_dir is None else load_world(self._world_dir))
        if self.semantics == "map" and self._map is None:
            from ..explore.sources import load_mission_map

            self._map = load_mission_map(self._map_path, self._world)[0]
        return self

    @property
    def world(self):
        """The mission's :class:`~reefscout.world.reef.World` (waits for :meth:`build` if it
        has not been made yet)."""
        if self._world is None:
            self._ready.wait(300)
        return self._world

    def build(self) -> LiveMission:
        """Make the world (:meth:`load_world`) and the robots (with their perception
        pipelines for a learned mission)."""
        if self._mission is not None:
            return self
        self.load_world()
        mission = self._from_checkpoint() if self.checkpoint_s else None
        if mission is None:
            mission = self._build_new()
        self.robots = mission.robots if isinstance(mission, Fleet) else [mission]
        self._mission = mission
        if self.foxglove is not None:
            self._fox = self.foxglove.observer(self.world.grid)
        with self.lock:
            self._publish()
        self._last_checkpoint = time.monotonic()
        self._ready.set()
        return self

    def _externals(self, supervisor: HumanSupervisor) -> dict:
        """What a checkpoint names instead of pickling: this process' own objects."""
        return {"world": self._world, "supervisor": supervisor, "observer": self._observer}

    def _from_checkpoint(self) -> Mission | Fleet | None:
        """The mission loaded from its checkpoint, or None (none, or unusable: logged)."""
        from .mission_checkpoint import CheckpointError, code_digest, loads

        ck = self.store.checkpoint(self.mid)
        if ck is None:
            return None
        if ck["code"] != code_digest():
            log.info("mission %s: its checkpoint (t = %.0f s) was written by other code; "
                     "re-flying it from its answers", self.mid, ck["sim_t"])
            return None
        supervisor = HumanSupervisor(self.store, self.mid, resume=ck["supervisor"])
        try:
            mission = loads(ck["data"], self._externals(supervisor))
        except CheckpointError as e:
            log.warning("mission %s: %s; re-flying it from its answers", self.mid, e)
            return None
        self.supervisor = supervisor
        self.resumed_from = float(ck["sim_t"])
        log.info("mission %s resumed from its checkpoint at t = %.0f s", self.mid, ck["sim_t"])
        return mission

    def _build_new(self) -> Mission | Fleet:
        row = self.row
        self.supervisor = HumanSupervisor(self.store, self.mid)
        rng = np.random.default_rng(row["seed"])
        source = learned_semantics(self.world, row["seed"], self.fleet_cfg) \
            if self.semantics == "learned" else self._map
        parts = dict(self.parts(self.cfg)) if self.parts is not None else {}
        if self.fleet_cfg is None:
            return make_mission(self.world, self.cfg, rng, supervisor=self.supervisor,
                                observer=self._observer, semantic_map=source, **parts)
        parts.pop("extrapolator", None)  # a fleet's robots share the cfg's one
        return Fleet(self.world, self.cfg, self.fleet_cfg, rng, supervisor=self.supervisor,
                     observer=self._observer, semantic_map=source, **parts)

    def checkpoint_due(self, now: float) -> bool:
        """Whether a checkpoint is due at monotonic time ``now``: ``checkpoint_s`` after the
        last one, or :data:`CHECKPOINT_COST_FACTOR` times its pickling time if that is
        longer."""
        gap = max(self.checkpoint_s, CHECKPOINT_COST_FACTOR * self._pickle_s)
        return bool(self.checkpoint_s) and now - self._last_checkpoint >= gap

    def _checkpoint(self, *, background: bool = True) -> None:
        """Write the mission's checkpoint (call with the lock held, between steps): the
        mission is pickled here, then compressed and stored on a writer thread unless not
        ``background`` (one write at a time, in order).  A mission that cannot be pickled is
        logged once and flies on without."""
        from .mission_checkpoint import CheckpointError, code_digest, compress, pickled

        t0 = time.perf_counter()
        try:
            raw = pickled(self._mission, self._externals(self.supervisor))
            self._pickle_s = time.perf_counter() - t0
        except CheckpointError as e:
            log.warning("mission %s: no checkpoints: %s", self.mid, e)
            self.checkpoint_s = 0.0
            return
        t, state = self._mission.t, self.supervisor.state()

        def write() -> None:
            try:
                self.store.put_checkpoint(self.mid, t, code_digest(), state, compress(raw))
            except Exception:  # pragma: no cover - the store closed under it: logged
                log.exception("mission %s: checkpoint at t = %.0f s not written", self.mid, t)

        self._join_writer()
        if background:
            self._writer = threading.Thread(target=write, name=f"checkpoint-{self.mid}",
                                            daemon=True)
            self._writer.start()
        else:
            write()

    def _join_writer(self) -> None:
        if self._writer is not None:
            self._writer.join()
            self._writer = None

    @property
    def ready(self) -> bool:
        """Whether :meth:`build` has made the mission."""
        return self._ready.is_set()

    @property
    def done(self) -> bool:
        """Whether the mission is over (finished, failed, or its thread has ended)."""
        m = self._mission
        return self._failed is not None or (m is not None and m.done) or (
            self.thread.ident is not None and not self.thread.is_alive())

    @property
    def mission(self) -> Mission | Fleet:
        """The simulated mission (waits up to 5 minutes for :meth:`build`)."""
        if not self._ready.wait(300):
            raise RuntimeError(f"mission {self.mid} was not built: {self._failed or 'timeout'}")
        return self._mission

    # -- events from the mission -----------------------------------------------------------
    def _on_event(self, ev: dict) -> None:
        kind = ev["type"]
        if kind == "query":
            # the images go in with the query, so a query never exists without them; one
            # already stored (a replay) keeps its images and is not rendered again
            img = cor = None
            if self.images and not self.store.has_images(self.mid, ev["id"]):
                img, cor = self._render(ev["cell"])
            self.store.upsert_query(self.mid, ev, img, cor)
        elif kind == "delivered":
            self.store.upsert_query(self.mid, self._query(ev["id"]))
        elif kind == "plan":
            self.store.add_plan(self.mid, ev["t"], len(ev["hotspots"]), float(ev["threshold"]),
                                ev["cells"][:: max(1, len(ev["cells"]) // 400)].tolist(),
                                robot=ev.get("robot", 0))
        if self._fox is not None:
            self._fox(ev)
        self.version += 1

    def _query(self, qid: int) -> dict:
        """Query ``qid`` as it now stands (a fleet's: by its fleet id, with its robot)."""
        m = self._mission
        return m.query(qid) if isinstance(m, Fleet) else m.queries[qid]

    def _n_found(self) -> int:
        m = self._mission
        return m.n_found() if isinstance(m, Fleet) else len(m.found_t)

    def _add_missing_images(self) -> None:
        """Render the images of stored queries that have none (stored by a server run
        without images, or an older version): a mission resumed from its checkpoint does
        not send those queries again, so the replay would not render them."""
        if not self.images:
            return
        for idx, cell in self.store.without_images(self.mid):
            if self._stop.is_set():
                return
            self.store.add_images(self.mid, idx, *self._render(cell))

    def _render(self, cell) -> tuple[bytes, bytes]:
        """The query image as sent (50 kB JPEG) and DeepSeeColor-corrected (JPEG); one at a
        time (the colour model is warm-started from query to query)."""
        with self._render_lock:
            return self._render_unlocked(cell)

    def query_frame(self, cell):
        """The rendered :class:`~reefscout.frame.Frame` (truth included) a query about ``cell``
        sends: looking down from 2.5 m over the cell, seeded by mission and cell, so the same
        cell always gives the same image."""
        from ..camera import CameraIntrinsics, Pose

        if self._renderer is None:
            from ..color import DeepSeeColor, DSCConfig
            from ..world.render import Renderer

            self._renderer = Renderer(self.world, "coastal",
                                      CameraIntrinsics.from_fov(480, 360, 60.0))
            self._dsc = DeepSeeColor(DSCConfig(n_samples=QUERY_DSC_SAMPLES))
        xy = self.world.grid.cell_to_world(np.array([cell]))[0]
        z = float(self.world.seafloor_z(xy[None])[0]) + 2.5
        return self._renderer.render(Pose.look_down(float(xy[0]), float(xy[1]), z),
                                     np.random.default_rng([self.mid, *cell]))

    def _render_unlocked(self, cell) -> tuple[bytes, bytes]:
        from ..io.jpeg import encode_jpeg

        frame = self.query_frame(cell)
        first, later = QUERY_DSC_ITERS
        corr = self._dsc.update(frame, iters=later if self._dsc.n_updates else first)
        return (encode_jpeg(frame.image, 50_000).data,
                encode_jpeg(np.clip(corr.J, 0, 1), 80_000).data)

    # -- the thread ------------------------------------------------------------------------
    def start(self) -> LiveMission:
        self.thread.start()
        return self

    @property
    def resuming(self) -> bool:
        """Whether the mission is still replaying to where it was before the restart (or
        not yet built, with somewhere to replay to)."""
        m = self._mission
        if m is None:
            return self._resume_to > 0 and self._failed is None
        return m.t < self._resume_to and not m.done

    def _step(self) -> bool:
        """One mission step under the lock, then a snapshot for readers if one is due."""
        with self.lock:
            alive = self._mission.step()
            now = time.monotonic()
            if now - self._snap[0] >= SNAPSHOT_S or not alive:
                self._publish()
            if alive and self.checkpoint_due(now):
                self._checkpoint()
                self._last_checkpoint = time.monotonic()
            self._n_steps += 1
            if self.foxglove is not None and (self._n_steps % 10 == 0 or not alive):
                grid = self.world.grid
                for i, r in enumerate(self.robots):
                    if r.path_cells:
                        self.foxglove.log_path(grid.cell_to_world(np.array(r.path_cells)),
                                               self._mission.t, robot=i)
        return alive

    def stop(self) -> None:
        """Stop the thread, keeping the simulated time reached (a restart replays to it)."""
        self._stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
            m = self._mission
            if not self.thread.is_alive() and m is not None and not m.done:
                if self.checkpoint_s and self._failed is None:
                    with self.lock:
                        self._checkpoint(background=False)
                if m.t >= self._resume_to:
                    self.store.update_mission(self.mid, sim_t=m.t, found=self._n_found())
        self._join_writer()

    def _run(self) -> None:
        try:
            self.build()
        except Exception as e:  # pragma: no cover - logged, mission marked
            self._failed = f"{type(e).__name__}: {e}"
            log.exception("mission %s could not be built", self.mid)
            self.store.update_mission(self.mid, status="failed")
            self._ready.set()
            return
        m = self._mission
        try:
            self._add_missing_images()
            # fast replay after a restart, one step at a time so that readers are never
            # held up (they are served the snapshots _step publishes)
            while m.t < self._resume_to and not self._stop.is_set() and self._step():
                pass
            with self.lock:
                self._publish()
            last_persist = 0.0
            while not self._stop.is_set():
                if self.paused:
                    self._stop.wait(0.05)
                    continue
                t0 = m.t
                alive = self._step()
                self.version += 1
                now = time.monotonic()
                if now - last_persist > 0.5 or not alive:
                    self.store.update_mission(self.mid, sim_t=m.t, found=self._n_found())
                    last_persist = now
                if not alive:
                    self.store.update_mission(self.mid, status="complete")
                    self._join_writer()  # a write still going would bring it back
                    self.store.drop_checkpoint(self.mid)
                    break
                self._stop.wait(max(m.t - t0, 0.0) / self.speed)
        except Exception as e:  # pragma: no cover - logged, mission marked
            self._failed = f"{type(e).__name__}: {e}"
            log.exception("mission %s failed", self.mid)
            self.store.update_mission(self.mid, status="failed")

    def set_paused(self, paused: bool) -> None:
        self.paused = paused
        self.store.update_mission(self.mid, status="paused" if paused else "running")
        self.version += 1

    # -- views for the page -----------------------------------------------------------------
    def summary(self) -> dict:
        """The few fields the event stream sends; read without taking the mission lock."""
        m = self._mission
        if m is None:
            return {"t": self._resume_to, "found": 0, "version": self.version, "done": False,
                    "paused": self.paused, "n_plans": 0, "starting": True}
        return {"t": m.t, "found": self._n_found(), "version": self.version, "done": m.done,
                "paused": self.paused, "n_plans": sum(len(r.plans) for r in self.robots)}

    def _publish(self) -> None:
        """Build the state snapshot readers get (call with the lock held)."""
        self._snap = (time.monotonic(), self.version,
                      json.dumps(self._build_state(), separators=(",", ":")).encode())

    def state_json(self) -> bytes:
        """The latest state snapshot as JSON bytes, without waiting for the mission: rebuilt
        here only when it is out of date and the lock is free at once (a paused or idle
        mission), otherwise the one the mission thread last published (at most
        :data:`SNAPSHOT_S` old while it runs)."""
        snap = self._snap
        if self._mission is not None and snap[1] != self.version \
                and time.monotonic() - snap[0] >= SNAPSHOT_S \
                and self.lock.acquire(blocking=False):
            try:
                self._publish()
            finally:
                self.lock.release()
        return self._snap[2]

    def state(self) -> dict:
        """:meth:`state_json` as a dict: time, per robot its position, path and plan (robot
        0's also at the top level), queries, the reward model and the link (robot 0's: the
        fleet's, when it shares them), and whether the mission is ``resuming`` after a
        restart (``resume_progress``: the fraction of the replay done)."""
        return json.loads(self.state_json())

    def _build_state(self) -> dict:
        with self.lock:
            m = self._mission
            resuming = self.resuming  # implies _resume_to > 0
            first = self.robots[0]
            link = first.link
            lo, hi = first.model.interval()
            robots = []
            for r in self.robots:
                path = np.array(r.path_cells)
                step = max(1, len(path) // 1500)
                robots.append({"pos": list(r.pos), "path": path[::step].tolist(),
                               "plan": r.planned_cells[:2000].tolist(),
                               "found": len(r.found_t), "stage": 2 if r.stage2 else 1,
                               "done": r.done})
            in_flight = None
            if link.in_flight is not None:
                qid, t0, t1 = link.in_flight
                in_flight = {"id": int(qid), "sent_s": t0, "arrival_s": t1,
                             "progress": link.progress(m.t)}
            return {
                "id": self.mid, "name": self.row["name"], "world": self.row["world"],
                "semantics": self.semantics,
                "grid": list(self.world.grid.shape), "t": m.t, "duration_s": self.cfg.duration_s,
                "done": m.done, "paused": self.paused, "replaying": self.supervisor.replaying,
                "pos": robots[0]["pos"], "path": robots[0]["path"], "plan": robots[0]["plan"],
                "robots": robots, "fleet": None if self.fleet_cfg is None else
                {"n_robots": self.fleet_cfg.n_robots, "sharing": self.fleet_cfg.sharing},
                "found": self._n_found(), "n_plans": sum(len(r.plans) for r in self.robots),
                "stage": min(r["stage"] for r in robots),
                "model": {"mean": first.model.mean.tolist(), "lo": lo.tolist(),
                          "hi": hi.tolist(), **first.model.to_dict()},
                "link": {"bandwidth_bps": self.cfg.bandwidth_bps,
                         "transfer_s": link.transfer_s, "in_flight": in_flight},
                "version": self.version, "resuming": resuming,
                "resume_progress": round(m.t / self._resume_to, 4) if resuming else 1.0,
            }

    def layer(self, name: str, *, wait_s: float | None = None) -> np.ndarray:
        """``(R, C)`` float map for the page: ``reward`` (R_n), ``semantic`` (argmax of Z~) or
        ``truth`` (ground-truth habitats).  A fleet's are robot 0's map and model (the
        fleet's when shared), before any robot leaves out the cells the others claimed.
        With ``wait_s`` (the web app's: 0.05 s), when the mission lock is not free within that
        time the last map made is returned, or :class:`Busy` raised if there is none yet;
        without, it waits for the lock."""
        if wait_s is None:
            self.mission  # noqa: B018 - waits for the build
        elif not self.ready or self._mission is None:
            raise Busy(f"mission {self.mid} is starting; try again")
        if name == "truth":
            return self.world.cell_labels.astype(float)
        cached = self._layers.get(name)
        if cached is not None and cached[0] == self.version:
            return cached[1]
        if not self.lock.acquire(timeout=-1 if wait_s is None else wait_s):
            if cached is None:
                raise Busy(f"mission {self.mid} is busy "
                           f"({'resuming' if self.resuming else 'stepping'}); try again")
            return cached[1]
        try:
            version = self.version
            out = self._layer(name)
        finally:
            self.lock.release()
        self._layers[name] = (version, out)
        return out

    def _layer(self, name: str) -> np.ndarray:
        Zt, R = Mission.current_reward_map(self.robots[0])
        if name == "semantic":
            out = Zt.argmax(-1).astype(float)
            out[Zt.sum(-1) == 0] = -1
            return out
        return R
