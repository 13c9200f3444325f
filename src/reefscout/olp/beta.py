"""The Beta-Bernoulli belief algebra every Beta belief in reefscout uses: the bandits' arms
(Table 5.6), the binary problems' parameter and the explorer's per-class concentrations
(Eqs. 6.4.21-6.4.22).

A Beta(alpha, beta) belief on a success probability, after ``successes`` and ``failures``
(possibly fractional: a label on a mixed observation, or the moment-matched asymptotic
belief of Eq. 6.4.24), is Beta(alpha + successes, beta + failures).  All functions broadcast.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bernoulli_kg", "beta_mean", "beta_posterior"]


def beta_posterior(alpha, beta, successes, failures) -> tuple[np.ndarray, np.ndarray]:
    """``(alpha + successes, beta + failures)``: the conjugate update (exact for counts; for a
    label ``y`` on class weights ``z`` the caller passes ``y z`` and ``(1 - y) z``)."""
    return alpha + successes, beta + failures


def beta_mean(alpha, beta) -> np.ndarray:
    """Posterior mean ``alpha / (alpha + beta)``."""
    return alpha / (alpha + beta)


def bernoulli_kg(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Knowledge gradient of one more pull of each arm of a Beta-Bernoulli bandit (Frazier et
    al. 2008), closed form: ``E[max_j mu'_j] - max_j mu_j`` where only arm k's posterior mean
    changes, to ``(alpha + 1) / (alpha + beta + 1)`` with probability ``alpha / (alpha + beta)``
    and to ``alpha / (alpha + beta + 1)`` otherwise.  Shapes ``(..., K) -> (..., K)``."""
    alpha = np.asarray(alpha, np.float64)
    beta = np.asarray(beta, np.float64)
    m = beta_mean(alpha, beta)
    K = m.shape[-1]
    order = np.sort(m, axis=-1)
    best, second = order[..., -1:], order[..., -2:-1] if K > 1 else np.full_like(m[..., :1],
                                                                                -np.inf)
    others = np.where(m == best, second, best)  # max over j != k (ties: the other best)
    up = (alpha + 1) / (alpha + beta + 1)
    down = alpha / (alpha + beta + 1)
    return m * np.maximum(up, others) + (1 - m) * np.maximum(down, others) - np.maximum(m, others)
