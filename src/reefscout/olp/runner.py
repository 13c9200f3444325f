"""Vectorised trial runner: Bayes regret of many policies on the same hidden parameters and
outcomes (thesis Sec. 5.5.1), with 95 % intervals and percentiles (Tables 5.11-5.14), and the
best-arm-identification metrics of Sec. 5.5.1 over time (Figs. 5.5-5.8)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validate import positive_int
from ..errors import ConfigError, ShapeError, ValueRangeError

__all__ = ["RegretSummary", "draw_trials", "run_trials"]


@dataclass(frozen=True)
class RegretSummary:
    """Regret of one policy over ``n`` trials.

    ``regret``: (n,) terminal regret ``sum_t (max_k mu_k - mu_{a_t})`` per trial (expected regret
    given theta; its mean over theta ~ prior is the Bayes regret).  When the runner was given
    ``checkpoints`` (turns), ``curves`` maps ``"regret"``, ``"epistemic"`` (``E[max mu] -
    max mu_hat`` of the policy's own belief), ``"log_uncertainty"`` (``ln(1 - max_k P(k best))``)
    ``"task_regret"`` (expected failures among the trial and ``post`` later patients who
    all get the arm of largest posterior mean, against the true means) and
    ``"expected_task_regret"`` (the same with the post-trial part the posterior expects,
    ``post * epistemic``: the x-axis of thesis Fig. 5.1; its mean over theta ~ prior equals
    that of ``task_regret``) to ``(len(checkpoints), n)`` arrays.
    ``turn_seconds``: ``(horizon,)`` wall time of each turn's decision and update divided by
    the number of trials (seconds per decision per trial against the turn, Fig. 5.7b/d).
    """

    name: str
    regret: np.ndarray
    seconds_per_decision: float
    checkpoints: tuple = ()
    curves: dict = field(default_factory=dict)
    bound: np.ndarray | None = None
    turn_seconds: np.ndarray | None = None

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

    def curve(self, metric: str) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, 95 % half-width)`` over trials of a metric at each checkpoint."""
        v = self.curves[metric]
        return v.mean(1), 1.959964 * v.std(1, ddof=1) / np.sqrt(v.shape[1])


def _bai_metrics(problem, pol, mu, rows, post: int, regret: np.ndarray) -> dict:
    from .bandit_risks import BanditBelief

    b = BanditBelief(problem, pol.n, pol.s)
    p, _ = b.optimal_arm()
    chosen = b.mean.argmax(1)
    epistemic = b.epistemic()
    return {"regret": regret.copy(), "epistemic": epistemic,
            "log_uncertainty": np.log(np.clip(1 - p.max(1), 1e-300, 1)),
            "task_regret": regret + post * (mu.max(1) - mu[rows, chosen]),
            # the posterior's own forecast of the post-trial part: the chosen arm is the
            # argmax of the posterior means, so E[max mu - mu_chosen | data] = epistemic
            "expected_task_regret": regret + post * epistemic}


def draw_trials(problem, horizon: int, n_trials: int, rng: np.random.Generator, *,
                means: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
    """The hidden means ``mu (n_trials, K)`` and outcomes ``x (horizon, n_trials, K)`` that
    :func:`run_trials` gives every policy for this ``rng``, and the generator it spawns the
    policies' own generators from.  An outside implementation run on ``x[t - 1, i, a]`` at turn
    ``t`` of trial ``i`` faces exactly the trials our policies face (Sec. 5.5.1)."""
    horizon = positive_int(horizon, "horizon")
    n_trials = positive_int(n_trials, "n_trials")
    g_theta, g_x, g_pol = rng.spawn(3)
    if means is None:
        mu = problem.sample_means(n_trials, g_theta)
    else:
        means = np.asarray(means, np.float64)
        if means.shape != (problem.k,):
            raise ShapeError(f"means has shape {means.shape}; expected ({problem.k},)")
        if not np.isfinite(means).all():
            raise ValueRangeError("means hold NaN or infinite values")
        mu = np.broadcast_to(means, (n_trials, problem.k)).copy()
    return mu, problem.sample_outcomes(mu, horizon, g_x), g_pol


def run_trials(problem, policies, horizon: int, n_trials: int, rng: np.random.Generator, *,
               means: np.ndarray | None = None, checkpoints=(), post: int = 0,
               progress=None) -> list[RegretSummary]:
    """Run each policy class in ``policies`` for ``horizon`` turns on ``n_trials`` trials that
    share hidden means and outcomes across policies.

    ``means``: fixed hidden means ``(K,)`` for every trial instead of draws from the prior
    (e.g. the clinical trial of Sec. 5.5.2).  ``checkpoints``: turns (1..horizon) at which to
    record the curves of :class:`RegretSummary`; ``post``: post-trial patients for the task
    regret.  ``progress(done, total)``: told of the turns played over all policies (about a
    hundred times in all).
    """
    if isinstance(policies, dict) or not len(policies) or not all(map(callable, policies)):
        raise ConfigError(f"policies={policies!r}; expected a non-empty list of policy classes "
                          "(e.g. [ThompsonSampling, UCB1])")
    mu, x, g_pol = draw_trials(problem, horizon, n_trials, rng, means=means)
    best = mu.max(1)
    rows = np.arange(n_trials)
    checkpoints = tuple(sorted({int(c) for c in checkpoints if 1 <= int(c) <= horizon}))
    out = []
    total = horizon * len(policies)
    every = max(1, total // 100)
    for j, (cls, g) in enumerate(zip(policies, g_pol.spawn(len(policies)), strict=True)):
        pol = cls(problem, n_trials, horizon, g)
        regret = np.zeros(n_trials)
        curves: dict[str, list] = {}
        turn_s = np.zeros(horizon)
        for t in range(1, horizon + 1):
            t0 = time.perf_counter()
            a = pol.select(t)
            pol.update(a, x[t - 1, rows, a].astype(np.float64))
            turn_s[t - 1] = time.perf_counter() - t0
            regret += best - mu[rows, a]
            if progress is not None and (j * horizon + t) % every == 0:
                progress(j * horizon + t, total)
            if t in checkpoints:
                for k, v in _bai_metrics(problem, pol, mu, rows, post, regret).items():
                    curves.setdefault(k, []).append(v)
        out.append(RegretSummary(cls.name, regret, turn_s.sum() / (horizon * n_trials),
                                 checkpoints, {k: np.stack(v) for k, v in curves.items()},
                                 getattr(pol, "bound", None), turn_s / n_trials))
    return out
