"""Onboard autonomy for a real vehicle: the adaptive target search of
:class:`~reefscout.explore.mission.Mission`, driven by the vehicle's own positions and camera
frames instead of the simulator (DESIGN.md: the simulator and a robot drive the same objects;
only the frame source and the supervisor differ).

The vehicle's software runs a loop like this (times in s from the mission's start, positions
in the grid's world metres)::

    ex = Explorer(grid, MissionConfig(bandwidth_bps=1650), rng=np.random.default_rng(0),
                  start_xy=vehicle.xy())
    while True:
        for frame in camera.new_frames():     # posed RGB-D frames (reefscout.frame.Frame)
            ex.add_frame(frame)
        if not ex.update(clock.t(), vehicle.xy()):
            break                             # time is up, or nothing is left to plan
        vehicle.steer_to(ex.waypoints()[:1])  # (N, 2) world xy of the plan ahead
        for q in ex.outbox():                 # at most one query is in flight at a time
            modem.send(q["id"], q["image"])   # the 50 kB JPEG of the query's cell
        for qid, y in modem.labels():         # the scientist's answers: 1, 0 or None (unsure)
            ex.label(qid, y)

``update`` records the vehicle's cell (call it at least once per cell the vehicle enters: a
cell counts as seen when the vehicle reports it), takes the labels given since the last call,
lets the query selector (EBRM by default, Sec. 6.4.5) choose an image when the modelled link
is free, and re-plans (two-stage hotspot planner, Sec. 6.4.4).  The link is modelled as in the
simulator: one query in flight, ``400 kbit / bandwidth_bps`` seconds each (``cfg``); the
query's value accounts for that delay.  Frames go through a
:class:`~reefscout.explore.pipeline.FramePipeline` (DeepSeeColor calibrated on the first
frames, then the online topic model) unless ``semantics`` gives another source.

Flown with frames rendered from a synthetic reef and labels from its ground truth, an
``Explorer`` makes exactly the decisions of the simulated ``Mission`` with a
:class:`~reefscout.explore.pipeline.PerceptionPipeline` (tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import generator
from ..errors import ConfigError, InputError, ValueRangeError
from .mission import Mission, MissionConfig, SharedState
from .pipeline import FramePipeline

__all__ = ["Explorer", "LabelInbox", "Site"]


@dataclass(frozen=True)
class _SiteConfig:
    name: str
    width_m: float
    height_m: float
    fan_radius_m: float = 0.0


class Site:
    """The area of operations of a real mission: a grid, and nothing known of what is in it
    (no habitats, no targets: the mission learns both)."""

    def __init__(self, grid, name: str = "site") -> None:
        self.grid = grid
        self.config = _SiteConfig(name, grid.cols * grid.cell_m, grid.rows * grid.cell_m)
        self.targets = np.zeros(grid.shape, bool)

    @property
    def fractions(self) -> np.ndarray:
        raise ConfigError("a real site has no ground-truth habitat map; the explorer needs a "
                          "semantic source (default: a FramePipeline fed with add_frame)")


class LabelInbox:
    """The supervisor protocol of :class:`Mission` fed by the vehicle's software: labels put
    here reach the mission at its next update."""

    def __init__(self) -> None:
        self._ready: list = []

    def deliver(self, query: dict) -> None:
        """Nothing to do: the vehicle's modem carries the image."""

    def put(self, qid: int, label: float | None) -> None:
        self._ready.append((int(qid), label))

    def answers(self, t: float) -> list:
        out, self._ready = self._ready, []
        return out


