"""Vectorised bandit policies: each acts on ``n`` independent trials at once.

Every policy keeps per-trial, per-arm counts ``n`` and reward sums ``s`` and implements
``select(t) -> (n_trials,)`` arm indices for turn ``t`` (1-based); ties break uniformly at random.
"""

from __future__ import annotations

import numpy as np

from .._validate import generator, positive_int
from .bandit_risks import BanditBelief
from .bandits import BernoulliBandit, GaussianBandit
from .beta import bernoulli_kg

__all__ = ["MOSS", "UCB1", "AnyMOSS", "Greedy", "KnowledgeGradient", "Policy",
           "ThompsonSampling", "bernoulli_kg"]


class Policy:
    """Base class: counts ``n (trials, K)`` and reward sums ``s (trials, K)``."""

    name = "policy"

    def __init__(self, problem, n_trials: int, horizon: int, rng: np.random.Generator):
        n_trials = positive_int(n_trials, "n_trials")
        self.problem = problem
        self.horizon = positive_int(horizon, "horizon")
        self.rng = generator(rng)
        self.n = np.zeros((n_trials, problem.k))
        self.s = np.zeros((n_trials, problem.k))

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        idx = np.arange(len(arms))
        self.n[idx, arms] += 1
        self.s[idx, arms] += rewards

    def _argmax(self, scores: np.ndarray) -> np.ndarray:
        """Row-wise argmax with uniformly random tie-breaking."""
        jitter = self.rng.random(scores.shape) * 1e-9
        return np.argmax(scores + jitter * (scores == scores.max(1, keepdims=True)), axis=1)

    def _unplayed_first(self, index: np.ndarray) -> np.ndarray:
        return np.where(self.n == 0, np.inf, index)

    def select(self, t: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class Greedy(Policy):
    """Posterior-mean greedy (exploits only)."""

    name = "Greedy"

    def select(self, t: int) -> np.ndarray:
        return self._argmax(self._posterior_mean())

    def _posterior_mean(self) -> np.ndarray:
        p = self.problem
        if isinstance(p, BernoulliBandit):
            return (p.a + self.s) / (p.a + p.b + self.n)
        prec = 1 / p.s0**2 + self.n / p.noise_sd**2
        return (p.m0 / p.s0**2 + self.s / p.noise_sd**2) / prec


class ThompsonSampling(Greedy):
    """Thompson (1933): play the argmax of one posterior sample per arm."""

    name = "TS"

    def select(self, t: int) -> np.ndarray:
        p = self.problem
        if isinstance(p, BernoulliBandit):
            theta = self.rng.beta(p.a + self.s, p.b + self.n - self.s)
        elif isinstance(p, GaussianBandit):
            prec = 1 / p.s0**2 + self.n / p.noise_sd**2
            theta = self._posterior_mean() + self.rng.standard_normal(self.n.shape) / np.sqrt(prec)
        else:  # pragma: no cover
            raise TypeError(f"no posterior for {type(p).__name__}")
        return self._argmax(theta)


class _UCB(Greedy):
    """Index policies: ``estimate + bonus``.  The estimate is the posterior mean under the
    problem's prior (default; this reproduces the thesis' UCB1 and UCB-MOSS rows of Tables
    5.11-5.12 to within their 95 % intervals) or, with ``empirical=True``, the sample mean of the
    textbook versions (about 3 lower Bayes regret on those tables)."""

    empirical = False

    def _estimate(self) -> np.ndarray:
        if self.empirical:
            with np.errstate(divide="ignore", invalid="ignore"):
                return self.s / self.n
        return self._posterior_mean()


class UCB1(_UCB):
    """Auer et al. (2002): estimate + sqrt(2 ln t / n), each arm once first."""

    name = "UCB1"

    def select(self, t: int) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            idx = self._estimate() + np.sqrt(2 * np.log(t) / self.n)
        return self._argmax(self._unplayed_first(idx))


class MOSS(_UCB):
    """UCB-MOSS (Audibert & Bubeck 2009), finite horizon T:
    estimate + sqrt(max(ln(T / (K n)), 0) / n), each arm once first."""

    name = "UCB-MOSS"

    def select(self, t: int) -> np.ndarray:
        K = self.problem.k
        with np.errstate(divide="ignore", invalid="ignore"):
            bonus = np.sqrt(np.maximum(np.log(self.horizon / (K * self.n)), 0) / self.n)
            idx = self._estimate() + bonus
        return self._argmax(self._unplayed_first(idx))


class KnowledgeGradient(Greedy):
    """Online KG (Ryzhov, Powell & Frazier 2012): play ``argmax_k mu_k + (T - t) KG_k`` with
    the Beta-Bernoulli or the normal knowledge gradient."""

    name = "KG"

    def select(self, t: int) -> np.ndarray:
        belief = BanditBelief(self.problem, self.n, self.s)
        return self._argmax(belief.mean + (self.horizon - t) * belief.expected_voi())


class AnyMOSS(_UCB):
    """MOSS-anytime (Degenne & Perchet 2016): estimate +
    sqrt((1 + alpha) / 2 * max(ln(t / (K n)), 0) / n), alpha = 1.35, each arm once first.
    Needs no horizon."""

    name = "Any-MOSS"
    alpha = 1.35

    def select(self, t: int) -> np.ndarray:
        K = self.problem.k
        with np.errstate(divide="ignore", invalid="ignore"):
            bonus = np.sqrt((1 + self.alpha) / 2 * np.maximum(np.log(t / (K * self.n)), 0)
                            / self.n)
            idx = self._estimate() + bonus
        return self._argmax(self._unplayed_first(idx))
