"""Mission simulator (Secs. 6.2.3, 6.5.1-6.5.2): adaptive target search and adaptive sample
selection on a cell grid, with a simulated supervisor answering over the acoustic link.

Time runs continuously: each 8-connected step of 1 or sqrt(2) cells takes
``length * cell_m / speed_mps`` seconds.  The robot observes every cell it enters (its class
distribution ``z`` from the semantic source) and gets one unit of reward per distinct cell with
a target (Eq. 6.2.3).  Stage 1 is a boustrophedon coarse survey from a random start; stage 2
follows the hotspot planner, re-planning when a label arrives and when the plan runs out (and,
if ``replan_s`` is set, periodically).  Queries go out whenever the link is idle; the
supervisor's answer is the ground truth ``R(x)``.  Everything random takes the mission's
``numpy.random.Generator``; the same seed gives the same mission.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import ndimage

from .._validate import positive_float, positive_int
from ..errors import ConfigError, ShapeError
from .extrapolate import KNNExtrapolator, OracleExtrapolator
from .link import AcousticLink
from .planner import HotspotPlanner, connect
from .query import QueryContext, make_selector
from .reward import BetaConcentration
from .survey import SURVEYS, extend_survey, random_start, survey_path, survey_spec
from .valuation import PlanValuation, SampleValuation, top_samples

__all__ = ["SURVEYS", "GroundTruthSupervisor", "Mission", "MissionConfig", "MissionResult",
           "SharedState", "StaticSemantics", "run_mission", "semantic_source", "survey_baseline",
           "survey_from"]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class MissionConfig:
    """One mission; defaults are the thesis' (Sec. 6.5.1)."""

    mission: str = "search"  # "search" (6.2.3) or "sample" (6.5.2)
    duration_s: float = 1500.0  # T
    speed_mps: float = 0.5
    bandwidth_bps: float = 13_200.0
    query_bits: float = 400_000.0  # 50 kB JPEG
    selector: str = "ebrm"  # ebrm | recent | diversity | every
    predictor: str = "knn"  # knn | oracle
    lengthscale_m: float = 3.5  # r: the area of operations is X_n dilated by r (6.4.4)
    #: re-plan the search path at least this often in stage 2 (s), as new observations change
    #: the extrapolated map Z~; None (default): only when a label changes the beliefs or the plan
    #: runs out, as Sec. 6.4.4 does.  Each re-plan restarts the hotspot coverage from a new
    #: meta-trajectory; with few labels a 60 s period cost 8 points of gain at 0.825 kbit/s
    #: (over 32 tektite-like worlds) by re-flying cells between hotspots
    replan_s: float | None = None
    resample_s: float = 60.0  # sample selection: re-plan the samples at least this often
    #: on a re-plan mid-way through covering a hotspot, finish it first if it is still above
    #: the new reward threshold (``HotspotPlanner.plan(keep=...)``), instead of leaving it
    #: half-covered for a new meta-trajectory
    finish_hotspots: bool = True
    min_replan_s: float = 5.0  # ... and on a new label at most this often (fast links)
    #: Beta(alpha0, beta0) on every class's target concentration (Eq. 6.4.4; the thesis gives
    #: no values).  A sparse Beta(1, 9) ("targets are rare") is site-dependent for EBRM:
    #: +7 to +22 points on booby at every bandwidth, -4.9 on tektite at 1.65 kbit/s (paired;
    #: README, "Adaptive exploration"); the tables and targets are measured with the flat one
    prior: tuple[float, float] = (1.0, 1.0)
    coarse: tuple[float, float, int] | None = None  # (width m, height m, arms); None: preset
    dense: tuple[float, float, int] | None = None
    sample_budget: int = 150  # B (6.5.2)
    baseline_sample_period_s: float = 10.0
    min_query_value: float = 0.0
    ebrm_samples: int = 16
    #: value a query's label from the time it will arrive (Sec. 6.5.1: a 50 kB image takes 30 s
    #: to 8 min), where the robot will be by then, instead of from the time it is sent
    value_at_arrival: bool = False
    #: ``(width m, height m)`` of an image footprint: a cell then holds a target when the sea
    #: fans inside the image centred on it cover at least ``image_target_fraction`` of it, as
    #: the thesis labelled its sites (Sec. 6.5.1: "more than 5 % of the pixels"); None: a cell
    #: holds a target when a fan is in it (the world's own raster)
    image_targets: tuple[float, float] | None = None
    image_target_fraction: float = 0.05
    #: a fixed map (ground truth) is shown to the robot with its classes in a random order per
    #: mission, as a learned topic model would number them: the presets list sand first, and
    #: Semantic Diversity's class cycle would otherwise query the least interesting classes
    #: first by construction (a semantic *source* such as the live pipeline is never reordered)
    shuffle_classes: bool = True
    #: with a learned (changing) semantic map, rebuild the reward model from every answered
    #: query on the image's *current* class distribution whenever the map is re-read, instead
    #: of applying Eqs. (6.4.21)-(6.4.22) once with the distribution the image had when its
    #: label arrived (topics drift as the model refines); a fixed map is unaffected
    relabel: bool = False

    def __post_init__(self) -> None:
        if self.mission not in ("search", "sample"):
            raise ConfigError(f"mission={self.mission!r}; expected 'search' or 'sample'")
        if self.predictor not in ("knn", "oracle"):
            raise ConfigError(f"predictor={self.predictor!r}; expected 'knn' or 'oracle'")
        for name in ("duration_s", "speed_mps", "bandwidth_bps", "query_bits",
                     "lengthscale_m", "resample_s", "baseline_sample_period_s"):
            positive_float(getattr(self, name), name)
        if self.replan_s is not None:
            positive_float(self.replan_s, "replan_s")
        positive_int(self.sample_budget, "sample_budget")
        if self.image_targets is not None:
            if len(self.image_targets) != 2:
                raise ConfigError(f"image_targets={self.image_targets!r}; expected (width m, "
                                  "height m)")
            for v in self.image_targets:
                positive_float(v, "image_targets")
        if not 0 < self.image_target_fraction <= 1:
            raise ConfigError(f"image_target_fraction={self.image_target_fraction}; expected "
                              "0 < fraction <= 1")
        make_selector(self.selector)  # validates the name


