"""Several robots searching one reef with one supervisor (thesis Ch. 1's vision of human-
multi-robot exploration; ch. 5's introduction: with EBRM "multiple robots can coordinate to
determine which queries would be most useful to the fleet as a collective"; Sec. 7.1.3 leaves
what robots share with each other to future work).

Each robot is a :class:`~reefscout.explore.mission.Mission` (adaptive target search: its own
coarse survey from its own random start, then hotspot plans).  What they share is set by
:attr:`FleetConfig.sharing`:

* ``"none"``: independent robots.  The acoustic channel is shared by time division, so each
  robot has ``bandwidth_bps / n`` of it, its own reward model and its own map.
* ``"labels"``: one link of the full bandwidth with one query in flight for the whole fleet,
  and one reward model: every label updates every robot's beliefs (Eqs. 6.4.21-6.4.22).  The
  fleet picks the query: with EBRM, the candidate image (of any robot) whose label is worth
  most *to the fleet*, the sum over robots of each one's EVoI and of each one's AVoI
  (Eqs. 6.4.23-6.4.24, each valued on that robot's own plans), ``max`` of the two sums
  (Alg. 2); with the baselines, robots take turns.
* ``"all"``: ``"labels"`` and one map of seen cells.  A cell seen by one robot is seen by all
  (it counts once, and no robot plans to fly it again), and with ``claim_plans`` a robot
  planning leaves out the cells the others' current plans will cover.

Targets are counted once for the fleet: the distinct target cells any robot entered, at the
first time one did.  By default each robot flies its own strip of the coarse survey
(``split_survey``), so that together they fly it once.  The baseline
(:func:`fleet_survey_baseline`) is the pre-planned survey of the same duration split the same
way: each robot flies its strip of the coarse then the dense survey, then further passes over
its strip, from its own start.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy import ndimage

from .._validate import generator
from ..errors import ConfigError
from ..explore.components import make_reward_model
from ..explore.link import AcousticLink
from ..explore.mission import (
    Mission,
    MissionConfig,
    MissionResult,
    SharedState,
    as_supervisor,
    ignore_event,
    mission_targets,
    semantic_source,
    survey_from,
)
from ..explore.query import QueryContext
from ..explore.survey import random_start

__all__ = ["SHARING", "Fleet", "FleetConfig", "FleetResult", "fleet_survey_baseline",
           "run_fleet"]

#: What the robots hold in common (see the module's text).
SHARING = ("none", "labels", "all")


@dataclass(frozen=True)
class FleetConfig:
    """A fleet of ``n_robots`` on one mission configuration (``MissionConfig``, target search
    only); ``sharing`` in :data:`SHARING`; ``claim_plans``: with ``sharing="all"``, a robot's
    reward map is zero on the cells the other robots' current plans will still cover;
    ``split_survey``: robot ``i`` flies the ``i``-th of ``n`` west-to-east strips of the coarse
    survey (and of the baseline's surveys), instead of all of it."""

    n_robots: int = 3
    sharing: str = "all"
    claim_plans: bool = True
    split_survey: bool = True

    def strip(self, i: int) -> tuple[int, int] | None:
        """Robot ``i``'s strip of the surveys, or None (the whole survey)."""
        return (i, self.n_robots) if self.split_survey and self.n_robots > 1 else None

    def __post_init__(self) -> None:
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, (int, np.integer)) \
                or self.n_robots < 1:
            raise ConfigError(f"n_robots={self.n_robots!r}; expected an integer >= 1")
        if self.sharing not in SHARING:
            raise ConfigError(f"sharing={self.sharing!r}; expected one of {list(SHARING)}")


@dataclass
class FleetResult:
    """A fleet mission: ``found`` distinct target cells (at times ``found_t``, s, ascending),
    each robot's :class:`MissionResult` (its path, queries and plans; its own ``found`` counts
    the cells it entered first, or, without a shared map, every target cell it entered),
    ``queries`` in the order sent, each with its ``robot``."""

    found: int
    found_t: list
    robots: list
    queries: list = field(default_factory=list)
    config: dict = field(default_factory=dict)


