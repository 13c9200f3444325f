"""The exact Bayes-optimal policy of a 2-arm Bernoulli bandit by dynamic programming: the limit
that EBRM is measured against on small problems (thesis App. A.2).

``V_t(n1, s1, s2)`` is the expected reward still to come after ``t`` pulls, ``n1`` of them of
arm 1 with ``s1`` successes (and ``s2`` successes in ``t - n1`` pulls of arm 2), under
``mu_k ~ Beta(a, b)``:

    Q_t(k) = p_k (1 + V_{t+1}(success on k)) + (1 - p_k) V_{t+1}(failure on k),
    V_t = max_k Q_t(k),      p_k = (a + s_k) / (a + b + n_k),      V_T = 0.

The Bayes regret of the optimal policy is ``T E[max(mu1, mu2)] - V_0``.

* :func:`bayes_optimal_value` / :func:`bayes_optimal_regret`: ``V_0`` only (two layers of
  memory, about a second at T = 200).
* :class:`BayesOptimalTable`: every ``V_t`` (``~T^4 / 24`` states, 8 bytes each: 0.55 GB at
  T = 200), hence ``Q`` anywhere, the optimal action and the *decision gap*
  ``V_t(s) - Q_t(s, a) >= 0`` of any action.  By the performance-difference lemma a policy's
  excess Bayes regret over the optimum is the expected sum of its gaps along its own
  trajectories, an estimator with far less variance than the difference of two Monte Carlo
  regrets (:func:`decision_gaps`).
* :class:`BayesOptimal`: the optimal policy as a runner policy (2-arm Bernoulli bandits).
"""

from __future__ import annotations

import functools

import numba as nb
import numpy as np

from .._validate import positive_float, positive_int
from ..errors import ConfigError, ShapeError
from .bandits import BernoulliBandit
from .policies import Policy

__all__ = ["BayesOptimal", "BayesOptimalTable", "bayes_optimal_regret", "bayes_optimal_value",
           "cached_table", "decision_gaps"]

_MAX_TABLE_HORIZON = 300  # ~2.8 GB of float64 states


@nb.njit(cache=True)
def _backward(T, a, b):  # pragma: no cover - compiled
    nxt = np.zeros((T + 2, T + 2, T + 2))
    cur = np.zeros((T + 2, T + 2, T + 2))
    for t in range(T - 1, -1, -1):
        for n1 in range(t + 1):
            n2 = t - n1
            for s1 in range(n1 + 1):
                p1 = (a + s1) / (a + b + n1)
                for s2 in range(n2 + 1):
                    p2 = (a + s2) / (a + b + n2)
                    v1 = p1 * (1.0 + nxt[n1 + 1, s1 + 1, s2]) + (1 - p1) * nxt[n1 + 1, s1, s2]
                    v2 = p2 * (1.0 + nxt[n1, s1, s2 + 1]) + (1 - p2) * nxt[n1, s1, s2]
                    cur[n1, s1, s2] = max(v1, v2)
        nxt, cur = cur, nxt
    return nxt[0, 0, 0]


def bayes_optimal_value(horizon: int, a: float = 1.0, b: float = 1.0) -> float:
    """Expected total reward ``V_0`` of the Bayes-optimal policy over ``horizon`` pulls."""
    horizon = positive_int(horizon, "horizon")
    if horizon > 400:
        raise ConfigError(f"horizon={horizon}; the exact DP is O(T^4): expected T <= 400")
    return float(_backward(horizon, positive_float(a, "a"), positive_float(b, "b")))


def expected_max_of_two(a: float, b: float) -> float:
    """``E[max(mu1, mu2)]`` for i.i.d. Beta(a, b): ``int_0^1 1 - F(x)^2 dx``."""
    from scipy import integrate, stats  # ~1 s to import: only where it is used

    dist = stats.beta(a, b)
    val, _ = integrate.quad(lambda x: 1 - dist.cdf(x) ** 2, 0, 1)
    return float(val)


def bayes_optimal_regret(horizon: int, a: float = 1.0, b: float = 1.0) -> float:
    """Bayes regret ``T E[max mu] - V_0`` of the Bayes-optimal policy."""
    return horizon * expected_max_of_two(a, b) - bayes_optimal_value(horizon, a, b)