@dataclass
class MissionResult:
    """Outcome and log of one mission.  ``found``: distinct target cells observed (search) or
    sampled (sample selection); ``found_t``: time (s) of each find; ``path``: visited cells in
    order with ``times``; ``queries``: one dict per query (sent, arrival, cell, label, value);
    ``plans``: one dict per re-plan."""

    found: int
    found_t: list
    path: np.ndarray
    times: np.ndarray
    queries: list = field(default_factory=list)
    plans: list = field(default_factory=list)
    samples: list = field(default_factory=list)
    model: BetaConcentration | None = None
    config: dict = field(default_factory=dict)


def _step_time(a, b, cfg: MissionConfig, cell_m: float) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1]) * cell_m / cfg.speed_mps


def image_scale_targets(world, footprint_m: tuple[float, float], fraction: float = 0.05
                        ) -> np.ndarray:
    """``(R, C)`` bool: cells whose image (a ``footprint_m = (width, height)`` rectangle centred
    on the cell, in whole cells, clipped to the site) has at least ``fraction`` of its area
    covered by sea fans, each fan a disc of ``world.config.fan_radius_m`` in its target cell
    (Sec. 6.5.1's labelling rule)."""
    w, h = (positive_float(v, "image footprint") for v in footprint_m)
    if not 0 < fraction <= 1:
        raise ConfigError(f"fraction={fraction}; expected 0 < fraction <= 1")
    cell = world.grid.cell_m
    # the nearest odd number of cells, so that the window is centred on its cell
    size = tuple(2 * max(0, round((v / cell - 1) / 2)) + 1 for v in (h, w))  # (rows, cols)
    fans = ndimage.uniform_filter(np.asarray(world.targets, float), size, mode="constant")
    area = ndimage.uniform_filter(np.ones(world.grid.shape), size, mode="constant")
    cover = fans / area * (np.pi * world.config.fan_radius_m**2) / cell**2
    return cover >= fraction - 1e-12