class Explorer(Mission):
    """Adaptive target search on a real vehicle (see the module doc for the loop).

    Parameters
    ----------
    grid : :class:`~reefscout.grid.GridSpec` of the area of operations (the vehicle stays in it)
    cfg : the mission's configuration (target search; ``duration_s`` is the time budget T)
    rng : generator of the query selector's random candidates (and of the default frame
        pipeline's topic sampler)
    start_xy : the vehicle's world position at the start, metres
    semantics : semantic source (``k``, ``visit(cell, t)``, ``current() -> (R, C, k)``; with
        ``add(frame)`` if frames are to be given to it); default a :class:`FramePipeline`
    observer : optional ``callable(event: dict)`` told of queries, deliveries, labels and
        plans, as :class:`Mission` tells it
    name : the site's name (the survey's size comes from ``cfg.coarse`` or from the grid)
    selector, planner, extrapolator, reward_model : the robot's parts, as
        :class:`~reefscout.explore.mission.Mission` takes them (default: those ``cfg`` names)
    """

    def __init__(self, grid, cfg: MissionConfig | None = None, *, rng: np.random.Generator,
                 start_xy, semantics=None, observer=None, name: str = "site", selector=None,
                 planner=None, extrapolator=None, reward_model=None) -> None:
        rng = generator(rng)
        cfg = cfg or MissionConfig()
        if cfg.mission != "search":
            raise ConfigError(f"mission={cfg.mission!r}: the onboard explorer flies target "
                              "search ('search')")
        if cfg.predictor == "oracle":
            raise ConfigError("predictor='oracle' needs the true map; a real vehicle uses 'knn'")
        site = Site(grid, name)
        start = self._cell(grid, start_xy, "start_xy")
        g_sel = rng.spawn(1)[0]
        if semantics is None:
            semantics = FramePipeline(grid, rng=rng.spawn(1)[0])
        self.inbox = LabelInbox()
        self._outbox: list = []
        self._observer = observer
        shared = None if reward_model is None else SharedState.alone(
            grid.shape, semantics.k, cfg, reward_model)
        self._setup(site, cfg, start, g_sel, semantics, self.inbox, self._event, shared=shared,
                    selector=selector, planner=planner, extrapolator=extrapolator)

    @staticmethod
    def _cell(grid, xy, name: str) -> tuple[int, int]:
        xy = np.asarray(xy, np.float64)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise InputError(f"{name}={xy.tolist()}; expected a finite world position (x, y) "
                             "in metres")
        cell = grid.world_to_cell(xy)
        if not grid.contains(cell):
            raise ValueRangeError(f"{name}={tuple(xy.tolist())} m lies outside the area of "
                                  f"operations (the grid's {grid.shape} cells of {grid.cell_m} "
                                  f"m from {tuple(grid.origin_xy)})")
        return int(cell[0]), int(cell[1])

    def _event(self, ev: dict) -> None:
        if ev["type"] == "query":
            images = getattr(self.source, "images", {})
            cell = tuple(ev["cell"])
            self._outbox.append({
                "id": ev["id"], "cell": cell,
                "xy": tuple(self.world.grid.cell_to_world(np.array(cell)).tolist()),
                "value": ev["value"], "sent_s": ev["sent_s"], "arrival_s": ev["arrival_s"],
                "image": images[cell][0] if cell in images else None})
        if self._observer is not None:
            self._observer(ev)

    # -- the vehicle's side ------------------------------------------------------------------
    def add_frame(self, frame) -> None:
        """Give the semantic source one posed RGB-D frame (:class:`~reefscout.frame.Frame`)."""
        if not hasattr(self.source, "add"):
            raise ConfigError(f"the semantic source {type(self.source).__name__} takes no "
                              "frames")
        self.source.add(frame)

    def update(self, t_s: float, xy) -> bool:
        """The vehicle is at world ``xy`` (m) at mission time ``t_s`` (s): record its cell,
        take the labels given since the last call, maybe choose a query, maybe re-plan.
        Returns False once the mission is over (time is up or nothing is left to plan)."""
        if self.done:
            return False
        t = float(t_s)
        if not np.isfinite(t) or t < self.t:
            raise ValueRangeError(f"t_s={t_s}; expected a finite time >= the last update's "
                                  f"{self.t} s")
        cell = self._cell(self.world.grid, xy, "xy")
        self.t = t
        if cell != self.pos:
            ahead = np.asarray(self.plan_cells[self.plan_i:]).reshape(-1, 2)
            hit = np.flatnonzero((ahead == cell).all(1))
            if len(hit):  # on the plan: the cells before it are passed
                self.plan_i += int(hit[0]) + 1
            self._arrive(cell, t)
        if t >= self.cfg.duration_s:
            self.done = True
            return False
        self._decide(t)
        if self.plan_i >= len(self.plan_cells):
            self.done = True
            return False
        return True

    def waypoints(self) -> np.ndarray:
        """``(N, 2)`` world ``(x, y)`` in metres of the cells still ahead on the plan."""
        return self.world.grid.cell_to_world(self.planned_cells).reshape(-1, 2)

    def outbox(self) -> list[dict]:
        """The queries chosen since the last call, to send over the link: ``id``, ``cell``,
        ``xy`` (m), ``value`` (expected targets the label gains), ``sent_s``, ``arrival_s``
        (when the modelled link delivers it) and ``image`` (its 50 kB JPEG, or None when the
        source keeps no images)."""
        out, self._outbox = self._outbox, []
        return out

    def label(self, query_id: int, label: float | None) -> None:
        """The scientist's answer to query ``query_id``: 1 (interesting), 0 (not) or None
        (unsure: no update).  It takes effect at the next :meth:`update`."""
        if label is not None and label not in (0, 1):
            raise ValueRangeError(f"label={label!r}; expected 1, 0 or None (unsure)")
        qid = int(query_id)
        if not 0 <= qid < len(self.queries):
            raise InputError(f"query_id={query_id}: no such query (sent so far: "
                             f"{len(self.queries)})")
        self.inbox.put(qid, None if label is None else float(label))