# -- the full table -----------------------------------------------------------------------
# Layer t holds, for each n1 = 0..t, a block of (n1 + 1) x (t - n1 + 1) values (s1, s2).


@nb.njit(cache=True)
def _offsets(T):  # pragma: no cover - compiled
    off = np.zeros((T + 2, T + 2), np.int64)
    pos = 0
    for t in range(T + 1):
        for n1 in range(t + 1):
            off[t, n1] = pos
            pos += (n1 + 1) * (t - n1 + 1)
    off[T + 1, 0] = pos
    return off


@nb.njit(cache=True)
def _q(V, off, t, n1, s1, s2, a, b):  # pragma: no cover - compiled
    n2 = t - n1
    p1 = (a + s1) / (a + b + n1)
    p2 = (a + s2) / (a + b + n2)
    w1 = t - n1 + 1  # row length of block (t + 1, n1 + 1): s2 in 0..n2
    i1 = off[t + 1, n1 + 1] + s1 * w1 + s2
    w2 = t - n1 + 2  # block (t + 1, n1): s2 in 0..n2 + 1
    i2 = off[t + 1, n1] + s1 * w2 + s2
    q1 = p1 * (1.0 + V[i1 + w1]) + (1 - p1) * V[i1]
    q2 = p2 * (1.0 + V[i2 + 1]) + (1 - p2) * V[i2]
    return q1, q2


@nb.njit(cache=True)
def _fill(T, a, b, off):  # pragma: no cover - compiled
    V = np.zeros(off[T + 1, 0])  # layer T stays 0
    for t in range(T - 1, -1, -1):
        for n1 in range(t + 1):
            w = t - n1 + 1
            for s1 in range(n1 + 1):
                for s2 in range(t - n1 + 1):
                    q1, q2 = _q(V, off, t, n1, s1, s2, a, b)
                    V[off[t, n1] + s1 * w + s2] = max(q1, q2)
    return V


@nb.njit(cache=True)
def _q_many(V, off, t, n1, s1, s2, a, b):  # pragma: no cover - compiled
    out = np.empty((n1.size, 2))
    for i in range(n1.size):
        out[i, 0], out[i, 1] = _q(V, off, t, n1[i], s1[i], s2[i], a, b)
    return out


class BayesOptimalTable:
    """Every ``V_t`` of the 2-arm Bernoulli bandit under i.i.d. ``Beta(a, b)`` arm means.

    ``q(t, n, s)``: ``(trials, 2)`` action values at ``t`` pulls done, counts ``n`` and success
    sums ``s`` of shape ``(trials, 2)`` (``n.sum(1) == t``); ``gap(t, n, s, arms)`` their shortfall
    from the best action.  Memory ``~ 8 T^4 / 24`` bytes; building takes ~10 s at T = 200.
    """

    def __init__(self, horizon: int, a: float = 1.0, b: float = 1.0):
        self.horizon = positive_int(horizon, "horizon")
        if self.horizon > _MAX_TABLE_HORIZON:
            raise ConfigError(f"horizon={horizon}; the full table is O(T^4) in memory: "
                              f"expected T <= {_MAX_TABLE_HORIZON}")
        self.a, self.b = positive_float(a, "a"), positive_float(b, "b")
        self._off = _offsets(self.horizon)
        self._v = _fill(self.horizon, self.a, self.b, self._off)

    @property
    def value(self) -> float:
        """``V_0``: the expected total reward of the optimal policy."""
        return float(self._v[0])

    @property
    def regret(self) -> float:
        """Bayes regret of the optimal policy."""
        return self.horizon * expected_max_of_two(self.a, self.b) - self.value

    def q(self, t: int, n: np.ndarray, s: np.ndarray) -> np.ndarray:
        n = np.asarray(n)
        s = np.asarray(s)
        if n.ndim != 2 or n.shape[1] != 2 or s.shape != n.shape:
            raise ShapeError(f"n {n.shape} and s {s.shape}: expected equal shapes (trials, 2)")
        if not 0 <= t < self.horizon:
            raise ConfigError(f"t={t}: expected 0 <= t < horizon={self.horizon}")
        ni = n.astype(np.int64)
        si = s.astype(np.int64)
        if (np.any(ni.sum(1) != t) or np.any(si < 0) or np.any(si > ni)
                or np.any(ni != n) or np.any(si != s)):
            raise ConfigError(f"counts are not a state after t={t} Bernoulli pulls "
                              "(integers, n.sum(1) == t, 0 <= s <= n)")
        return _q_many(self._v, self._off, int(t), ni[:, 0].copy(), si[:, 0].copy(),
                       si[:, 1].copy(), self.a, self.b)

    def gap(self, t: int, n: np.ndarray, s: np.ndarray, arms: np.ndarray) -> np.ndarray:
        """``V_t(state) - Q_t(state, arm)`` per trial, ``(trials,)``, >= 0."""
        q = self.q(t, n, s)
        return q.max(1) - q[np.arange(len(q)), np.asarray(arms)]


