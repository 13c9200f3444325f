"""Mission simulator (Secs. 6.2.3, 6.5.1-6.5.2): adaptive target search on a cell grid, with
a supervisor answering over the acoustic link; :class:`~.sample.SampleMission` flies the
adaptive sample selection.

Time runs continuously: each 8-connected step of 1 or sqrt(2) cells takes
``length * cell_m / speed_mps`` seconds.  The robot observes every cell it enters (its class
distribution ``z`` from the semantic source) and gets one unit of reward per distinct cell with
a target (Eq. 6.2.3).  Stage 1 is a boustrophedon coarse survey from a random start; stage 2
follows the planner, re-planning when a label arrives and when the plan runs out (and,
if ``replan_s`` is set, periodically).  Queries go out whenever the link is idle.  Everything
random takes the mission's ``numpy.random.Generator``; the same seed gives the same mission.

The robot's parts are objects (:mod:`~.protocols`): the query selector, the planner, the
extrapolator, the reward model, the semantic source and the supervisor; by default those
``cfg`` names (:mod:`~.components`).  The simulator's truth (:mod:`~.truth`) only scores
the robot (``found_t``) and answers as the simulated supervisor.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

from .._validate import generator
from ..errors import ConfigError, ShapeError
from .baseline import survey_baseline, survey_from
from .components import make_extrapolator, make_planner, make_reward_model, make_selector
from .config import MissionConfig, MissionResult, step_time
from .link import AcousticLink
from .planner import connect
from .protocols import RewardModel
from .query import QueryContext
from .sources import StaticSemantics, semantic_source
from .survey import SURVEYS, random_start, survey_path, survey_spec
from .truth import (
    GroundTruthSupervisor,
    as_supervisor,
    footprint_cells,
    footprint_mean,
    image_answer_rule,
    image_scale_targets,
    mission_targets,
)
from .valuation import PlanValuation

__all__ = ["SURVEYS", "GroundTruthSupervisor", "Mission", "MissionConfig", "MissionResult",
           "SharedState", "StaticSemantics", "dilate", "image_scale_targets", "mission_targets",
           "semantic_source", "survey_baseline", "survey_from"]

log = logging.getLogger(__name__)


def ignore_event(event: dict) -> None:
    """The observer of a mission nobody watches (a module function, so that a mission
    pickles: :mod:`reefscout.supervisor.mission_checkpoint`)."""


def dilate(visited: np.ndarray, r_cells: int) -> np.ndarray:
    """``X'_n = X_n (+) B_inf(r)`` (Sec. 6.4.4): ``(R, C)`` bool, the seen cells ``visited``
    grown by ``r_cells`` in every direction (Chebyshev)."""
    return ndimage.maximum_filter(visited.astype(np.uint8), size=2 * r_cells + 1) > 0


@dataclass
class SharedState:
    """The part of a mission's state that robots of a fleet may hold in common: the reward
    model (every answered label), the map of seen cells (``visited (R, C)`` bool and their
    class distributions ``Z_obs (R, C, k)``, with ``n_seen`` cells) and the acoustic link."""

    model: RewardModel
    visited: np.ndarray
    Z_obs: np.ndarray
    link: AcousticLink
    n_seen: int = 0

    @classmethod
    def alone(cls, shape: tuple[int, int], k: int, cfg: MissionConfig,
              model: RewardModel | None = None) -> SharedState:
        """Fresh state for one robot: flat map, ``model`` (default: ``cfg.reward`` at its
        prior), an idle link."""
        model = make_reward_model(cfg, k) if model is None else model
        return cls(model, np.zeros(shape, bool), np.zeros((*shape, k)),
                   AcousticLink(cfg.bandwidth_bps, cfg.query_bits))



class Mission:
    """One adaptive target search (Sec. 6.2.3), advanced a step (one cell) at a time by
    :meth:`step`.

    Parameters
    ----------
    world : :class:`~reefscout.world.ReefWorld` (grid; its targets are the simulator's truth)
    cfg : the mission's configuration (``cfg.mission == "search"``; sample selection is
        :class:`~.sample.SampleMission`, and :func:`~.simulate.make_mission` picks by
        ``cfg.mission``)
    rng : the mission's generator: start cell (drawn first, so a survey baseline run with the
        same seed starts at the same cell), random query candidates
    semantic_map : ``(R, C, k)`` class distributions the robot observes (default: the world's
        ground-truth class fractions), or a :class:`~.protocols.SemanticSource` (re-read at
        every query decision and re-plan): the perception pipeline of
        :mod:`reefscout.explore.pipeline` is one
    supervisor : a :class:`~.protocols.Supervisor`; default :class:`GroundTruthSupervisor`.
        A plain ``callable(cell) -> 0/1`` is accepted too.
    observer : optional ``callable(event: dict)`` told of queries, labels and plans as they
        happen (the supervisor web app and the demo report listen here)
    selector, planner, extrapolator, reward_model : the robot's parts
        (:class:`~.protocols.QuerySelector`, :class:`~.protocols.Planner`,
        :class:`~.protocols.Extrapolator`, :class:`~.protocols.RewardModel` over the source's
        ``k`` classes, at its prior); default: the ones ``cfg`` names (:mod:`~.components`)
    """

    #: the ``cfg.mission`` this class flies
    kind = "search"

    def __init__(self, world, cfg: MissionConfig, rng: np.random.Generator, *,
                 semantic_map=None, supervisor=None, observer=None, selector=None,
                 planner=None, extrapolator=None, reward_model=None) -> None:
        rng = generator(rng)
        start = random_start(world, rng)
        g_sel = rng.spawn(1)[0]
        source = semantic_source(world, cfg, semantic_map, rng)
        shared = None if reward_model is None else SharedState.alone(
            world.grid.shape, source.k, cfg, reward_model)
        self._setup(world, cfg, start, g_sel, source, supervisor, observer, shared=shared,
                    selector=selector, planner=planner, extrapolator=extrapolator)

    def _setup(self, world, cfg: MissionConfig, start, g_sel: np.random.Generator, source,
               supervisor, observer, *, shared: SharedState | None = None,
               strip: tuple[int, int] | None = None, selector=None, planner=None,
               extrapolator=None) -> None:
        """Build the mission's state from its random draws (``start`` cell, the selector's
        generator ``g_sel``) and its semantic ``source``; subclasses that draw differently
        (a fleet's robots, the onboard explorer) call this instead of ``__init__``.
        ``shared``: beliefs, map and link held with other robots (:mod:`reefscout.fleet`);
        None for a robot alone.  ``strip``: the robot's share of the coarse survey
        (:func:`~reefscout.explore.survey.rect_cells`)."""
        if cfg.mission != self.kind:
            raise ConfigError(f"mission={cfg.mission!r} given to {type(self).__name__}, which "
                              f"flies {self.kind!r}; use make_mission(...) to pick by name")
        self.world, self.cfg = world, cfg
        self.start = start
        self._g_sel = g_sel
        self.source = source
        Z0 = np.asarray(source.current())
        if Z0.shape[:2] != world.grid.shape:
            raise ShapeError(f"semantic map {Z0.shape[:2]} does not match the world grid "
                             f"{world.grid.shape}")
        #: the simulator's truth, for scoring only (``found_t``): the robot never reads it
        self.truth_targets = mission_targets(world, cfg)
        self.cell_m = world.grid.cell_m
        self.r_cells = max(1, round(cfg.lengthscale_m / self.cell_m))
        self.planner = make_planner(cfg) if planner is None else planner
        self.extrapolate = make_extrapolator(cfg, source) if extrapolator is None \
            else extrapolator
        coarse, dense = survey_spec(world, cfg)
        self.stage1, self.t1_idx = self._stage1(world, coarse, dense, strip)
        k = self.source.k
        R_, C_ = world.grid.shape
        shared = shared if shared is not None else SharedState.alone(world.grid.shape, k, cfg)
        self.shared = shared
        self.model = shared.model
        if cfg.answer_likelihood == "image":
            if not hasattr(self.model, "answer_rule"):
                raise ConfigError(f"answer_likelihood='image' needs a Beta reward model "
                                  f"(reward='beta' or 'hier'), not {type(self.model).__name__}")
            self.model.answer_rule = image_answer_rule(world, cfg)
        #: the source's map never changes (``static``; a source without it is learned)
        self.static_source = bool(getattr(source, "static", False))
        #: a learned map's features are its footprint means over the mapped cells, as a
        #: fixed map's are (:func:`~.sources.semantic_source`); None: the cell's own row
        self._footprint = (footprint_cells(cfg.image_targets, self.cell_m)
                           if cfg.image_features and cfg.image_targets is not None
                           and not self.static_source else None)
        self._relabels = cfg.relabel and not self.static_source
        self.selector = make_selector(cfg) if selector is None else selector
        self.link = shared.link
        self.supervisor = as_supervisor(supervisor, self.truth_targets)
        self.emit = observer or ignore_event
        self.visited = shared.visited  # cells seen (by any robot of the fleet)
        self.Z_obs = shared.Z_obs
        self.obs_cells: list = []  # seen cells in order; the same as rows of _cell_rc
        self._cell_rc = np.zeros((R_ * C_, 2), np.intp)
        self._avail = np.zeros(R_ * C_, bool)  # per seen cell: not yet sent or labelled
        self.queries: list = []
        self.plans: list = []
        self.found_t: list = []
        self.samples: list = []
        self.t, self.pos = 0.0, self.start
        self.path_cells, self.path_times = [self.start], [0.0]
        self.n_sent = 0
        self._first_send: float | None = None  # cfg.first_query's hold, set when first asked
        #: (time, labels then): the last decision that sent nothing (cfg.query_retry_s)
        self._idle_since: tuple[float, int] | None = None
        self.idx = 0
        self.plan_cells = self.stage1
        self.plan_segments = None  # hotspot index per plan cell (-1: transit)
        self.plan_i = 0
        self.last_plan_t = -np.inf
        self.stage2 = False
        self.pending = False
        self.done = False
        self.reward_map = None  # the last planned-on reward map (R, C)
        self._zt = None  # (cells seen, Z~) of the last extrapolation, fixed maps only
        self._observe(self.start, 0.0)

    def _stage1(self, world, coarse, dense, strip):
        """``(path, t1_idx)``: the first stage's path (the coarse survey) and the index at
        which the adaptive stage may begin."""
        return survey_path(world, self.start, coarse, None, strip)

    def horizon_cells(self, t: float) -> float:
        """``h_n``: cells the robot can still fly by the end of the mission (Eq. 6.4.15)."""
        return self.cfg.speed_mps * max(self.cfg.duration_s - t, 0.0) / self.cell_m

    # -- perception and beliefs ------------------------------------------------------------
    def _observe(self, cell, t_now) -> None:
        self.source.visit(cell, t_now)
        if not self.visited[cell]:
            self.visited[cell] = True
            self.Z_obs[cell] = self._features()[cell]
            n = len(self.obs_cells)
            self._cell_rc[n], self._avail[n] = cell, True
            self.obs_cells.append(cell)
            self.shared.n_seen += 1
            self._score_seen(cell, t_now)

    def _features(self) -> np.ndarray:
        """``(R, C, k)``: what the robot observes of each cell from its source now: the
        learned map's footprint means under ``cfg.image_features`` (what the supervisor's
        answer is about), else the map itself."""
        Z = self.source.current()
        if self._footprint is None:
            return Z
        return footprint_mean(Z, self._footprint, seen=Z.sum(-1) > 0.5)  # unmapped rows are 0

    def _score_seen(self, cell, t_now) -> None:
        """The simulator's score: a target search finds a target cell by entering it first."""
        if self.truth_targets[cell]:
            self.found_t.append(t_now)

    def _refresh(self) -> None:
        """Re-read the semantic map at the visited cells (a learned map keeps changing)."""
        if not self.static_source:
            self.Z_obs[self.visited] = self._features()[self.visited]
        if self._relabels:
            self.model = self.model.prior()
            for q in self.queries:
                if q["status"] == "answered":
                    self.model.update(self.Z_obs[q["cell"]], q["label"])

    @property
    def available(self) -> np.ndarray:
        """``(N,)`` bool per seen cell, in order: True while it may still be queried."""
        return self._avail[:len(self.obs_cells)]

    def _obs_z(self) -> np.ndarray:
        """``(N, k)`` class distributions of the seen cells, in order."""
        cells = self._cell_rc[:len(self.obs_cells)]
        return self.Z_obs[cells[:, 0], cells[:, 1]]

    def current_reward_map(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Z~, R)``: the extrapolated semantic map and reward map (Eq. 6.4.11) now."""
        self._refresh()
        Zt = self._extrapolated()
        return Zt, np.where(self.visited, 0.0, self.model.predict(Zt))

    def _extrapolated(self) -> np.ndarray:
        """``Z~`` (Eq. 6.4.10) now; callers must not write to it.  With a fixed map it
        changes only when a new cell is seen, so it is kept until then (a re-plan and a
        query decision at the same step share it); a learned map changes on every refresh
        and is never kept."""
        key = self.shared.n_seen  # cells seen by every robot holding this map
        static = self.static_source
        if static and self._zt is not None and self._zt[0] == key:
            return self._zt[1]
        Zt = self.extrapolate(self.Z_obs, self.visited)
        if static:
            self._zt = (key, Zt)
        return Zt

    def _walk(self, pos, cells, vis: np.ndarray, t0: float, t_until: float = np.inf):
        """Follow ``cells`` from ``pos`` at time ``t0`` until ``t_until``, marking ``vis``;
        returns ``(position, time, steps taken)`` where the walk stopped."""
        t, n = t0, 0
        for c in cells:
            c = (int(c[0]), int(c[1]))
            dt = step_time(pos, c, self.cfg, self.cell_m)
            if t + dt > t_until:
                break
            t += dt
            pos = c
            vis[c] = True
            n += 1
        return pos, t, n

    def _valuation(self, t_now):
        """Where plans are valued for a query sent at ``t_now``.  Its label can only change
        plans made once it has arrived (``t_now + link.transfer_s``) and, while the coarse
        survey runs, once the survey is over: the robot's position, visited cells and horizon
        are taken at that time, following its current intentions until then (the rest of the
        survey, then the plan it would make with its current reward model).  With
        ``value_at_arrival=False`` the transfer time is ignored (the label is valued as if it
        arrived at once).  The counterfactual plans are made as the robot would make them:
        finishing the hotspot it will be in the middle of (``finish_hotspots``)."""
        cfg = self.cfg
        Zt = self._extrapolated()
        t_ready = t_now + self.link.transfer_s if cfg.value_at_arrival else t_now
        t_ready = min(t_ready, cfg.duration_s)
        vis = self.visited.copy()
        pos, t = self.pos, t_now
        cells, segs, seg0 = self.plan_cells[self.plan_i:], self.plan_segments, -1
        if segs is not None:  # seg0: the segment of the cell the robot stands on
            seg0 = segs[self.plan_i - 1] if self.plan_i else -1
            segs = segs[self.plan_i:]
        if self.idx < self.t1_idx:  # surveying: nothing can change before the survey ends
            pos, t, _ = self._walk(pos, self.stage1[self.idx:self.t1_idx], vis, t_now)
            cells, segs, seg0 = cells[:0], None, -1
            if t_ready > t:  # the plan the robot would start the second stage with
                plan = PlanValuation(self.planner, Zt, vis, pos, self.horizon_cells(t),
                                     area=self.area_of_operations(vis))._plan(self.model)
                cells, segs = plan.cells, plan.segments
        start = pos
        pos, t, n = self._walk(pos, cells, vis, t, t_ready)
        keep = None
        if cfg.finish_hotspots and segs is not None:  # the robot's cell first, then the plan
            keep = _rest_of_segment(np.vstack([np.asarray(start)[None], cells]),
                                    np.concatenate([[seg0], segs]), n + 1)
        return PlanValuation(self.planner, Zt, vis, pos, self.horizon_cells(max(t, t_ready)),
                             keep, area=self.area_of_operations(vis))

    # -- queries ---------------------------------------------------------------------------
    def n_labels(self) -> int:
        """Answers taken in so far (an "unsure" changes nothing and is not counted)."""
        return sum(q["status"] == "answered" for q in self.queries)

    def _holding(self, t_now, n_labels: int) -> bool:
        """Whether a decision that sent nothing at ``_idle_since`` still stands at ``t_now``
        (``cfg.query_retry_s``, not None, has not passed and no answer has arrived since)."""
        held = self._idle_since
        return (held is not None and t_now < held[0] + self.cfg.query_retry_s
                and n_labels == held[1])

    def _first_send_s(self, t_now) -> float:
        """The earliest time the first query may go out (``cfg.first_query``), fixed at the
        first decision.  With "survey", while the coarse survey runs (``t_end`` its end):
        ``n = floor((t_end - t_now) / transfer)`` labels sent back to back from now arrive
        before it ends, and as many still do when the first is sent at ``t_end - n
        (transfer + one step)`` (each send waits for the next step, at most a diagonal one,
        after the link frees); no label can change the survey, so the wait loses nothing
        that arrives by then and gives the first choice more images than one."""
        first = self._first_send
        if first is None:
            first = t_now
            if self.cfg.first_query == "survey" and self.idx < self.t1_idx:
                _, t_end, _ = self._walk(self.pos, self.stage1[self.idx:self.t1_idx],
                                         self.visited.copy(), t_now)
                transfer = self.link.transfer_s
                n = int((t_end - t_now) // transfer)
                if n:
                    step = np.sqrt(2.0) * self.cell_m / self.cfg.speed_mps
                    first = max(t_now, t_end - n * (transfer + step))
            self._first_send = first
        return first

    def _maybe_query(self, t_now) -> None:
        if not self.link.idle(t_now) or not self.available.any():
            return
        if self.n_sent == 0 and t_now < self._first_send_s(t_now):
            return
        retry = self.cfg.query_retry_s is not None  # else no hold, and nothing to count
        if retry and self._holding(t_now, self.n_labels()):
            return
        self._refresh()
        ctx = QueryContext(t_now, self._obs_z(), self.available.copy(), self.model, None,
                           self.n_sent)
        if self.selector.needs_valuation:
            ctx.valuation = self._valuation(t_now)
        dec = self.selector.select(ctx, self._g_sel)
        if dec.index is None:
            if retry:
                self._idle_since = (t_now, self.n_labels())
            return
        cell = self.obs_cells[dec.index]
        self.available[dec.index] = False
        qid = len(self.queries)
        arrival = self.link.send(qid, t_now)
        self.n_sent += 1
        q = dict(id=qid, sent_s=t_now, arrival_s=arrival, cell=cell,
                 z=ctx.z[dec.index].tolist(), value=dec.value, label=None, status="in flight",
                 n_candidates=len(dec.candidates))
        self.queries.append(q)
        self.emit({"type": "query", **q})

    def _take_labels(self, t_now) -> bool:
        for qid, t_done in self.link.poll(t_now):
            q = self.queries[qid]
            q["status"] = "delivered"
            q["delivered_s"] = t_done
            self.supervisor.deliver(q)
            self.emit({"type": "delivered", "id": qid, "t": t_done})
        got = False
        for qid, y in self.supervisor.answers(t_now):
            q = self.queries[qid]
            if q["status"] in ("answered", "unsure"):
                continue
            q["label_s"] = t_now
            if y is None:  # the supervisor could not tell: no update
                q["status"] = "unsure"
                self.emit({"type": "label", "id": qid, "cell": q["cell"], "label": None,
                           "t": t_now})
                continue
            q["label"] = float(y)
            q["status"] = "answered"
            self._refresh()  # with relabel this rebuilds the model, this label included
            if not self._relabels:
                self.model.update(self.Z_obs[q["cell"]], float(y))  # Eqs. (6.4.21)-(6.4.22)
            self.emit({"type": "label", "id": qid, "cell": q["cell"], "label": float(y),
                       "t": t_now})
            got = True
        return got

    # -- motion ----------------------------------------------------------------------------
    def area_of_operations(self, visited: np.ndarray | None = None) -> np.ndarray:
        """``(R, C)`` bool: the cells a plan may use, ``X'_n`` (Sec. 6.4.4), given the cells
        seen (``visited (R, C)`` bool; default: the robot's map now)."""
        return dilate(self.visited if visited is None else visited, self.r_cells)

    def _replan(self, t) -> None:
        cfg = self.cfg
        if not self.stage2 and self.idx >= self.t1_idx:
            self.stage2 = True
        if self.stage2 and ((self.pending and t - self.last_plan_t >= cfg.min_replan_s)
                            or self.plan_i >= len(self.plan_cells)
                            or (cfg.replan_s is not None
                                and t - self.last_plan_t >= cfg.replan_s)):
            self.pending = False
            _Zt, R = self.current_reward_map()
            area = self.area_of_operations()
            keep = self._rest_of_hotspot() if cfg.finish_hotspots else None
            plan = self.planner.plan(R, area, self.pos, self.horizon_cells(t), keep=keep)
            self.reward_map = R
            self.plans.append(dict(t=t, n_hotspots=len(plan.hotspots),
                                   threshold=plan.threshold, length=len(plan)))
            self.emit({"type": "plan", "t": t, "cells": plan.cells,
                       "hotspots": plan.hotspots, "threshold": plan.threshold,
                       "reward_map": R})
            self.plan_cells, self.plan_i, self.last_plan_t = plan.cells, 0, t
            self.plan_segments = plan.segments
            if not len(self.plan_cells):  # nothing worth visiting: head outward
                self.plan_cells = _fallback(self.pos, self.visited, area)
                self.plan_segments = None

    def _rest_of_hotspot(self) -> np.ndarray | None:
        """The cells left of the hotspot coverage the robot is in the middle of, or None."""
        return _rest_of_segment(self.plan_cells, self.plan_segments, self.plan_i)

    def _decide(self, t) -> None:
        """Take labels, maybe send a query, maybe re-plan, at time ``t``."""
        self.pending = self._take_labels(t) or self.pending  # a belief change to plan on
        self._maybe_query(t)
        self._replan(t)

    def _arrive(self, cell, t) -> None:
        """The robot enters ``cell`` at time ``t`` (``plan_i`` already past it if planned)."""
        self.t = t
        self.pos = cell
        if not self.stage2:
            self.idx = self.plan_i
        self.path_cells.append(cell)
        self.path_times.append(t)
        self._observe(cell, t)

    def _after_move(self, cell) -> None:
        """Called once the robot has entered ``cell`` (sample selection samples here)."""

    def step(self) -> bool:
        """Take labels, maybe send a query, maybe re-plan, move one cell; False when over."""
        if self.done:
            return False
        t = self.t
        self._decide(t)
        if self.plan_i >= len(self.plan_cells):
            self.done = True
            return False
        nxt = tuple(int(v) for v in self.plan_cells[self.plan_i])
        dt = step_time(self.pos, nxt, self.cfg, self.cell_m)
        if t + dt > self.cfg.duration_s:
            self.done = True
            return False
        self.plan_i += 1
        self._arrive(nxt, t + dt)
        self._after_move(nxt)
        return True

    @property
    def planned_cells(self) -> np.ndarray:
        """The cells still ahead on the current plan."""
        return np.asarray(self.plan_cells[self.plan_i:]).reshape(-1, 2)

    def result(self) -> MissionResult:
        return MissionResult(len(self.found_t), self.found_t, np.array(self.path_cells),
                             np.array(self.path_times), self.queries, self.plans,
                             self.samples, self.model, asdict(self.cfg))


def _rest_of_segment(cells, segments, i: int) -> np.ndarray | None:
    """``cells[i:]`` up to the end of the hotspot coverage that ``cells[i - 1]`` (where the
    robot stands) and ``cells[i]`` both belong to (``Plan.segments``), or None when the robot
    is not in the middle of one."""
    if segments is None or i == 0 or i >= len(segments) or segments[i] < 0 \
            or segments[i - 1] != segments[i]:
        return None
    same = segments[i:] == segments[i]
    n = len(same) if same.all() else int(np.argmin(same))  # up to the next segment
    return np.asarray(cells[i:i + n])


def _fallback(pos, visited, area) -> np.ndarray:
    """When the reward map is empty, head for the nearest unvisited cell of the area."""
    cand = np.argwhere(area & ~visited)
    if not len(cand):
        cand = np.argwhere(~visited)
    if not len(cand):
        return np.zeros((0, 2), int)
    d = np.abs(cand - np.asarray(pos)).max(1)
    return connect(pos, cand[np.argmin(d)], None)
