"""The exact Bayes-optimal policy of a 2-arm Bernoulli bandit by dynamic programming: the limit
that EBRM is measured against on small problems (thesis App. A.2).

``V_t(n1, s1, s2)`` is the expected reward still to come after ``t`` pulls, ``n1`` of them of
arm 1 with ``s1`` successes (and ``s2`` successes in ``t - n1`` pulls of arm 2), under
``mu_k ~ Beta(a, b)``:

    V_t = max_k  p_k (1 + V_{t+1}(success on k)) + (1 - p_k) V_{t+1}(failure on k),
    p_k = (a + s_k) / (a + b + n_k),                      V_T = 0.

The Bayes regret of the optimal policy is ``T E[max(mu1, mu2)] - V_0``.  Cost ~ T^4 / 24 state
updates (numba; about a second at T = 200) and two (T+1)^3 layers of memory.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy import integrate, stats

from .._validate import positive_float, positive_int
from ..errors import ConfigError

__all__ = ["bayes_optimal_regret", "bayes_optimal_value"]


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
    dist = stats.beta(a, b)
    val, _ = integrate.quad(lambda x: 1 - dist.cdf(x) ** 2, 0, 1)
    return float(val)


def bayes_optimal_regret(horizon: int, a: float = 1.0, b: float = 1.0) -> float:
    """Bayes regret ``T E[max mu] - V_0`` of the Bayes-optimal policy."""
    return horizon * expected_max_of_two(a, b) - bayes_optimal_value(horizon, a, b)