@functools.lru_cache(maxsize=2)
def _table(horizon: int, a: float, b: float) -> BayesOptimalTable:
    return BayesOptimalTable(horizon, a, b)


def cached_table(horizon: int, a: float = 1.0, b: float = 1.0) -> BayesOptimalTable:
    """The :class:`BayesOptimalTable` of ``(horizon, Beta(a, b))``, built once per process
    (the one :class:`BayesOptimal` uses; 0.56 GB at T = 200)."""
    return _table(int(horizon), float(a), float(b))


class BayesOptimal(Policy):
    """The exact Bayes-optimal policy of a 2-arm Bernoulli bandit (``argmax_k Q_t(k)``, ties
    at random), from a :class:`BayesOptimalTable` built once per (horizon, prior) and process."""

    name = "Bayes-optimal (DP)"

    def __init__(self, problem, n_trials: int, horizon: int, rng: np.random.Generator):
        if not isinstance(problem, BernoulliBandit) or problem.k != 2:
            raise ConfigError(f"the exact Bayes-optimal policy needs a 2-arm Bernoulli bandit, "
                              f"got {problem!r}")
        super().__init__(problem, n_trials, horizon, rng)
        self.table = cached_table(horizon, problem.a, problem.b)

    def select(self, t: int) -> np.ndarray:
        q = self.table.q(t - 1, self.n, self.s)
        best = q.max(1, keepdims=True)
        return self._argmax(np.where(q >= best - 1e-12, 1.0, 0.0))


def decision_gaps(table: BayesOptimalTable, policy_cls, n_trials: int,
                  rng: np.random.Generator, means: np.ndarray | None = None) -> dict:
    """Run ``policy_cls`` on the table's 2-arm problem and record its decision gap at every
    turn.  Returns ``{"gaps": (T, trials), "explore": (T, trials) bool}`` (``explore``: the
    policy pulled an arm of lower posterior mean).  With ``means`` drawn from the prior
    (default), ``gaps.sum(0).mean()`` estimates the policy's excess Bayes regret over the
    optimum (performance-difference lemma)."""
    T = table.horizon
    problem = BernoulliBandit(2, table.a, table.b)
    g_mu, g_x, g_pol = rng.spawn(3)
    mu = problem.sample_means(n_trials, g_mu) if means is None else \
        np.broadcast_to(np.asarray(means, float), (n_trials, 2)).copy()
    x = problem.sample_outcomes(mu, T, g_x)
    pol = policy_cls(problem, n_trials, T, g_pol)
    rows = np.arange(n_trials)
    gaps = np.zeros((T, n_trials))
    explore = np.zeros((T, n_trials), bool)
    for t in range(1, T + 1):
        n, s = pol.n.copy(), pol.s.copy()
        arms = pol.select(t)
        gaps[t - 1] = table.gap(t - 1, n, s, arms)
        mean = (table.a + s) / (table.a + table.b + n)
        explore[t - 1] = mean[rows, arms] < mean.max(1)
        pol.update(arms, x[t - 1, rows, arms].astype(np.float64))
    return {"gaps": gaps, "explore": explore}
