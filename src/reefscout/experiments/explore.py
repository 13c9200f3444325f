"""Exploration experiments (thesis Sec. 6.5): Tables 6.1-6.2 / Figs. 6.8-6.11 (% more targets
than the pre-planned survey per query selector, bandwidth, spatial predictor and mission) and
Figs. 6.12-6.13 (reward-model update and planner run times).

Mission ``i`` of every table cell uses the seed sequence ``(seed, i)``, so all selectors and
bandwidths start from the same random cell as each other and as the survey baseline (paired
comparisons).  Cells are split into chunks of missions run through
:func:`reefscout.parallel.run_jobs` (local processes, or a Dask cluster for the 1500-mission
full tables).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._plot import pyplot
from ..errors import ConfigError
from ..explore.link import BANDWIDTHS_BPS
from ..explore.mission import MissionConfig
from ..explore.simulate import run_mission, survey_baseline
from ..parallel import run_jobs
from ..world.reef import generate_world
from .output import ExperimentOutput, mean_half

__all__ = ["MISSIONS", "PUBLISHED", "TableCell", "layout_markdown", "run_runtime", "run_tables"]

#: mission rows of Tables 6.1-6.2: (label, mission type, duration s)
MISSIONS = {"search": ("Adaptive Search", "search", 1500.0),
            "longer": ("Longer Search", "search", 3000.0),
            "sample": ("Sample Selection", "sample", 1500.0)}
SELECTOR_NAMES = {"ebrm": "EBRM", "recent": "Most Recent Obs.",
                  "diversity": "Semantic Diversity", "every": "Every Obs."}
#: Tables 6.1 (Booby Rock) and 6.2 (Tektite Reef) of the thesis, % more targets (samples) than
#: the survey: per (world, predictor, mission), Every Obs. at 396 kbit/s and each selector at
#: 13.2, 6.6, 3.3, 1.65 and 0.825 kbit/s.  The thesis' sites are real reefs, ours synthetic
#: presets with their sizes: these are a reference, not a target for every cell.
_TABLE_KBPS = (13_200.0, 6_600.0, 3_300.0, 1_650.0, 825.0)
_THESIS_TABLES = {
    ("booby", "oracle", "search"): (40.4, (33.8, 29.3, 25.4, 22.9, 14.2),
                                    (33.3, 27.0, 20.7, 14.8, 6.6), (32.6, 22.3, 10.1, 3.7, 1.3)),
    ("booby", "knn", "search"): (31.3, (25.0, 21.9, 20.2, 19.5, 14.2),
                                 (25.3, 21.0, 15.1, 9.9, 3.8), (24.8, 18.1, 8.3, 1.4, -0.1)),
    ("booby", "oracle", "longer"): (13.6, (12.8, 13.0, 10.8, 8.4, 7.0),
                                    (12.7, 11.6, 9.0, 6.7, 2.8), (12.5, 11.4, 6.9, 1.1, -3.8)),
    ("booby", "knn", "longer"): (9.7, (9.0, 8.7, 7.1, 6.1, 5.7),
                                 (9.3, 8.2, 6.6, 3.7, -0.1), (8.5, 7.5, 3.9, -1.8, -5.9)),
    ("booby", "oracle", "sample"): (116.9, (62.8, 50.2, 51.0, 62.3, 49.8),
                                    (81.7, 66.2, 50.5, 36.5, 21.4),
                                    (76.4, 52.5, 28.3, 15.6, 12.4)),
    ("booby", "knn", "sample"): (91.5, (51.8, 40.1, 39.4, 44.6, 32.4),
                                 (58.3, 46.5, 32.8, 22.9, 12.1), (56.4, 38.7, 20.9, 10.5, 6.0)),
    ("tektite", "oracle", "search"): (86.8, (75.0, 66.1, 58.5, 60.1, 49.5),
                                      (71.2, 64.2, 55.4, 48.8, 38.5),
                                      (68.2, 58.4, 47.2, 35.3, 32.5)),
    ("tektite", "knn", "search"): (63.1, (52.6, 47.2, 43.7, 43.2, 37.7),
                                   (53.9, 47.9, 42.7, 35.3, 26.7),
                                   (51.2, 43.0, 35.7, 24.1, 21.6)),
    ("tektite", "oracle", "longer"): (95.1, (84.9, 82.6, 78.2, 79.8, 70.1),
                                      (82.3, 76.5, 65.4, 58.2, 47.8),
                                      (82.0, 73.4, 61.1, 47.3, 33.0)),
    ("tektite", "knn", "longer"): (67.9, (64.1, 60.7, 55.8, 55.5, 48.9),
                                   (63.1, 59.1, 51.6, 44.0, 36.1),
                                   (61.9, 56.9, 47.8, 37.7, 25.4)),
    ("tektite", "oracle", "sample"): (143.6, (109.9, 95.7, 84.2, 83.7, 68.5),
                                      (109.6, 96.8, 81.2, 65.0, 46.0),
                                      (105.0, 87.6, 67.1, 45.2, 38.5)),
    ("tektite", "knn", "sample"): (103.1, (74.8, 65.0, 58.0, 55.5, 40.0),
                                   (72.9, 63.6, 53.3, 42.2, 29.6),
                                   (69.7, 56.5, 43.2, 32.0, 25.2)),
}
#: the published value of each cell: (world, predictor, mission, selector, bandwidth_bps)
PUBLISHED = {(*k, "every", 396_000.0): v[0] for k, v in _THESIS_TABLES.items()} | {
    (*k, sel, bw): x for k, v in _THESIS_TABLES.items()
    for sel, xs in zip(("ebrm", "recent", "diversity"), v[1:], strict=True)
    for bw, x in zip(_TABLE_KBPS, xs, strict=True)}
WORLD_SEED = 2023  # the two sites were surveyed in July 2023
_THESIS = MissionConfig.thesis()  # the model the reproductions fly unless told otherwise


@dataclass(frozen=True)
class TableCell:
    world: str
    predictor: str
    mission: str
    selector: str
    bandwidth_bps: float
    prior: tuple[float, float] = MissionConfig.prior  # Beta(alpha0, beta0) per class
    #: what is labelled and counted: the image footprint (m) of Sec. 6.5.1, None the cell rule
    image_targets: tuple[float, float] | None = MissionConfig.image_targets
    #: the reward model (MissionConfig.reward); the tables reproduce the thesis' by default
    reward: str = _THESIS.reward
    #: observe a cell's image footprint (MissionConfig.image_features); the thesis' cell
    image_features: bool = _THESIS.image_features

    def config(self) -> MissionConfig:
        _, kind, duration = MISSIONS[self.mission]
        return MissionConfig(mission=kind, duration_s=duration, selector=self.selector,
                             predictor=self.predictor, bandwidth_bps=self.bandwidth_bps,
                             prior=self.prior, image_targets=self.image_targets,
                             reward=self.reward, image_features=self.image_features)


def table_cells(worlds=("booby", "tektite"), predictors=("knn", "oracle"),
                missions=tuple(MISSIONS), selectors=("ebrm", "recent", "diversity"),
                bandwidths=BANDWIDTHS_BPS[1:], every: bool = True,
                prior: tuple[float, float] = MissionConfig.prior,
                image_targets: tuple[float, float] | None = MissionConfig.image_targets,
                reward: str = _THESIS.reward,
                image_features: bool = _THESIS.image_features) -> list[TableCell]:
    """The cells of Tables 6.1-6.2 (optionally a subset), all with the reward model
    ``reward`` (the thesis' ``"beta"`` with prior ``Beta(*prior)`` by default), observed at
    the cell or, with ``image_features``, over its image, and, if given, image-scale targets
    of that footprint (m)."""
    prior = (float(prior[0]), float(prior[1]))
    it = None if image_targets is None else tuple(float(v) for v in image_targets)
    cells = []
    for w in worlds:
        for p in predictors:
            for m in missions:
                if every:
                    cells.append(TableCell(w, p, m, "every", BANDWIDTHS_BPS[0], prior, it,
                                           reward, image_features))
                cells += [TableCell(w, p, m, s, b, prior, it, reward, image_features)
                          for s in selectors for b in bandwidths]
    return cells


def _mission_rng(seed: int, i: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))


def _chunk(params, rng):
    """Missions ``i0, i0 + 1, ...`` of one cell, one per world seed given: (adaptive found,
    survey found, queries, s)."""
    cell, seed, i0, worlds = params  # worlds: the world seed of each mission
    cfg = cell.config()
    out, world, loaded = [], None, None
    for i, ws in enumerate(worlds, start=i0):
        if ws != loaded:
            world, loaded = generate_world(cell.world, ws), ws
        t0 = time.perf_counter()
        res = run_mission(world, cfg, _mission_rng(seed, i))
        base = survey_baseline(world, cfg, _mission_rng(seed, i))
        out.append((res.found, base.found, len(res.queries), time.perf_counter() - t0))
    return out


def run_tables(out: Path, *, cells: list[TableCell] | None = None, missions: int = 1500,
               seed: int = 0, chunk: int = 25, cluster: str | None = None, progress=None,
               world_seed: int = WORLD_SEED, n_worlds: int = 1, fresh: bool = False,
               backend: str = "process") -> Path:
    """Run every cell (default: all of Tables 6.1-6.2) with ``missions`` missions each.

    ``backend``: how the chunks run without a ``cluster`` (:func:`~reefscout.parallel.
    run_jobs`): ``"process"`` (local processes, the default) or ``"serial"`` (in this
    process: the same results, chunk for chunk).

    The missions of a cell fly over ``n_worlds`` worlds of each preset, generated with seeds
    ``world_seed, world_seed + 1, ...`` (consecutive missions, about as many on each): 1 (the
    default) is one fixed site, as in the thesis; more make the interval cover the variation
    between sites of the same kind, not only between start cells.

    Each chunk of ``chunk`` missions is kept in ``out/jobs.sqlite`` as it finishes
    (:class:`~reefscout.checkpoint.JobStore`), so the same call after an interruption runs
    only what is missing; ``fresh=True`` deletes that file first.  Chunks run in rounds (the
    first ``chunk`` missions of every cell, then the next ...), and a chunk is known by its
    cell, seed, missions and worlds, so a run with more missions (or fewer cells) reuses every
    chunk an earlier one finished."""
    cells = cells or table_cells()
    if missions < 2:
        raise ConfigError("at least 2 missions per cell are needed for an interval")
    if not 1 <= n_worlds <= missions:
        raise ConfigError(f"n_worlds={n_worlds}; expected 1 .. missions ({missions})")
    # the world of each mission: the missions of one world are consecutive
    world_of = world_seed + np.arange(missions) // -(-missions // n_worlds)
    jobs = [(c, seed, i, [int(w) for w in world_of[i:i + chunk]])
            for i in range(0, missions, chunk) for c in cells]
    # _chunk seeds its missions by (seed, i) and ignores the job's generator: its parameters
    # are all a result depends on
    keys = [repr(j) for j in jobs]
    store = Path(out) / "jobs.sqlite"
    if fresh:
        store.unlink(missing_ok=True)
    exp = ExperimentOutput(out, "explore-tables", seed,
                           {"missions_per_cell": missions, "world_seed": world_seed,
                            "n_worlds": n_worlds,
                            "cells": [c.__dict__ for c in cells]})
    res = run_jobs(_chunk, jobs, seed=seed, cluster=cluster,
                   backend=backend if len(jobs) > 1 else "serial", checkpoint=store,
                   keys=keys,
                   progress=(lambda d, t: progress(f"missions: {d}/{t} chunks")) if progress
                   else None)
    by_cell: dict = {}
    for (c, *_), r in zip(jobs, res, strict=True):
        by_cell.setdefault(c, []).extend(r)
    per_mission = []
    for c in cells:
        arr = np.array(by_cell[c], float)
        adaptive, survey = arr[:, 0], arr[:, 1]
        inc = 100 * (adaptive - survey) / survey.mean()  # paired, relative to the survey mean
        # over several worlds the question is "a site like this": the interval is taken
        # over the worlds' mean increases (missions on one world are not independent draws)
        _, half = mean_half(inc if n_worlds == 1 else
                            [inc[world_of == w].mean() for w in np.unique(world_of)])
        prior = (f"Beta({c.prior[0]:g}, {c.prior[1]:g})" if c.reward == "beta"
                 else c.reward)
        rule = ("cell" if c.image_targets is None else
                "image {:g} x {:g} m".format(*c.image_targets))
        per_mission += [dict(world=c.world, predictor=c.predictor, mission=c.mission,
                             selector=c.selector, kbps=c.bandwidth_bps / 1000, prior=prior,
                             targets_rule=rule, mission_index=i,
                             world_seed=int(world_of[i]), targets=int(a), survey_targets=int(b),
                             queries=int(q), increase_pct=float(inc[i]))
                        for i, (a, b, q) in enumerate(arr[:, :3])]
        pub = PUBLISHED.get((c.world, c.predictor, c.mission, c.selector, c.bandwidth_bps))
        exp.add(world=c.world, predictor=c.predictor.upper() if c.predictor == "knn" else
                "Oracle", mission=MISSIONS[c.mission][0], selector=SELECTOR_NAMES[c.selector],
                kbps=c.bandwidth_bps / 1000, prior=prior, targets_rule=rule,
                increase_pct=float(inc.mean()),
                ci95=f"[{inc.mean() - half:.1f}, {inc.mean() + half:.1f}]",
                lo=float(inc.mean() - half), hi=float(inc.mean() + half),
                targets=float(adaptive.mean()), survey_targets=float(survey.mean()),
                queries=float(arr[:, 2].mean()), s_per_mission=float(arr[:, 3].mean()),
                missions=len(arr), published="" if pub is None else pub)
    _plot_tables(exp)
    exp.write_rows("missions.csv", per_mission)
    (exp.folder / "layout.md").write_text("# Tables 6.1-6.2 in the thesis' layout\n\n"
                                          + layout_markdown(exp.rows))
    return exp.save("Tables 6.1-6.2: % more targets than the pre-planned survey",
                    columns=["world", "predictor", "mission", "selector", "kbps", "prior",
                             "targets_rule",
                             "increase_pct", "ci95", "published", "targets", "survey_targets",
                             "queries", "missions", "s_per_mission", "lo", "hi"],
                    notes="Increase = 100 (adaptive - survey) / mean(survey) per mission, "
                          "paired by start cell; 95 % interval over "
                          + ("missions" if n_worlds == 1 else
                             f"the {len(np.unique(world_of))} worlds' mean increases")
                          + " (per-mission rows: "
                          "missions.csv). Worlds are "
                          f"synthetic (presets, seed {world_seed}"
                          + (f" .. {world_seed + n_worlds - 1}" if n_worlds > 1 else "")
                          + "); semantics are the world's "
                          "ground-truth class fractions.")


def layout_markdown(rows: list[dict]) -> str:
    """Tables 6.1-6.2 in the thesis' layout: one table per world, a row per mission and
    selector, a column per predictor and bandwidth; each cell "ours (thesis)".  ``rows``:
    the rows of ``results.csv`` (dicts with world, predictor, mission, selector, kbps,
    increase_pct, published)."""
    out = []
    for world in dict.fromkeys(r["world"] for r in rows):
        rw = [r for r in rows if r["world"] == world]
        preds = [p for p in ("Oracle", "KNN") if any(r["predictor"] == p for r in rw)]
        kbps = sorted({float(r["kbps"]) for r in rw}, reverse=True)
        cols = [(p, k) for p in preds for k in kbps]
        val = {(r["predictor"], float(r["kbps"]), r["mission"], r["selector"]): r for r in rw}
        head = " | ".join(f"{p} {k:g}" for p, k in cols)
        lines = [f"**{world}** (% more than the survey; thesis in brackets)", "",
                 f"| mission | selector | {head} |", "|---|---|" + "---|" * len(cols)]
        for mission in dict.fromkeys(r["mission"] for r in rw):
            for sel in ("Every Obs.", "EBRM", "Most Recent Obs.", "Semantic Diversity"):
                if not any((p, k, mission, sel) in val for p, k in cols):
                    continue
                cells = [_layout_cell(val.get((p, k, mission, sel))) for p, k in cols]
                lines.append(f"| {mission} | {sel} | " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    return "\n\n".join(out) + "\n"


def _layout_cell(row: dict | None) -> str:
    """"ours (thesis)" for one cell of :func:`layout_markdown`; empty without a row."""
    if row is None:
        return ""
    pub = row.get("published", "")
    return f"{float(row['increase_pct']):.1f}" + (
        f" ({float(pub):.1f})" if pub not in ("", None) else "")


def _plot_tables(exp: ExperimentOutput) -> None:
    plt = pyplot()
    groups: dict = {}
    for r in exp.rows:
        groups.setdefault((r["world"], r["predictor"], r["mission"]), []).append(r)
    for (world, pred, mission), rows in groups.items():
        fig, ax = plt.subplots(figsize=(6, 4))
        for sel in ("EBRM", "Most Recent Obs.", "Semantic Diversity"):
            rr = sorted((r for r in rows if r["selector"] == sel), key=lambda r: -r["kbps"])
            if not rr:
                continue
            x = np.arange(len(rr))
            y = np.array([r["increase_pct"] for r in rr])
            err = np.array([[r["increase_pct"] - r["lo"], r["hi"] - r["increase_pct"]]
                            for r in rr]).T
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=sel)
            ax.set_xticks(x, [f"{r['kbps']:g}" for r in rr])
        every = [r for r in rows if r["selector"] == "Every Obs."]
        if every:
            ax.axhline(every[0]["increase_pct"], color="k", ls="--", lw=1, label="Every Obs.")
        ax.set_xlabel("bandwidth (kbit/s)")
        ax.set_ylabel("% more targets than the survey")
        ax.set_title(f"{world} — {mission} — {pred}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(exp.figure_path(f"{world}_{pred}_{mission.replace(' ', '_')}.png"),
                    dpi=120)
        plt.close(fig)


def run_runtime(out: Path, *, seed: int = 0, repeats: int = 30) -> Path:
    """Figs. 6.12-6.13: beta-concentration update vs logistic-regression training time against
    the number of labels; hotspot vs naive greedy planner run time and planned reward on the
    tektite (120 x 90) world."""
    from ..explore.planner import GreedyPlanner, HotspotPlanner
    from ..explore.reward import BetaConcentration, LogisticReward

    rng = np.random.default_rng(seed)
    exp = ExperimentOutput(out, "explore-runtime", seed, {"repeats": repeats})
    k = 5
    n_labels = (1, 3, 10, 30, 100)
    for n in n_labels:
        zs = rng.dirichlet(np.ones(k) * 0.3, n)
        ys = (rng.random(n) < 0.3).astype(float)
        beta, logit = [], []
        for _ in range(repeats):
            m = BetaConcentration(k)
            t0 = time.perf_counter()
            for z, y in zip(zs, ys, strict=True):
                m.update(z, y)
            beta.append((time.perf_counter() - t0) / n)
            lr = LogisticReward(k)
            lr.Phi, lr.y = list(zs[:-1]), list(ys[:-1])
            t0 = time.perf_counter()
            lr.update(zs[-1], ys[-1])  # one label added: refit on all n
            logit.append(time.perf_counter() - t0)
        exp.add(kind="reward model", n_labels=n, beta_us=1e6 * float(np.median(beta)),
                logistic_us=1e6 * float(np.median(logit)),
                ratio=float(np.median(logit) / np.median(beta)))
    world = generate_world("tektite", WORLD_SEED)
    visited = np.zeros(world.grid.shape, bool)
    visited[10:80, 10:110:13] = True
    from scipy import ndimage

    area = ndimage.maximum_filter(visited.astype(np.uint8), size=15) > 0
    plan_rows = []
    for _i in range(repeats):
        rho = rng.beta(1, 3, world.n_classes)
        R = np.where(visited, 0, world.fractions @ rho)
        pos = tuple(np.argwhere(visited)[rng.integers(visited.sum())])
        horizon = float(rng.uniform(300, 1800))
        for planner in (HotspotPlanner(), GreedyPlanner()):
            planner.plan(R, area, pos, horizon)  # warm
            t0 = time.perf_counter()
            p = planner.plan(R, area, pos, horizon)
            dt = time.perf_counter() - t0
            cells = p.cells[: int(horizon)]
            mask = np.zeros_like(visited)
            if len(cells):
                mask[cells[:, 0], cells[:, 1]] = True
            plan_rows.append((planner.name, dt, float(R[mask].sum())))
    for name in ("hotspot", "greedy"):
        rows = [r for r in plan_rows if r[0] == name]
        exp.add(kind="planner", planner=name, median_ms=1e3 * float(np.median([r[1] for r in
                                                                              rows])),
                p95_ms=1e3 * float(np.percentile([r[1] for r in rows], 95)),
                mean_reward=float(np.mean([r[2] for r in rows])))
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    rm = [r for r in exp.rows if r["kind"] == "reward model"]
    axes[0].loglog([r["n_labels"] for r in rm], [r["beta_us"] for r in rm], "o-",
                   label="beta-concentration update")
    axes[0].loglog([r["n_labels"] for r in rm], [r["logistic_us"] for r in rm], "s-",
                   label="logistic regression (Laplace) training")
    axes[0].set_xlabel("labels")
    axes[0].set_ylabel("time per label (us)")
    axes[0].legend(fontsize=7)
    for name, c in (("hotspot", "C0"), ("greedy", "C1")):
        rows = [r for r in plan_rows if r[0] == name]
        axes[1].scatter([1e3 * r[1] for r in rows], [r[2] for r in rows], c=c, label=name)
    axes[1].set_xscale("log")
    axes[1].set_xlabel("planning time (ms)")
    axes[1].set_ylabel("reward covered within the horizon")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(exp.figure_path("runtime.png"), dpi=120)
    plt.close(fig)
    return exp.save("Figs. 6.12-6.13: reward-model update and planner run times",
                    columns=["kind", "n_labels", "beta_us", "logistic_us", "ratio", "planner",
                             "median_ms", "p95_ms", "mean_reward"])
