"""Full-pipeline missions over seeds (``reefscout mission reproduce pipeline``): how much of the
exploration gain survives when the robot's semantic map is *learned* (rendered frames ->
DeepSeeColor -> online topic model, as in ``make demo``) instead of read from the world's ground
truth (the source of Tables 6.1-6.2).

Mission ``s`` flies from the same start cell with the same random stream for every semantic
source and for the pre-planned survey (the demo's seeding: ``default_rng(s)`` for the mission,
``default_rng([s, 1])`` for the pipeline's sensor noise and sampler), so gains are paired by
seed.  Sources:

``pipeline``      the demo's pipeline: DeepSeeColor-corrected frames, K <= 8 topics, each
                  mapped cell given to the mission as its most frequent topic (one-hot)
``pipeline-raw``  the same on raw (uncorrected) frames: what colour correction buys
``truth``         the world's ground-truth class fractions, classes shuffled per mission
                  (what the exploration tables use): the ceiling a perfect map would give
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .._plot import pyplot
from ..errors import ConfigError
from ..explore.mission import MissionConfig
from ..explore.pipeline import PerceptionPipeline
from ..explore.simulate import run_mission, survey_baseline
from ..parallel import run_jobs
from ..semantics.metrics import ami
from ..world.reef import generate_world
from .explore import SELECTOR_NAMES, WORLD_SEED
from .output import ExperimentOutput, mean_half

__all__ = ["SOURCES", "learned_map_ami", "pipeline_mission", "run_pipeline_missions"]

SOURCES = ("pipeline", "pipeline-raw", "truth")


def pipeline_mission(world, cfg: MissionConfig, seed: int, source: str,
                     pipeline: dict | None = None) -> dict:
    """One mission from seed ``seed`` with the semantic ``source`` (see the module doc;
    ``pipeline``: more :class:`PerceptionPipeline` arguments, e.g. ``{"k_max": 5}``);
    returns targets found, queries, answered labels, topics and the learned map's AMI against
    the ground-truth habitats over the cells it mapped (NaN for ``truth``)."""
    if source not in SOURCES:
        raise ConfigError(f"source={source!r}; expected one of {SOURCES}")
    if "color_correct" in (pipeline or {}):
        raise ConfigError("pipeline options may not set color_correct; choose the source "
                          "'pipeline' (corrected frames) or 'pipeline-raw'")
    t0 = time.perf_counter()
    pipe = None
    if source != "truth":
        pipe = PerceptionPipeline(world, rng=np.random.default_rng([seed, 1]),
                                  color_correct=source == "pipeline", keep_images=False,
                                  **(pipeline or {}))
    res = run_mission(world, cfg, np.random.default_rng(seed), semantic_map=pipe)
    row = {"found": res.found, "queries": len(res.queries),
           "labels": sum(q["label"] is not None for q in res.queries),
           "positives": sum(bool(q["label"]) for q in res.queries),
           "topics": float("nan"), "map_ami": float("nan")}
    if pipe is not None:
        row["topics"] = pipe.topics.n_topics
        row["map_ami"] = learned_map_ami(world, pipe)[0]
    row["wall_s"] = time.perf_counter() - t0
    return row


def learned_map_ami(world, pipe: PerceptionPipeline) -> tuple[float, int]:
    """``(AMI, cells)``: the pipeline's map (most frequent topic per cell) against the world's
    ground-truth habitats over the cells it mapped (NaN when none)."""
    Z = pipe.current()
    obs = Z.sum(-1) > 0
    if not obs.any():
        return float("nan"), 0
    return float(ami(world.cell_labels[obs], Z[obs].argmax(-1))), int(obs.sum())


def _job(params, rng):
    world_name, world_seed, cfg, seed, sources, pipeline = params
    world = generate_world(world_name, world_seed)
    base = survey_baseline(world, cfg, np.random.default_rng(seed))
    return base.found, {s: pipeline_mission(world, cfg, seed, s, pipeline) for s in sources}


def _mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    m, half = mean_half(x)
    return m, m - half, m + half


def run_pipeline_missions(out: Path, *, seeds: int = 10, first_seed: int = 0,
                          world: str = "booby", world_seed: int = WORLD_SEED,
                          bandwidth_kbps: float = 3.3, selector: str = "ebrm",
                          duration_s: float = 1500.0, sources=SOURCES,
                          mission: dict | None = None, pipeline: dict | None = None,
                          cluster: str | None = None,
                          progress=None) -> Path:
    """Fly ``seeds`` missions (seeds ``first_seed ..``) with every semantic source of
    ``sources`` beside the survey.  Writes the per-mission rows to ``missions.csv``, the mean
    % gain over the survey per source with 95 % intervals (paired by seed), and the paired
    difference of each learned source to ``truth``.  ``mission``: more :class:`MissionConfig`
    fields, e.g. ``{"relabel": True}``; ``pipeline``: more :class:`PerceptionPipeline`
    arguments, e.g. ``{"k_max": 5}``."""
    sources = tuple(sources)
    if seeds < 2:
        raise ConfigError(f"seeds={seeds}; at least 2 missions are needed for an interval")
    bad = [s for s in sources if s not in SOURCES]
    if bad or not sources:
        raise ConfigError(f"sources={list(sources)}; expected a non-empty subset of {SOURCES}")
    cfg = MissionConfig(duration_s=duration_s, bandwidth_bps=bandwidth_kbps * 1000,
                        selector=selector, **(mission or {}))
    params = {"mission": dict(mission or {}), "seeds": seeds, "first_seed": first_seed,
              "world": world, "world_seed": world_seed, "bandwidth_kbps": bandwidth_kbps,
              "selector": selector, "duration_s": duration_s, "sources": list(sources),
              "pipeline": dict(pipeline or {})}
    exp = ExperimentOutput(out, "explore-pipeline", first_seed, params)
    jobs = [(world, world_seed, cfg, s, sources, pipeline)
            for s in range(first_seed, first_seed + seeds)]
    res = run_jobs(_job, jobs, seed=first_seed, cluster=cluster,
                   backend="process" if len(jobs) > 1 else "serial",
                   progress=(lambda d, t: progress(f"missions: {d}/{t} seeds")) if progress
                   else None)
    survey = np.array([r[0] for r in res], float)
    per_seed = []
    for job, (base, rows) in zip(jobs, res, strict=True):
        for src, r in rows.items():
            per_seed.append({"seed": job[3], "source": src, "survey_found": base, **r})
    gains = {}
    for src in sources:
        col = {k: np.array([rows[src][k] for _, rows in res], float)
               for k in ("found", "queries", "positives", "map_ami", "wall_s")}
        found = col["found"]
        gains[src] = 100 * (found - survey) / survey.mean()
        m, lo, hi = _mean_ci(gains[src])
        exp.add(source=src, selector=SELECTOR_NAMES[selector], kbps=bandwidth_kbps,
                missions=seeds, increase_pct=m, ci95=f"[{lo:.1f}, {hi:.1f}]", lo=lo, hi=hi,
                better_than_survey=int((gains[src] > 0).sum()), targets=float(found.mean()),
                survey_targets=float(survey.mean()), queries=float(col["queries"].mean()),
                positives=float(col["positives"].mean()),
                map_ami=(float(np.nanmean(col["map_ami"])) if src != "truth" else ""),
                s_per_mission=float(col["wall_s"].mean()))
    notes = [f"Increase = 100 (adaptive - survey) / mean(survey) per mission, paired by seed "
             f"(seeds {first_seed} .. {first_seed + seeds - 1}); {world} world (seed "
             f"{world_seed}), T = {duration_s:g} s, {bandwidth_kbps:g} kbit/s, "
             f"{SELECTOR_NAMES[selector]} queries.  Per-mission rows: missions.csv."]
    if "truth" in sources:
        for src in sources:
            if src == "truth":
                continue
            m, lo, hi = _mean_ci(gains[src] - gains["truth"])
            notes.append(f"{src} - truth: {m:+.1f} points [{lo:+.1f}, {hi:+.1f}] (paired).")
    exp.write_rows("missions.csv", per_seed)
    _plot(exp, gains, survey)
    return exp.save("Full-pipeline missions: % more targets than the pre-planned survey",
                    columns=["source", "selector", "kbps", "missions", "increase_pct", "ci95",
                             "better_than_survey", "targets", "survey_targets", "queries",
                             "positives", "map_ami", "s_per_mission", "lo", "hi"],
                    notes="\n\n".join(notes))


def _plot(exp: ExperimentOutput, gains: dict, survey: np.ndarray) -> None:
    """Per-seed gains of each source (dots, lines join one seed) with mean and 95 % interval."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(gains), 4))
    names = list(gains)
    G = np.array([gains[s] for s in names])
    for j in range(G.shape[1]):
        ax.plot(range(len(names)), G[:, j], color="0.7", lw=0.8, zorder=1)
    for i in range(len(names)):
        m, lo, hi = _mean_ci(G[i])
        ax.scatter(np.full(G.shape[1], i), G[i], s=12, color="0.4", zorder=2)
        ax.errorbar(i + 0.12, m, yerr=[[m - lo], [hi - m]], fmt="o", color="C3", capsize=4,
                    zorder=3)
    ax.axhline(0, color="k", lw=1, ls="--")
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("% more targets than the survey")
    ax.set_title(f"{G.shape[1]} missions (survey mean {survey.mean():.0f} targets)",
                 fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(exp.figure_path("gains.png"), dpi=120)
    plt.close(fig)