class _Robot(Mission):
    """A mission of the fleet: the fleet sends its queries and hands it its labels."""

    def __init__(self, fleet: Fleet, i: int, world, cfg: MissionConfig, start, g_sel,
                 source, shared: SharedState, **parts) -> None:
        self.fleet, self.i = fleet, i
        self.new_label = False
        self._setup(world, cfg, start, g_sel, source, None, self._emit_to_fleet,
                    shared=shared, strip=fleet.fcfg.strip(i), **parts)

    def _emit_to_fleet(self, event: dict) -> None:
        self.fleet.emit({**event, "robot": self.i})

    def area_of_operations(self, visited: np.ndarray | None = None) -> np.ndarray:
        """With one map for the fleet, the area of operations ``X'_n`` (Sec. 6.4.4) is the
        part of the fleet's that this robot can fly to without leaving it: the 8-connected
        piece it is in now.  (Plans made where the robot will be later stay inside it: the
        cells on the way are seen by then.)"""
        area = super().area_of_operations(visited)
        if self.fleet.fcfg.sharing != "all":
            return area
        lab, _ = ndimage.label(area, structure=np.ones((3, 3), int))
        here = lab[self.pos]
        return lab == here if here else area

    def _take_labels(self, t_now) -> bool:
        self.fleet._labels(t_now)
        got, self.new_label = self.new_label, False
        return got

    def _maybe_query(self, t_now) -> None:
        self.fleet._query(t_now, self)

    def current_reward_map(self):
        Zt, R = super().current_reward_map()  # R is a new array
        if self.fleet.claims:
            for other in self.fleet.robots:
                c = other.planned_cells
                if other is not self and len(c):
                    R[c[:, 0], c[:, 1]] = 0.0
        return Zt, R