def mission_targets(world, cfg: MissionConfig) -> np.ndarray:
    """``(R, C)`` bool: the reward map R(x) a mission counts and its supervisor answers from:
    the world's target cells, or the image-scale rule when ``cfg.image_targets`` is set."""
    if cfg.image_targets is None:
        return np.asarray(world.targets, bool)
    return image_scale_targets(world, cfg.image_targets, cfg.image_target_fraction)


class _Sim:
    def __init__(self, world, cfg: MissionConfig, semantic_map: np.ndarray | None):
        self.world, self.cfg = world, cfg
        self.Z = np.asarray(world.fractions if semantic_map is None else semantic_map,
                            np.float64)
        if self.Z.shape[:2] != world.grid.shape:
            raise ShapeError(f"semantic map {self.Z.shape[:2]} does not match the world grid "
                             f"{world.grid.shape}")
        self.targets = mission_targets(world, cfg)
        self.cell_m = world.grid.cell_m
        self.r_cells = max(1, round(cfg.lengthscale_m / self.cell_m))
        self.planner = HotspotPlanner()
        self.extrapolate = (OracleExtrapolator(self.Z) if cfg.predictor == "oracle"
                            else KNNExtrapolator(3))

    def area(self, visited: np.ndarray) -> np.ndarray:
        """``X'_n = X_n (+) B_inf(r)`` (Sec. 6.4.4)."""
        return ndimage.maximum_filter(visited.astype(np.uint8), size=2 * self.r_cells + 1) > 0

    def horizon_cells(self, t: float) -> float:
        return self.cfg.speed_mps * max(self.cfg.duration_s - t, 0.0) / self.cell_m  # (6.4.15)


class StaticSemantics:
    """A semantic map known per cell (ground truth, or a map computed beforehand): the robot
    observes ``Z[cell]`` when it enters the cell."""

    def __init__(self, Z: np.ndarray):
        self.Z = np.asarray(Z, np.float64)
        self.k = self.Z.shape[2]

    def visit(self, cell, t: float) -> None:
        """Nothing to do: the map is fixed."""

    def current(self) -> np.ndarray:
        return self.Z


def semantic_source(world, cfg: MissionConfig, semantic_map, rng: np.random.Generator):
    """A mission's semantic source: ``semantic_map`` itself if it is one (has ``current``),
    else a fixed map (default: the world's class fractions) with its classes in an order
    drawn from ``rng`` when ``cfg.shuffle_classes``."""
    if hasattr(semantic_map, "current"):
        return semantic_map
    Z = np.asarray(world.fractions if semantic_map is None else semantic_map)
    if cfg.shuffle_classes:  # drawn after the start cell: baselines keep their start
        Z = Z[..., rng.permutation(Z.shape[-1])]
    return StaticSemantics(Z)


@dataclass
class SharedState:
    """The part of a mission's state that robots of a fleet may hold in common: the reward
    model (every answered label), the map of seen cells (``visited (R, C)`` bool and their
    class distributions ``Z_obs (R, C, k)``, with ``n_seen`` cells) and the acoustic link."""

    model: BetaConcentration
    visited: np.ndarray
    Z_obs: np.ndarray
    link: AcousticLink
    n_seen: int = 0

    @classmethod
    def alone(cls, shape: tuple[int, int], k: int, cfg: MissionConfig) -> SharedState:
        """Fresh state for one robot: flat map, prior beliefs, an idle link."""
        return cls(BetaConcentration(k, *cfg.prior), np.zeros(shape, bool),
                   np.zeros((*shape, k)), AcousticLink(cfg.bandwidth_bps, cfg.query_bits))


