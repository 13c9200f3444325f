"""Fleet experiment (`reefscout fleet reproduce`): how many more targets several robots find
than the same robots flying the pre-planned survey, by what they share (labels, map, link;
:mod:`reefscout.fleet`).  The thesis has no fleet table; this measures the design of
:mod:`reefscout.fleet` on the Table 6.2 site.

Missions are paired: mission ``i`` of every cell with the same number of robots uses the same
generator, so its robots start at the same cells whatever they share, and its baseline
(:func:`~reefscout.fleet.fleet_survey_baseline`) is the same survey.  Rows also give, per
sharing mode, the paired difference to independent robots (``sharing="none"``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .._plot import pyplot
from ..errors import ConfigError
from ..explore.mission import MissionConfig, mission_targets
from ..fleet import SHARING, FleetConfig, fleet_survey_baseline, run_fleet
from ..io.files import write_json
from ..parallel import run_jobs
from ..runinfo import run_metadata
from ..world.reef import generate_world
from .explore import SELECTOR_NAMES, WORLD_SEED, _mission_rng
from .output import ExperimentOutput, mean_half

__all__ = ["FleetCell", "fleet_cells", "run_fleet_experiment", "write_fleet_report"]


@dataclass(frozen=True)
class FleetCell:
    """One cell: a fleet of ``n_robots`` sharing ``sharing`` on ``world``, target search of
    ``duration_s`` with ``selector`` at ``bandwidth_bps`` (the whole channel's)."""

    world: str
    n_robots: int
    sharing: str
    selector: str
    bandwidth_bps: float
    predictor: str = "knn"
    duration_s: float = 1500.0
    claim_plans: bool = True  # FleetConfig's
    split_survey: bool = True
    #: semantic map: ``truth`` (the world's classes), ``pipeline`` (each robot's own perception
    #: pipeline, topics fused by CLEAR: :class:`~reefscout.fleet.FusedSemantics`) or
    #: ``pipeline-unfused`` (the same, each robot's topic numbers taken at face value)
    source: str = "truth"
    #: the robots' model: the thesis' by default (``MissionConfig.thesis``: the fixed Beta
    #: prior, observed at the cell), what docs/guide/fleet.md's tables were measured with;
    #: ``"default"``: :class:`MissionConfig`'s defaults (the learned prior, image features)
    model: str = "thesis"

    def semantic_map(self, world, seed: int, i: int):
        """The fleet's semantic map for mission ``i`` (None: the world's classes).  The
        pipelines draw from generators of their own, so the robots' starts stay paired."""
        if self.source == "truth":
            return None
        from ..explore.pipeline import PerceptionPipeline
        from ..fleet import FusedSemantics

        pipes = [PerceptionPipeline(world, keep_images=False,
                                    rng=np.random.default_rng([seed, i, 4099, r]))
                 for r in range(self.n_robots)]
        return FusedSemantics(pipes, method="clear" if self.source == "pipeline" else "id")

    def configs(self) -> tuple[MissionConfig, FleetConfig]:
        if self.model not in ("thesis", "default"):
            raise ConfigError(f"model={self.model!r}; expected 'thesis' or 'default'")
        make = MissionConfig.thesis if self.model == "thesis" else MissionConfig
        return (make(duration_s=self.duration_s, selector=self.selector,
                     predictor=self.predictor, bandwidth_bps=self.bandwidth_bps),
                FleetConfig(self.n_robots, self.sharing, self.claim_plans, self.split_survey))


#: semantic maps a fleet cell can fly on (:attr:`FleetCell.source`)
SOURCES = ("truth", "pipeline", "pipeline-unfused")


def fleet_cells(worlds=("tektite",), n_robots=(1, 2, 4), sharings=SHARING,
                selectors=("ebrm", "recent"), bandwidths=(3300.0,), predictor="knn",
                duration_s: float = 1500.0, claim_plans: bool = True,
                split_survey: bool = True, sources=("truth",)) -> list[FleetCell]:
    """Every combination; a fleet of one robot is run once (sharing means nothing there,
    nor fusing with nobody: its pipeline cell is flown as ``pipeline``)."""
    for n in n_robots:
        FleetConfig(int(n))  # validates
    for s in sharings:
        FleetConfig(1, s)
    for src in sources:
        if src not in SOURCES:
            raise ConfigError(f"source {src!r}; expected one of {list(SOURCES)}")
    one = [s for s in sources if s != "pipeline-unfused"] or ["pipeline"]
    return [FleetCell(w, int(n), s, sel, float(b), predictor, float(duration_s), claim_plans,
                      split_survey, src)
            for w in worlds for sel in selectors for b in bandwidths for n in n_robots
            for s in (sharings if n > 1 else sharings[-1:])
            for src in (sources if n > 1 else one)]


def _chunk(params, rng):
    """Missions ``i0, i0 + 1, ...`` of one cell: (fleet found, survey found, queries, s)."""
    cell, seed, i0, n, world_seed = params
    cfg, fcfg = cell.configs()
    world = generate_world(cell.world, world_seed)
    out = []
    for i in range(i0, i0 + n):
        t0 = time.perf_counter()
        res = run_fleet(world, cfg, fcfg, _mission_rng(seed, i),
                        semantic_map=cell.semantic_map(world, seed, i))
        base = fleet_survey_baseline(world, cfg, fcfg, _mission_rng(seed, i))
        out.append((res.found, base.found, len(res.queries), time.perf_counter() - t0))
    return out


def run_fleet_experiment(out: Path, *, cells: list[FleetCell] | None = None,
                         missions: int = 100, seed: int = 0, chunk: int = 10,
                         world_seed: int = WORLD_SEED, cluster: str | None = None,
                         progress=None, fresh: bool = False) -> Path:
    """Run every cell with ``missions`` missions; resumable like the Tables 6.1-6.2 run
    (``out/jobs.sqlite``, one entry per chunk of ``chunk`` missions)."""
    cells = cells or fleet_cells()
    if missions < 2:
        raise ConfigError("at least 2 missions per cell are needed for an interval")
    jobs = [(c, seed, i, min(chunk, missions - i), world_seed)
            for i in range(0, missions, chunk) for c in cells]
    store = Path(out) / "jobs.sqlite"
    if fresh:
        store.unlink(missing_ok=True)
    exp = ExperimentOutput(out, "fleet", seed, {"missions_per_cell": missions,
                                                "world_seed": world_seed,
                                                "cells": [c.__dict__ for c in cells]})
    res = run_jobs(_chunk, jobs, seed=seed, cluster=cluster,
                   backend="process" if len(jobs) > 1 else "serial", checkpoint=store,
                   keys=[repr(j) for j in jobs],
                   progress=(lambda d, t: progress(f"fleets: {d}/{t} chunks")) if progress
                   else None)
    by_cell: dict = {}
    for (c, *_), r in zip(jobs, res, strict=True):
        by_cell.setdefault(c, []).extend(r)
    arrs = {c: np.array(by_cell[c], float) for c in cells}
    per_mission = []
    for c in cells:
        arr = arrs[c]
        fleet, survey = arr[:, 0], arr[:, 1]
        # paired by mission; undefined (NaN) where the survey found nothing in every mission
        inc = (100 * (fleet - survey) / survey.mean() if survey.mean() > 0
               else np.full(len(fleet), np.nan))
        m, half = mean_half(inc)
        ref = next((d for d in cells if d == replace(c, sharing="none")), None)
        vs = ""
        if ref is not None and ref != c:
            d_m, d_half = mean_half(inc - 100 * (arrs[ref][:, 0] - survey)
                                    / max(survey.mean(), 1e-300))
            vs = f"{d_m:+.1f} +- {d_half:.1f}"
        exp.add(world=c.world, predictor=c.predictor, selector=SELECTOR_NAMES[c.selector],
                kbps=c.bandwidth_bps / 1000, robots=c.n_robots, sharing=c.sharing,
                source=c.source,
                claims=c.claim_plans, split_survey=c.split_survey,
                increase_pct=m, ci95=f"[{m - half:.1f}, {m + half:.1f}]",
                vs_independent=vs, targets=float(fleet.mean()),
                survey_targets=float(survey.mean()), queries=float(arr[:, 2].mean()),
                missions=len(arr), s_per_mission=float(arr[:, 3].mean()), lo=m - half,
                hi=m + half)
        per_mission += [dict(world=c.world, selector=c.selector, kbps=c.bandwidth_bps / 1000,
                             robots=c.n_robots, sharing=c.sharing, source=c.source,
                             mission_index=i,
                             targets=int(a), survey_targets=int(b), queries=int(q))
                        for i, (a, b, q) in enumerate(arr[:, :3])]
    _plot(exp)
    exp.write_rows("missions.csv", per_mission)
    return exp.save("Fleet: % more targets than the same robots flying the pre-planned survey",
                    columns=["world", "predictor", "selector", "kbps", "robots", "sharing",
                             "source", "claims", "split_survey", "increase_pct", "ci95",
                             "vs_independent", "targets", "survey_targets", "queries",
                             "missions", "s_per_mission"],
                    notes="Increase = 100 (fleet - survey) / mean(survey) per mission, paired "
                          "by start cells; vs_independent: paired difference (points) to the "
                          "same robots sharing nothing, with its 95 % half-width.  Distinct "
                          "target cells count once for the fleet.  Source: the semantic map, "
                          "the world's ground truth (truth) or each robot's perception "
                          "pipeline with its topics fused by CLEAR (pipeline) or taken at "
                          "face value (pipeline-unfused); synthetic preset, world seed "
                          f"{world_seed}.")


def _plot(exp: ExperimentOutput) -> None:
    plt = pyplot()
    groups = sorted({(r["world"], r["selector"], r["kbps"]) for r in exp.rows})
    fig, axes = plt.subplots(1, len(groups), figsize=(4.5 * len(groups), 3.6), squeeze=False)
    for ax, (w, sel, kbps) in zip(axes[0], groups, strict=True):
        rows = [r for r in exp.rows if (r["world"], r["selector"], r["kbps"]) == (w, sel, kbps)]
        sources = sorted({r["source"] for r in rows}, key=SOURCES.index)
        for src in sources:
            one = [r for r in rows if r["robots"] == 1 and
                   r["source"] == ("pipeline" if src == "pipeline-unfused" else src)]
            for sharing in SHARING:
                rs = sorted(one + [r for r in rows if r["sharing"] == sharing
                                   and r["source"] == src and r["robots"] > 1],
                            key=lambda r: r["robots"])
                if len(rs) < 2:
                    continue
                ax.errorbar([r["robots"] for r in rs], [r["increase_pct"] for r in rs],
                            yerr=[r["increase_pct"] - r["lo"] for r in rs], marker="o",
                            capsize=3,
                            label=sharing if len(sources) == 1 else f"{sharing}, {src}")
        ax.set_xticks(sorted({r["robots"] for r in rows}))
        ax.set(title=f"{w}, {sel}, {kbps:g} kbit/s", xlabel="robots",
               ylabel="% more targets than the survey")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.legend(title="sharing", fontsize=8)
    fig.tight_layout()
    fig.savefig(exp.figure_path("fleet_gain.png"), dpi=120)
    plt.close(fig)


def write_fleet_report(out: Path, world, cfg: MissionConfig, fcfg: FleetConfig, res, base, *,
                       seed: int, inputs: dict | None = None) -> Path:
    """``fleet.png`` (every robot's path over the targets, queries marked; the fleet's and
    the survey's targets over time), ``log.json`` (configs; queries in the order sent, with
    robot, value and label; per robot and per survey robot the path as cells with times in s
    and the finds) and ``meta.json`` (with ``inputs``: the world and map files flown on);
    returns the folder."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    targets = mission_targets(world, cfg)
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(16, 5))
    colours = plt.get_cmap("tab10")
    grid = world.grid
    for ax, run, title in ((axes[0], res, "fleet"), (axes[1], base, "pre-planned survey")):
        ax.imshow(targets, origin="lower", cmap="Greys", vmin=0, vmax=2.5,
                  extent=grid.extent_xy, interpolation="nearest")
        for i, r in enumerate(run.robots):
            xy = grid.cell_to_world(r.path)
            ax.plot(xy[:, 0], xy[:, 1], lw=0.8, color=colours(i % 10), label=f"robot {i}")
            ax.plot(*xy[0], "o", color=colours(i % 10), ms=5)
        for q in run.queries:
            ax.plot(*grid.cell_to_world(np.asarray(q["cell"])), "x",
                    color=colours(q["robot"] % 10), ms=6)
        ax.set(title=f"{title}: {run.found} targets (grey)", xlabel="x (m)", ylabel="y (m)")
        ax.plot([], [], "o", color="0.3", ms=5, label="start")  # what the markers are
        if run.queries:
            ax.plot([], [], "x", color="0.3", ms=6, label="query sent")
        ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    for run, label in ((res, f"fleet ({fcfg.sharing})"), (base, "survey")):
        t = np.asarray(run.found_t, float)
        axes[2].step(np.concatenate([[0.0], t, [cfg.duration_s]]),
                     np.concatenate([[0], np.arange(1, len(t) + 1), [len(t)]]), where="post",
                     label=label)
    axes[2].set(title="distinct targets found", xlabel="time (s)", ylabel="targets")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(out / "fleet.png", dpi=110)
    plt.close(fig)

    def robot_log(r):
        return dict(path=r.path.tolist(), times_s=r.times.tolist(), found_t_s=r.found_t,
                    queries=len(r.queries))

    write_json(out / "log.json", dict(
        mission=res.config["mission"], fleet=res.config["fleet"], found=res.found,
        found_t_s=res.found_t, survey_found=base.found, survey_found_t_s=base.found_t,
        queries=[{k: v for k, v in q.items()} for q in res.queries],
        robots=[robot_log(r) for r in res.robots],
        survey_robots=[robot_log(r) for r in base.robots]))
    write_json(out / "meta.json", run_metadata(seed, dict(mission=res.config["mission"],
                                                          fleet=res.config["fleet"],
                                                          **(inputs or {})),
                                               experiment="fleet-run", status="done"))
    return out
