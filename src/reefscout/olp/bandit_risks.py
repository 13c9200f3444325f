"""Endogenous risks of stochastic bandit belief states (thesis Sec. 5.3, Tables 5.8-5.10),
per turn of remaining horizon; EBRM policies scale them by the horizon weights of their table.

All functions act on many trials at once: counts ``n`` and reward sums ``s`` of shape
``(trials, K)`` under a :class:`BernoulliBandit` (Beta belief, Table 5.6) or
:class:`GaussianBandit` (independent normal beliefs, known noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._stats import norm_cdf, norm_pdf
from .bandits import BernoulliBandit, GaussianBandit
from .beta import bernoulli_kg, beta_mean, beta_posterior
from .expected_max import beta_expected_max, normal_expected_max

__all__ = ["BanditBelief", "gaussian_kg"]


def gaussian_kg(mean: np.ndarray, sd: np.ndarray, noise_sd: float) -> np.ndarray:
    """Knowledge gradient of one more observation of each arm under independent normal beliefs
    (Frazier, Powell & Dayanik 2008): ``st * f(-|mu_k - max_{j!=k} mu_j| / st)`` with
    ``f(z) = z Phi(z) + phi(z)`` and ``st = sd^2 / sqrt(sd^2 + noise^2)`` the sd of the change of
    arm k's posterior mean.  Shapes ``(..., K)``."""
    mean = np.asarray(mean, np.float64)
    st = sd**2 / np.sqrt(sd**2 + noise_sd**2)
    order = np.sort(mean, axis=-1)
    best = order[..., -1:]
    second = order[..., -2:-1] if mean.shape[-1] > 1 else np.full_like(best, -np.inf)
    others = np.where(mean == best, second, best)
    z = -np.abs(mean - others) / st
    return st * (z * norm_cdf(z) + norm_pdf(z))


@dataclass
class BanditBelief:
    """The belief state ``b_t`` of many bandit trials: ``mean`` (trials, K) posterior means
    ``mu_hat`` and the per-turn risk quantities of Tables 5.8-5.10 (all >= 0)."""

    problem: object
    n: np.ndarray
    s: np.ndarray
    grid: int = 64

    def __post_init__(self) -> None:
        p = self.problem
        if isinstance(p, BernoulliBandit):
            self.alpha, self.beta = beta_posterior(p.a, p.b, self.s, self.n - self.s)
            self.mean = beta_mean(self.alpha, self.beta)
        elif isinstance(p, GaussianBandit):
            prec = 1 / p.s0**2 + self.n / p.noise_sd**2
            self.sd = 1 / np.sqrt(prec)
            self.mean = (p.m0 / p.s0**2 + self.s / p.noise_sd**2) / prec
        else:
            raise TypeError(f"no bandit belief for {type(p).__name__}")
        self._e = None

    def immediate_risk(self) -> np.ndarray:
        """``max_k mu_hat(k) - mu_hat(a)`` (Def. 12 with the greedy ODOL policy), (trials, K)."""
        return self.mean.max(1, keepdims=True) - self.mean

    def expected_voi(self) -> np.ndarray:
        """One-step ``E_y[max_k mu_hat'(k)] - max_k mu_hat(k)`` per arm (Eq. 5.4.7 per turn;
        the knowledge gradient), (trials, K)."""
        p = self.problem
        if isinstance(p, BernoulliBandit):
            return np.maximum(bernoulli_kg(self.alpha, self.beta), 0.0)
        return gaussian_kg(self.mean, self.sd, p.noise_sd)

    def expected_voi_sampled(self, n_samples: int, rng: np.random.Generator) -> np.ndarray:
        """Lemma 4's estimator (Eq. 5.4.12) of the per-turn EVoI from ``n_samples`` predictive
        draws of each arm's next observation: the mean of ``max_k mu_hat'(k) - mu_hat'(N*)``,
        with ``N*`` the arm of largest expected posterior mean (= the current best, since
        posterior means are martingales).  Unbiased and >= 0; (trials, K)."""
        p = self.problem
        shape = (n_samples, *self.mean.shape)
        if isinstance(p, BernoulliBandit):
            y = rng.random(shape) < self.mean
            post = (self.alpha + y) / (self.alpha + self.beta + 1)
        else:
            pred_sd = np.sqrt(self.sd**2 + p.noise_sd**2)
            y = self.mean + pred_sd * rng.standard_normal(shape)
            w = self.sd**2 / (self.sd**2 + p.noise_sd**2)
            post = self.mean + w * (y - self.mean)
        order = np.sort(self.mean, axis=1)
        best = order[:, -1:]
        others = np.where(self.mean == best, order[:, -2:-1], best)
        star = self.mean.argmax(1)
        k = self.mean.shape[1]
        is_star = np.arange(k)[None] == star[:, None]
        # after observing arm a, max over arms is max(post_a, others_a); the N* arm's mean is
        # post_a if a is N* itself, else the unchanged best
        best_after = np.maximum(post, others)
        star_after = np.where(is_star, post, best)
        return (best_after - star_after).mean(0)

    def _expected_max(self):
        """``(E[max mu] (trials,), E[max mu] with arm a's belief contracted (trials, K))``:
        the asymptotic posterior after one more pull (Eq. 5.4.28; for Beta beliefs moment-
        matched as in Remark 1: Fisher information 1/(mu (1 - mu)) gives
        ``Beta(alpha + mu_hat, beta + 1 - mu_hat)``)."""
        if self._e is None:
            p = self.problem
            if isinstance(p, BernoulliBandit):
                self._e = beta_expected_max(self.alpha, self.beta, self.alpha + self.mean,
                                            self.beta + 1 - self.mean, grid=self.grid)
            else:
                sd1 = 1 / np.sqrt(1 / self.sd**2 + 1 / p.noise_sd**2)
                self._e = normal_expected_max(self.mean, self.sd, sd1, grid=self.grid)
        return self._e

    def asymptotic_voi(self) -> np.ndarray:
        """``E_{b~t}[max mu] - E_{b~t+1^a}[max mu]`` per arm (Eq. 5.4.29 per turn), (trials, K)."""
        e0, e1 = self._expected_max()
        return np.maximum(e0[:, None] - e1, 0.0)

    def epistemic(self) -> np.ndarray:
        """``E[max_k mu(k)] - max_k mu_hat(k)`` (Def. 4 per turn; the 'epistemic uncertainty'
        of best-arm identification), (trials,)."""
        e0, _ = self._expected_max()
        return np.maximum(e0 - self.mean.max(1), 0.0)

    def aleatoric(self) -> np.ndarray:
        """``E[max_k x(k)] - E[max_k mu(k)]`` (Def. 3 per turn), (trials,)."""
        e0, _ = self._expected_max()
        p = self.problem
        if isinstance(p, BernoulliBandit):
            ex = 1 - np.prod(1 - self.mean, axis=1)
        else:
            ex, _ = normal_expected_max(self.mean, np.sqrt(self.sd**2 + p.noise_sd**2),
                                        grid=self.grid)
        return np.maximum(ex - e0, 0.0)

    def optimal_arm(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the best arm by grid quadrature: ``p (trials, K)`` with
        ``p[:, j] = P(a* = j)`` and ``M (trials, K, K)`` with ``M[:, i, j] = E[mu_i | a* = j]``
        (used by IDS, double sampling and the log-uncertainty metric)."""
        from .ids_kernel import normal_optimal_arm_moments, optimal_arm_moments

        if isinstance(self.problem, BernoulliBandit):
            return optimal_arm_moments(self.alpha, self.beta)
        return normal_optimal_arm_moments(self.mean, self.sd)