def survey_baseline(world, cfg: MissionConfig, rng: np.random.Generator) -> MissionResult:
    """The pre-planned survey of the same duration from the same random start: the coarse
    survey then the dense one (Sec. 6.5.2's path), truncated at T; if that ends before T (the
    longer missions), further passes over the dense survey's area with legs offset between
    the earlier ones (van der Corput fractions of the leg spacing) keep it seeing new cells.
    For sample selection the baseline samples once every ``baseline_sample_period_s``."""
    return survey_from(world, cfg, random_start(world, rng))


def survey_from(world, cfg: MissionConfig, start: tuple[int, int],
                strip: tuple[int, int] | None = None) -> MissionResult:
    """:func:`survey_baseline` from a given ``start`` cell; ``strip = (i, n)``: robot ``i`` of
    a fleet of ``n`` flies its strip of the surveys (:func:`.survey.rect_cells`)."""
    coarse, dense = survey_spec(world, cfg)
    path, _ = survey_path(world, start, coarse, dense, strip)
    path = extend_survey(world, cfg, path, dense, strip)
    sim = _Sim(world, cfg, None)
    t, pos = 0.0, start
    seen = {start}
    cells, times, found_t, samples = [start], [0.0], [], []
    next_sample = cfg.baseline_sample_period_s
    if cfg.mission == "search" and sim.targets[start]:
        found_t.append(0.0)
    for cell in map(tuple, path):
        dt = _step_time(pos, cell, cfg, sim.cell_m)
        if t + dt > cfg.duration_s:
            break
        t += dt
        pos = cell
        cells.append(cell)
        times.append(t)
        if cfg.mission == "search" and cell not in seen and sim.targets[cell]:
            found_t.append(t)
        seen.add(cell)
        if cfg.mission == "sample" and t >= next_sample and len(samples) < cfg.sample_budget:
            next_sample += cfg.baseline_sample_period_s
            if cell not in samples:
                samples.append(cell)
                if sim.targets[cell]:
                    found_t.append(t)
    return MissionResult(len(found_t), found_t, np.array(cells), np.array(times),
                         samples=samples, config=asdict(cfg))


class GroundTruthSupervisor:
    """The simulated supervisor (Sec. 6.5.1): answers each query, as soon as its image has
    arrived, with the ground truth ``R(x)`` (or ``answer(cell)`` if given)."""

    def __init__(self, targets: np.ndarray, answer=None):
        self.targets = np.asarray(targets, bool)
        self.answer = answer
        self._ready: list = []

    def deliver(self, query: dict) -> None:
        cell = tuple(query["cell"])
        y = self.answer(cell) if self.answer else self.targets[cell]
        self._ready.append((query["id"], float(y)))

    def answers(self, t: float) -> list:
        """``(query id, label)`` pairs answered by time ``t``; label ``None`` means unsure."""
        out, self._ready = self._ready, []
        return out


def as_supervisor(supervisor, targets: np.ndarray):
    """``supervisor`` if it has the protocol (``deliver``, ``answers``), else a
    :class:`GroundTruthSupervisor` of ``targets (R, C)`` bool answering with ``supervisor(cell)``
    when it is a plain callable, or the truth when it is None."""
    if supervisor is None or (callable(supervisor) and not hasattr(supervisor, "deliver")):
        return GroundTruthSupervisor(targets, supervisor)
    return supervisor