class Fleet:
    """``n_robots`` missions advanced together, always the one furthest behind in time next.

    Random draws: per robot its start cell and its selector's generator, in robot order, then
    the class order of the fixed map (so a fleet of one is the mission :func:`run_mission`
    flies with the same generator).

    ``supervisor`` answers the fleet's queries, by fleet query id (as for
    :class:`~reefscout.explore.mission.Mission`: the protocol, a ``callable(cell)``, or None
    for the ground truth).  ``observer``
    is told of every event as a dict with the ``robot`` it concerns: ``query`` (the query,
    ``id`` its fleet id), ``delivered``, ``label`` (``id`` the fleet id) and each robot's
    ``plan``.

    ``selector``, ``planner`` and ``reward_model`` (at its prior) are the robots' parts, as
    :class:`~reefscout.explore.mission.Mission` takes them (each robot gets the same
    selector and planner; a reward model is copied for each robot that holds its own).  A
    selector with ``select_team`` (:class:`~reefscout.explore.protocols.TeamQuerySelector`,
    such as EBRM) chooses among all the robots' images on a shared link; others take
    turns."""

    def __init__(self, world, cfg: MissionConfig, fleet: FleetConfig,
                 rng: np.random.Generator, *, semantic_map=None, supervisor=None,
                 observer=None, selector=None, planner=None, reward_model=None) -> None:
        rng = generator(rng)
        if cfg.mission != "search":
            raise ConfigError(f"mission={cfg.mission!r}: a fleet flies target search only "
                              "('search')")
        if cfg.first_query != "asap":
            raise ConfigError(f"first_query={cfg.first_query!r} is for one robot; a fleet's "
                              "robots share the link and send as soon as it is idle ('asap')")
        n = fleet.n_robots
        # learned per robot, fused (FusedSemantics); an ndarray has a `view` method too
        per_robot = hasattr(semantic_map, "view") and hasattr(semantic_map, "sources")
        if per_robot:
            if len(semantic_map.sources) != n:
                raise ConfigError(f"{len(semantic_map.sources)} semantic sources for a fleet "
                                  f"of {n}; expected one per robot")
            if cfg.relabel:
                raise ConfigError("relabel=True is not supported in a fleet: its robots hold "
                                  "one reward model, updated once per label")
        elif hasattr(semantic_map, "current"):
            raise ConfigError("a fleet needs a fixed semantic map (an (R, C, k) array or the "
                              "world's own) or one learned source per robot in one numbering: "
                              "reefscout.fleet.FusedSemantics([source, ...]) matches their "
                              "topics (CLEAR)")
        self.world, self.cfg, self.fcfg = world, cfg, fleet
        draws = [(random_start(world, rng), rng.spawn(1)[0]) for _ in range(n)]
        if per_robot:
            self.source = semantic_map
            sources = [semantic_map.view(i) for i in range(n)]
        else:
            self.source = semantic_source(world, cfg, semantic_map, rng)
            sources = [self.source] * n
        shape, k = world.grid.shape, self.source.k
        self.claims = fleet.sharing == "all" and fleet.claim_plans and n > 1
        self.targets = mission_targets(world, cfg)
        self.supervisor = as_supervisor(supervisor, self.targets)
        self.emit = observer or ignore_event
        model = make_reward_model(cfg, k) if reward_model is None else reward_model
        if fleet.sharing == "none":  # time division of the one channel
            rcfg = replace(cfg, bandwidth_bps=cfg.bandwidth_bps / n)
            states = [SharedState.alone(shape, k, rcfg, model.copy()) for _ in range(n)]
        else:
            rcfg = cfg
            one = SharedState.alone(shape, k, cfg, model)
            states = [one if fleet.sharing == "all" else
                      SharedState(one.model, np.zeros(shape, bool), np.zeros((*shape, k)),
                                  one.link) for _ in range(n)]
        self.robots: list[_Robot] = []
        self._qmap: list[tuple[int, int]] = []  # fleet query id -> (robot, its query id)
        self._turn = 0  # whose query next, for the baselines
        self._t_labels = -np.inf
        for i, (start, g) in enumerate(draws):
            self.robots.append(_Robot(self, i, world, rcfg, start, g, sources[i], states[i],
                                      selector=selector, planner=planner))
        self._links = list({id(r.link): r.link for r in self.robots}.values())
        if fleet.sharing == "all":  # one map: one extrapolator keeps its neighbour lists
            for r in self.robots[1:]:
                r.extrapolate = self.robots[0].extrapolate

    @property
    def links(self) -> list[AcousticLink]:
        """The fleet's links: one, or with ``sharing="none"`` one per robot."""
        return self._links

    # -- labels and queries ----------------------------------------------------------------
    def _labels(self, t: float) -> None:
        """Deliver the images that have arrived by ``t``, and apply the answers: each updates
        the reward model it belongs to and flags every robot holding that model to re-plan."""
        if t <= self._t_labels:
            return
        self._t_labels = t
        for link in self.links:
            for gid, t_done in link.poll(t):
                i, qid = self._qmap[gid]
                q = self.robots[i].queries[qid]
                q["status"], q["delivered_s"] = "delivered", t_done
                self.supervisor.deliver({**q, "id": gid})
                self.emit({"type": "delivered", "id": gid, "t": t_done, "robot": i})
        for gid, y in self.supervisor.answers(t):
            i, qid = self._qmap[gid]
            owner = self.robots[i]
            q = owner.queries[qid]
            if q["status"] in ("answered", "unsure"):
                continue
            q["label_s"] = t
            self.emit({"type": "label", "id": gid, "cell": q["cell"], "t": t, "robot": i,
                       "label": None if y is None else float(y)})
            if y is None:
                q["status"] = "unsure"
                continue
            q["label"], q["status"] = float(y), "answered"
            owner.model.update(owner.Z_obs[q["cell"]], float(y))  # Eqs. (6.4.21)-(6.4.22)
            for r in self.robots:
                if r.model is owner.model:
                    r.new_label = True

    def _query(self, t: float, robot: _Robot) -> None:
        """When ``robot``'s link is idle, send the fleet's best query over it (or, without
        sharing, the robot's own)."""
        if not robot.link.idle(t):
            return
        team = [r for r in self.robots if r.link is robot.link]
        if not any(r.available.any() for r in team):
            return
        retry = self.cfg.query_retry_s is not None
        if retry:  # the team's last decision sent nothing: any new answer lifts the hold
            n_labels = sum(r.n_labels() for r in self.robots)
            if team[0]._holding(t, n_labels):
                return
        ctxs = {}
        for r in team:
            r._refresh()
            ctxs[r.i] = QueryContext(t, r._obs_z(), r.available.copy(), r.model, None,
                                     sum(x.n_sent for x in team))
        if hasattr(team[0].selector, "select_team"):
            pick = self._team_pick(t, team, ctxs)
        else:
            pick = self._turn_pick(team, ctxs)
        if pick is None:
            if retry:
                for r in team:
                    r._idle_since = (t, n_labels)
            return
        r, index, value, n_cands = pick
        cell = r.obs_cells[index]
        r.available[index] = False
        gid = len(self._qmap)
        self._qmap.append((r.i, len(r.queries)))
        arrival = r.link.send(gid, t)
        r.n_sent += 1
        r.queries.append(dict(id=len(r.queries), fleet_id=gid, sent_s=t, arrival_s=arrival,
                              cell=cell, z=ctxs[r.i].z[index].tolist(), value=value,
                              label=None, status="in flight", n_candidates=n_cands))
        self.emit({"type": "query", **self.query(gid)})

    def _turn_pick(self, team, ctxs):
        """Baseline selectors: robots take turns; the first in turn with an image to send."""
        for j in range(len(team)):
            r = team[(self._turn + j) % len(team)]
            if not r.available.any():  # nothing of its own to send (all seen first by others)
                continue
            dec = r.selector.select(ctxs[r.i], r._g_sel)
            if dec.index is not None:
                self._turn = (self._turn + j + 1) % len(team)
                return r, dec.index, dec.value, len(dec.candidates)
        return None

    def _team_pick(self, t, team, ctxs):
        """The selector picks among every robot's images (``select_team``); the robots
        still flying that hold the team's reward model get valuations if it needs them."""
        # a robot whose mission is over can fly no plan a label would change: valuing it
        # would count targets nobody will fly to (and cost a valuation per decision); the
        # robot deciding is still flying, so some robot is always left
        holders = [j for j, r in enumerate(team) if r.model is team[0].model and not r.done] \
            if len(team) > 1 else [0]
        if team[0].selector.needs_valuation:
            for j in holders:
                ctxs[team[j].i].valuation = team[j]._valuation(t)
        pick = team[0].selector.select_team([ctxs[r.i] for r in team],
                                            [r._g_sel for r in team], holders)
        if pick is None:
            return None
        j, index, value, n_cands = pick
        return team[j], index, value, n_cands

    def query(self, gid: int) -> dict:
        """The fleet's query ``gid`` as it now stands: its robot's record with ``id`` the
        fleet id and the ``robot`` that sent it."""
        i, qid = self._qmap[gid]
        return {**self.robots[i].queries[qid], "id": gid, "robot": i}

    # -- running ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """The fleet's time (s): that of the robot furthest behind still flying."""
        live = [r.t for r in self.robots if not r.done]
        return min(live) if live else max(r.t for r in self.robots)

    @property
    def done(self) -> bool:
        return all(r.done for r in self.robots)

    def n_found(self) -> int:
        """Distinct target cells entered so far by any robot."""
        if self.fcfg.sharing == "all":  # one map: a robot finds only cells no robot saw
            return sum(len(r.found_t) for r in self.robots)
        return len({c for r in self.robots for c in r.path_cells if self.targets[c]})

    def step(self) -> bool:
        """Advance the robot furthest behind in time by one cell; False when all are done."""
        live = [r for r in self.robots if not r.done]
        if not live:
            return False
        r = min(live, key=lambda x: (x.t, x.i))
        r.step()
        return True

    def result(self) -> FleetResult:
        robots = [r.result() for r in self.robots]
        found_t = fleet_finds(robots, self.targets)
        queries = sorted(({**q, "robot": r.i} for r in self.robots for q in r.queries),
                         key=lambda q: q["fleet_id"])
        return FleetResult(len(found_t), found_t, robots, queries,
                           dict(mission=asdict(self.cfg), fleet=asdict(self.fcfg)))


