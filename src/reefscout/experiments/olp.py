"""Bandit tables (thesis Tables 5.11-5.12, App. A.2) for the baselines implemented so far.

Trials are split into chunks run through :func:`reefscout.parallel.run_jobs` (local processes
or a Dask cluster); every chunk shares hidden parameters and outcomes across algorithms."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..olp import (
    MOSS,
    UCB1,
    AnyMOSS,
    BernoulliBandit,
    GaussianBandit,
    KnowledgeGradient,
    ThompsonSampling,
    run_trials,
)
from ..olp.runner import RegretSummary
from ..parallel import run_jobs
from .output import ExperimentOutput

__all__ = ["TABLES", "run_table"]

POLICIES = {"TS": ThompsonSampling, "UCB1": UCB1, "UCB-MOSS": MOSS, "Any-MOSS": AnyMOSS,
            "KG": KnowledgeGradient}
#: (problem, horizon, trials, published means) from Tables 5.11 and 5.12
TABLES = {
    "table-5.11": (BernoulliBandit(10), 1000, 2000, {"TS": 28.4, "UCB1": 133.6,
                                                     "UCB-MOSS": 51.2, "Any-MOSS": 53.9,
                                                     "KG": 51.0}),
    "table-5.12": (GaussianBandit(10), 1000, 5000, {"TS": 69.5, "UCB1": 94.4,
                                                    "UCB-MOSS": 51.2, "Any-MOSS": 58.0}),
    "two-arm": (BernoulliBandit(2), 200, 5000, {}),
}


def _policies(problem) -> dict:
    """The baselines that apply to ``problem`` (KG is Beta-Bernoulli only)."""
    return {k: v for k, v in POLICIES.items()
            if k != "KG" or isinstance(problem, BernoulliBandit)}


def _chunk(params, rng):
    name, n = params
    problem, horizon, _, _ = TABLES[name]
    res = run_trials(problem, list(_policies(problem).values()), horizon, n, rng)
    return [(r.name, r.regret, r.seconds_per_decision) for r in res]


def run_table(name: str, out: Path, *, seed: int = 0, trials: int | None = None,
              quick: bool = False, cluster: str | None = None, progress=None) -> Path:
    problem, horizon, default_trials, published = TABLES[name]
    n = trials or (200 if quick else default_trials)
    chunks = [min(250, n - i) for i in range(0, n, 250)]
    exp = ExperimentOutput(out, f"olp-{name}", seed, {"table": name, "trials": n,
                                                      "horizon": horizon,
                                                      "problem": repr(problem)})
    results = run_jobs(_chunk, [(name, c) for c in chunks], seed=seed, cluster=cluster,
                       backend="process" if len(chunks) > 1 else "serial",
                       progress=(lambda d, t: progress(f"{d}/{t} chunks")) if progress else None)
    for k, pname in enumerate(_policies(problem)):
        regret = np.concatenate([r[k][1] for r in results])
        dt = float(np.mean([r[k][2] for r in results]))
        s = RegretSummary(pname, regret, dt)
        lo, hi = s.ci95()
        row = dict(algorithm=pname, mean=s.mean, ci95=f"[{lo:.1f}, {hi:.1f}]",
                   **{f"p{q}": v for q, v in s.percentiles().items()},
                   published=published.get(pname, ""), us_per_decision=dt * 1e6)
        exp.add(**row)
    if name == "two-arm":
        from ..olp.bayes_optimal import bayes_optimal_regret

        exp.add(algorithm="Bayes-optimal (exact DP)", mean=bayes_optimal_regret(horizon),
                ci95="exact", published="", us_per_decision="")
    return exp.save(f"Bayes regret, {name} ({n} trials, T = {horizon})",
                    notes="EBRM rows are not implemented yet. Published: thesis tables.")