class Mission:
    """One adaptive mission, advanced a step (one cell) at a time by :meth:`step`.

    Parameters
    ----------
    world : :class:`~reefscout.world.ReefWorld` (grid, ground-truth targets)
    cfg : the mission's configuration
    rng : the mission's generator: start cell (drawn first, so a survey baseline run with the
        same seed starts at the same cell), random query candidates
    semantic_map : ``(R, C, k)`` class distributions the robot observes (default: the world's
        ground-truth class fractions), or a *semantic source* with ``k``, ``visit(cell, t)``
        (told of every cell entered) and ``current() -> (R, C, k)`` (the map as it now
        stands; re-read at every query decision and re-plan): the full perception pipeline
        of :mod:`reefscout.explore.pipeline` is one
    supervisor : an object with ``deliver(query)`` (the query's image has arrived) and
        ``answers(t) -> [(query id, label 0/1 or None for unsure)]``; default
        :class:`GroundTruthSupervisor`.  A plain ``callable(cell) -> 0/1`` is accepted too.
    observer : optional ``callable(event: dict)`` told of queries, labels and plans as they
        happen (the supervisor web app and the demo report listen here)
    """

    def __init__(self, world, cfg: MissionConfig, rng: np.random.Generator, *,
                 semantic_map=None, supervisor=None, observer=None) -> None:
        start = random_start(world, rng)
        g_sel = rng.spawn(1)[0]
        source = semantic_source(world, cfg, semantic_map, rng)
        self._setup(world, cfg, start, g_sel, source, supervisor, observer)

    def _setup(self, world, cfg: MissionConfig, start, g_sel: np.random.Generator, source,
               supervisor, observer, *, shared: SharedState | None = None,
               strip: tuple[int, int] | None = None) -> None:
        """Build the mission's state from its random draws (``start`` cell, the selector's
        generator ``g_sel``) and its semantic ``source``.  ``shared``: beliefs, map and link
        held with other robots (:mod:`reefscout.fleet`); None for a robot alone.  ``strip``:
        the robot's share of the coarse survey (:func:`~reefscout.explore.survey.rect_cells`)."""
        self.world, self.cfg = world, cfg
        self.start = start
        self._g_sel = g_sel
        self.source = source
        self.sim = _Sim(world, cfg, self.source.current())
        coarse, dense = survey_spec(world, cfg)
        self.stage1, self.t1_idx = survey_path(world, self.start, coarse,
                                                dense if cfg.mission == "sample" else None,
                                                strip)
        k = self.source.k
        R_, C_ = world.grid.shape
        shared = shared if shared is not None else SharedState.alone(world.grid.shape, k, cfg)
        self.shared = shared
        self.model = shared.model
        self._relabels = cfg.relabel and not isinstance(self.source, StaticSemantics)
        self.selector = make_selector(cfg.selector, **({"n_samples": cfg.ebrm_samples,
                                                        "min_value": cfg.min_query_value}
                                                       if cfg.selector == "ebrm" else {}))
        self.link = shared.link
        self.supervisor = as_supervisor(supervisor, self.sim.targets)
        self.emit = observer or (lambda event: None)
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

    # -- perception and beliefs ------------------------------------------------------------
    def _observe(self, cell, t_now) -> None:
        self.source.visit(cell, t_now)
        if not self.visited[cell]:
            self.visited[cell] = True
            self.Z_obs[cell] = self.source.current()[cell]
            n = len(self.obs_cells)
            self._cell_rc[n], self._avail[n] = cell, True
            self.obs_cells.append(cell)
            self.shared.n_seen += 1
            if self.cfg.mission == "search" and self.sim.targets[cell]:
                self.found_t.append(t_now)

    def _refresh(self) -> None:
        """Re-read the semantic map at the visited cells (a learned map keeps changing)."""
        if not isinstance(self.source, StaticSemantics):
            self.Z_obs[self.visited] = self.source.current()[self.visited]
            if self.cfg.predictor == "oracle":
                self.sim.extrapolate = OracleExtrapolator(self.source.current())
        if self._relabels:
            self.model = BetaConcentration(self.model.k, *self.cfg.prior)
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
        return Zt, np.where(self.visited, 0.0, Zt @ self.model.mean)

    def _extrapolated(self) -> np.ndarray:
        """``Z~`` (Eq. 6.4.10) now; callers must not write to it.  With a fixed map it
        changes only when a new cell is seen, so it is kept until then (a re-plan and a
        query decision at the same step share it); a learned map changes on every refresh
        and is never kept."""
        key = self.shared.n_seen  # cells seen by every robot holding this map
        static = isinstance(self.source, StaticSemantics)
        if static and self._zt is not None and self._zt[0] == key:
            return self._zt[1]
        Zt = self.sim.extrapolate(self.Z_obs, self.visited)
        if static:
            self._zt = (key, Zt)
        return Zt

    def _walk(self, pos, cells, vis: np.ndarray, t0: float, t_until: float = np.inf):
        """Follow ``cells`` from ``pos`` at time ``t0`` until ``t_until``, marking ``vis``;
        returns ``(position, time, steps taken)`` where the walk stopped."""
        t, n = t0, 0
        for c in cells:
            c = (int(c[0]), int(c[1]))
            dt = _step_time(pos, c, self.cfg, self.sim.cell_m)
            if t + dt > t_until:
                break
            t += dt
            pos = c
            vis[c] = True
            n += 1
        return pos, t, n

    def _valuation(self, t_now) -> PlanValuation | SampleValuation:
        """Where plans are valued for a query sent at ``t_now`` (sample selection:
        :meth:`_sample_valuation`).  Its label can only change
        plans made once it has arrived (``t_now + link.transfer_s``) and, while the coarse
        survey runs, once the survey is over: the robot's position, visited cells and horizon
        are taken at that time, following its current intentions until then (the rest of the
        survey, then the plan it would make with its current reward model).  With
        ``value_at_arrival=False`` the transfer time is ignored (the label is valued as if it
        arrived at once).  The counterfactual plans are made as the robot would make them:
        finishing the hotspot it will be in the middle of (``finish_hotspots``)."""
        if self.cfg.mission == "sample":
            return self._sample_valuation(t_now)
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
                plan = PlanValuation(self.sim, Zt, vis, pos, self.sim.horizon_cells(t),
                                     area=self.area_of_operations(vis))._plan(self.model)
                cells, segs = plan.cells, plan.segments
        start = pos
        pos, t, n = self._walk(pos, cells, vis, t, t_ready)
        keep = None
        if cfg.finish_hotspots and segs is not None:  # the robot's cell first, then the plan
            keep = _rest_of_segment(np.vstack([np.asarray(start)[None], cells]),
                                    np.concatenate([[seg0], segs]), n + 1)
        return PlanValuation(self.sim, Zt, vis, pos, self.sim.horizon_cells(max(t, t_ready)),
                             keep, area=self.area_of_operations(vis))

    def _sample_valuation(self, t_now) -> SampleValuation:
        """Where sample plans are valued for a query sent at ``t_now`` (Sec. 6.5.2).  The
        robot samples only on the fixed path after the coarse survey, and until the label
        arrives its current belief allocates the samples: the label can change only the
        samples at cells the path first reaches after that (and before the mission ends),
        with the budget the current belief leaves for them."""
        cfg = self.cfg
        Zt = self._extrapolated()
        t_ready = t_now + self.link.transfer_s if cfg.value_at_arrival else t_now
        pos, t = self.pos, t_now
        if self.idx < self.t1_idx:  # no samples during the coarse survey
            pos, t, _ = self._walk(pos, self.stage1[self.idx:self.t1_idx],
                                   self.visited.copy(), t_now)
        ahead = np.asarray(self.stage1[max(self.idx, self.t1_idx):]).reshape(-1, 2)
        steps = np.hypot(*np.diff(np.vstack([np.asarray(pos)[None], ahead]), axis=0).T)
        when = t + np.cumsum(steps) * self.sim.cell_m / cfg.speed_mps
        ahead, when = ahead[when <= cfg.duration_s], when[when <= cfg.duration_s]
        flat, first = np.unique(np.ravel_multi_index(ahead.T, self.visited.shape),
                                return_index=True)  # distinct cells, ascending
        when = when[first]
        if self.samples:
            free = ~np.isin(flat, np.ravel_multi_index(np.array(self.samples).T,
                                                       self.visited.shape))
            flat, when = flat[free], when[free]
        left = cfg.sample_budget - len(self.samples)
        R = Zt.reshape(-1, Zt.shape[-1])[flat] @ self.model.mean
        before = when <= t_ready
        committed = np.zeros(len(flat), bool)
        committed[top_samples(R, left)] = True  # the current belief's plan
        return SampleValuation(Zt, flat[~before], left - int((committed & before).sum()))

    # -- queries ---------------------------------------------------------------------------
    def _maybe_query(self, t_now) -> None:
        if not self.link.idle(t_now) or not self.available.any():
            return
        self._refresh()
        ctx = QueryContext(t_now, self._obs_z(), self.available.copy(), self.model, None,
                           self.n_sent)
        if self.cfg.selector == "ebrm":
            ctx.valuation = self._valuation(t_now)
        dec = self.selector.select(ctx, self._g_sel)
        if dec.index is None:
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
        return self.sim.area(self.visited if visited is None else visited)

    def _replan(self, t) -> None:
        cfg, sim = self.cfg, self.sim
        if cfg.mission == "search":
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
                plan = sim.planner.plan(R, area, self.pos, sim.horizon_cells(t), keep=keep)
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
        elif self.idx >= self.t1_idx and ((self.pending and t - self.last_plan_t
                                           >= cfg.min_replan_s)
                                          or t - self.last_plan_t >= cfg.resample_s):
            self.pending = False
            self.last_plan_t = t
            self._refresh()
            _plan_samples(sim, self.model, self.Z_obs, self.visited, self.stage1, self.idx, t,
                          cfg, self.samples)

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
        dt = _step_time(self.pos, nxt, self.cfg, self.sim.cell_m)
        if t + dt > self.cfg.duration_s:
            self.done = True
            return False
        self.plan_i += 1
        self._arrive(nxt, t + dt)
        if self.cfg.mission == "sample" and self.idx >= self.t1_idx:
            _collect(self.sim, nxt, self.t, self.samples, self.found_t, self.cfg)
        return True

    @property
    def planned_cells(self) -> np.ndarray:
        """The cells still ahead on the current plan."""
        return np.asarray(self.plan_cells[self.plan_i:]).reshape(-1, 2)

    def result(self) -> MissionResult:
        return MissionResult(len(self.found_t), self.found_t, np.array(self.path_cells),
                             np.array(self.path_times), self.queries, self.plans,
                             self.samples, self.model, asdict(self.cfg))