def fleet_finds(robots: list[MissionResult], targets: np.ndarray) -> list:
    """Times (s, ascending) at which the fleet first entered each target cell."""
    first: dict = {}
    for res in robots:
        for cell, t in zip(map(tuple, res.path), res.times, strict=True):
            if targets[cell] and first.get(cell, np.inf) > t:
                first[cell] = float(t)
    return sorted(first.values())


def run_fleet(world, cfg: MissionConfig, fleet: FleetConfig, rng: np.random.Generator,
              **kw) -> FleetResult:
    """Simulate a fleet mission to its end (see :class:`Fleet` for the parameters)."""
    f = Fleet(world, cfg, fleet, rng, **kw)
    while f.step():
        pass
    return f.result()


def fleet_survey_baseline(world, cfg: MissionConfig, fleet: FleetConfig,
                          rng: np.random.Generator) -> FleetResult:
    """Every robot flies the pre-planned survey (:func:`survey_baseline`) from the start cell
    the fleet's robot draws from the same generator."""
    if cfg.mission != "search":
        raise ConfigError(f"mission={cfg.mission!r}: a fleet flies target search only")
    starts = []
    for _ in range(fleet.n_robots):
        starts.append(random_start(world, rng))
        rng.spawn(1)
    robots = [survey_from(world, cfg, s, fleet.strip(i)) for i, s in enumerate(starts)]
    found_t = fleet_finds(robots, mission_targets(world, cfg))
    return FleetResult(len(found_t), found_t, robots, [],
                       dict(mission=asdict(cfg), fleet=asdict(fleet)))
