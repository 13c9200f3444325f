"""Vectorised trial runner: Bayes regret of many policies on the same hidden parameters and
outcomes (thesis Sec. 5.5.1), with 95 % intervals and percentiles (Tables 5.11-5.14)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._validate import positive_int

__all__ = ["RegretSummary", "run_trials"]


@dataclass(frozen=True)
class RegretSummary:
    """Regret of one policy over ``n`` trials.  ``regret``: (n,) terminal regret
    ``sum_t (max_k mu_k - mu_{a_t})`` per trial (expected regret given theta; its mean over
    theta ~ prior is the Bayes regret)."""

    name: str
    regret: np.ndarray
    seconds_per_decision: float

    @property
    def mean(self) -> float:
        return float(self.regret.mean())

    @property
    def sem(self) -> float:
        return float(self.regret.std(ddof=1) / np.sqrt(len(self.regret)))

    def ci95(self) -> tuple[float, float]:
        h = 1.959964 * self.sem
        return (self.mean - h, self.mean + h)

    def percentiles(self, q=(10, 25, 50, 75, 90, 95)) -> dict[int, float]:
        return {int(p): float(v) for p, v in zip(q, np.percentile(self.regret, q), strict=True)}


def run_trials(problem, policies, horizon: int, n_trials: int, rng: np.random.Generator
               ) -> list[RegretSummary]:
    """Run each policy class in ``policies`` for ``horizon`` turns on ``n_trials`` trials that
    share hidden means and outcomes across policies."""
    horizon = positive_int(horizon, "horizon")
    n_trials = positive_int(n_trials, "n_trials")
    g_theta, g_x, g_pol = rng.spawn(3)
    mu = problem.sample_means(n_trials, g_theta)
    x = problem.sample_outcomes(mu, horizon, g_x)
    best = mu.max(1)
    rows = np.arange(n_trials)
    out = []
    for cls, g in zip(policies, g_pol.spawn(len(policies)), strict=True):
        pol = cls(problem, n_trials, horizon, g)
        regret = np.zeros(n_trials)
        t0 = time.perf_counter()
        for t in range(1, horizon + 1):
            a = pol.select(t)
            pol.update(a, x[t - 1, rows, a].astype(np.float64))
            regret += best - mu[rows, a]
        dt = (time.perf_counter() - t0) / (horizon * n_trials)
        out.append(RegretSummary(cls.name, regret, dt))
    return out