def run_mission(world, cfg: MissionConfig, rng: np.random.Generator, *,
                semantic_map=None, supervisor=None, observer=None) -> MissionResult:
    """Simulate one adaptive mission to its end (see :class:`Mission` for the parameters)."""
    m = Mission(world, cfg, rng, semantic_map=semantic_map, supervisor=supervisor,
                observer=observer)
    while m.step():
        pass
    return m.result()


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


# -- sample selection (Sec. 6.5.2) ---------------------------------------------------------
def _plan_samples(sim, model, Z_obs, visited, path, idx, t, cfg, samples) -> None:
    """delta_n: the samples taken plus the best remaining cells ahead on the fixed path that
    can still be reached by T, by expected reward (Eq. 6.5.1, greedy)."""
    Zt = sim.extrapolate(Z_obs, visited)
    R = Zt @ model.mean
    ahead = path[idx:]
    steps = np.linalg.norm(np.diff(np.vstack([path[max(idx - 1, 0)][None], ahead]), axis=0),
                           axis=1) * sim.cell_m / cfg.speed_mps
    reach = ahead[t + np.cumsum(steps) <= cfg.duration_s]
    uniq = np.unique(reach, axis=0) if len(reach) else reach
    taken = set(samples)
    cand = [tuple(c) for c in uniq if tuple(c) not in taken]
    left = cfg.sample_budget - len(samples)
    if left <= 0 or not cand:
        sim.planned_samples = set()
        return
    vals = np.array([R[c] for c in cand])
    top = top_samples(vals, left)
    sim.planned_samples = {cand[i] for i in top}


def _collect(sim, pos, t, samples, found_t, cfg) -> None:
    if pos in getattr(sim, "planned_samples", set()) and pos not in samples \
            and len(samples) < cfg.sample_budget:
        samples.append(pos)
        sim.planned_samples.discard(pos)
        if sim.targets[pos]:
            found_t.append(t)
