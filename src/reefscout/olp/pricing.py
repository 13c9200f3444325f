"""Dynamic pricing, a partial-monitoring problem (thesis Sec. 5.5.3, Table 5.16, Eq. 5.5.1),
with the BPM Gaussian belief (Vanchinathan, Bartok & Krause 2014), BPM-TS, and EBRM.

``K`` prices (actions) and ``M = K`` willingness-to-pay levels (outcomes, 0-based): price ``a``
sells to a customer of level ``x`` iff ``a <= x``, losing ``x - a`` (under-pricing); otherwise
there is no sale and a fixed loss ``c``.  The hidden parameter is the outcome distribution
``theta`` on the simplex (drawn uniformly), never observed directly: only "sale / no sale".

Belief (BPM): ``theta ~ N(m, Sigma)`` with prior ``N(1/M, s I)``; after price ``a`` the signal
vector ``e = [sale, no sale]`` is treated as ``S_a theta + N(0, sigma^2 I)`` with
``S_a = [h_a; 1 - h_a]``, ``h_a(x) = 1(x >= a)``: a Kalman update.  Rewards ``mu = -L theta``
are then jointly normal, ``N(-L m, L Sigma L^T)``, and EBRM uses the Bayes-EBRM components of
Table 5.8 on them: immediate risk ``max mu_hat - mu_hat(a)``; ExpectedVoI by the two possible
signals (sale with probability ``clip(h_a m)``); AsymptoticVoI with the Fisher information of
one signal, ``S_a^T S_a / sigma^2`` (Eq. 5.4.28: exactly the posterior covariance after an
update), by Monte Carlo with common random numbers for the expectations of the maximum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import generator, positive_float, positive_int

__all__ = ["BPMTS", "DynamicPricing", "PricingEBRM", "project_simplex", "run_pricing_trials"]


def project_simplex(v: np.ndarray) -> np.ndarray:
    """Euclidean projection of each row of ``v (..., M)`` onto the probability simplex
    (sort-based algorithm of Held, Wolfe & Crowder 1974 / Duchi et al. 2008)."""
    v = np.asarray(v, np.float64)
    u = np.sort(v, axis=-1)[..., ::-1]
    css = np.cumsum(u, axis=-1) - 1
    k = np.arange(1, v.shape[-1] + 1)
    cond = u - css / k > 0
    rho = cond.shape[-1] - 1 - np.argmax(cond[..., ::-1], axis=-1)
    tau = np.take_along_axis(css, rho[..., None], -1) / (rho[..., None] + 1)
    return np.maximum(v - tau, 0.0)


@dataclass(frozen=True)
class DynamicPricing:
    """The problem: ``k`` prices, no-sale loss ``c``, prior covariance scale ``prior_scale``
    (s in Fig. 5.11), BPM signal noise ``noise_sd``."""

    k: int = 5
    c: float = 2.0
    prior_scale: float = 1.0
    noise_sd: float = 0.5

    def __post_init__(self) -> None:
        positive_int(self.k, "k")
        positive_float(self.c, "c")
        positive_float(self.prior_scale, "prior_scale")
        positive_float(self.noise_sd, "noise_sd")

    @property
    def loss(self) -> np.ndarray:
        """``L (K actions, M outcomes)`` of Eq. (5.5.1)."""
        a = np.arange(self.k)[:, None]
        x = np.arange(self.k)[None]
        return np.where(a <= x, x - a, self.c).astype(np.float64)

    @property
    def sale(self) -> np.ndarray:
        """``h (K, M)``: 1 where price a sells to level x."""
        return (np.arange(self.k)[:, None] <= np.arange(self.k)[None]).astype(np.float64)

    def sample_theta(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform draws on the simplex, ``(n, M)``."""
        return rng.dirichlet(np.ones(self.k), n)

    def sample_outcomes(self, theta: np.ndarray, horizon: int, rng: np.random.Generator
                        ) -> np.ndarray:
        """Willingness-to-pay levels ``(horizon, n)``."""
        cdf = np.cumsum(theta, axis=1)
        u = rng.random((horizon, len(theta), 1))
        return (u > cdf[None]).sum(-1).clip(0, self.k - 1)

    def prior(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        m = np.full((n, self.k), 1.0 / self.k)
        cov = np.broadcast_to(self.prior_scale * np.eye(self.k), (n, self.k, self.k)).copy()
        return m, cov


class _PricingPolicy:
    name = "pricing"

    def __init__(self, problem: DynamicPricing, n_trials: int, horizon: int,
                 rng: np.random.Generator):
        n_trials = positive_int(n_trials, "n_trials")
        self.problem = problem
        self.horizon = positive_int(horizon, "horizon")
        self.rng = generator(rng)
        self.m, self.cov = problem.prior(n_trials)
        self._L = problem.loss
        self._h = problem.sale

    def _signal(self, arms: np.ndarray) -> np.ndarray:
        h = self._h[arms]  # (n, M)
        return np.stack([h, 1 - h], axis=1)  # (n, 2, M)

    def _kalman(self, m, cov, S, e):
        """One BPM update; shapes m (..., M), cov (..., M, M), S (..., 2, M), e (..., 2)."""
        s2 = self.problem.noise_sd**2
        SC = S @ cov
        inn = SC @ np.swapaxes(S, -1, -2) + s2 * np.eye(2)
        gain = np.swapaxes(np.linalg.solve(inn, SC), -1, -2)  # cov S^T inn^-1
        resid = e - (S @ m[..., None])[..., 0]
        m2 = m + (gain @ resid[..., None])[..., 0]
        cov2 = cov - gain @ SC
        return m2, 0.5 * (cov2 + np.swapaxes(cov2, -1, -2))

    def update(self, arms: np.ndarray, sales: np.ndarray) -> None:
        e = np.stack([sales, 1 - sales], axis=1).astype(np.float64)
        self.m, self.cov = self._kalman(self.m, self.cov, self._signal(arms), e)

    def reward_mean(self) -> np.ndarray:
        return -(self.m @ self._L.T)

    def _argmax(self, scores):
        jitter = self.rng.random(scores.shape) * 1e-9
        return np.argmax(scores + jitter * (scores == scores.max(1, keepdims=True)), axis=1)


class BPMTS(_PricingPolicy):
    """BPM-TS: sample ``theta`` from the Gaussian belief, project it onto the simplex, play the
    price of least expected loss."""

    name = "BPM-TS"

    def select(self, t: int) -> np.ndarray:
        chol = np.linalg.cholesky(self.cov + 1e-12 * np.eye(self.problem.k))
        z = self.rng.standard_normal(self.m.shape)
        theta = project_simplex(self.m + (chol @ z[..., None])[..., 0])
        return self._argmax(-(theta @ self._L.T))


class PricingEBRM(_PricingPolicy):
    """AsympGreedy-EBRM for dynamic pricing (``variant``: ``"bayes"`` Table 5.8, ``"anytime"``
    Table 5.10, ``"epi"`` Table 5.9) or Greedy-EBRM (``asymptotic=False``).  ``n_samples``
    normal draws estimate the expected maxima."""

    name = "Bayes-EBRM"
    variant = "bayes"
    asymptotic = True
    n_samples = 128

    def weights(self, t: int) -> tuple[float, float]:
        if self.variant == "anytime":
            return float(t + 1), float(t)
        if self.variant == "epi":
            return 1.0, 1.0
        return float(self.horizon - t), float(self.horizon - t - 1)

    def _expected_max(self, cov, z):
        """``E[max_k (-L theta)_k]`` for ``theta ~ N(m, cov)`` from the standard normal draws
        ``z (S, M)`` (common to every trial and arm); cov ``(n, M, M)`` -> ``(n,)``, or
        ``(n, K, M, M)`` -> ``(n, K)``.  Each draw ``theta = m + C z`` (``C C^T = cov``) has
        rewards ``-L m - (L C) z``; they are laid out ``(..., K, S)`` so that the maximum runs
        over contiguous rows (3x faster than ``theta`` first)."""
        chol = np.linalg.cholesky(cov + 1e-12 * np.eye(self.problem.k))
        mu_hat = self.reward_mean()  # (n, K)
        if chol.ndim == 4:
            mu_hat = mu_hat[:, None, :]
        samples = mu_hat[..., None] - (self._L @ chol) @ z.T  # (..., K, S)
        return samples.max(-2).mean(-1)

    def voi(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-turn ``(EVoI (n, K), AVoI (n, K), epistemic (n,))``."""
        n, K = self.m.shape[0], self.problem.k
        mu_hat = self.reward_mean()
        best = mu_hat.max(1)
        arms = np.broadcast_to(np.arange(K), (n, K))
        S = np.stack([self._h[arms], 1 - self._h[arms]], axis=2)  # (n, K, 2, M)
        m_rep = np.broadcast_to(self.m[:, None], (n, K, K))
        c_rep = np.broadcast_to(self.cov[:, None], (n, K, K, K))
        p = np.clip(self.m @ self._h.T, 0, 1)  # (n, K): P(sale | a) under the belief mean
        evoi = np.zeros((n, K))
        post_cov = None
        for y in (1.0, 0.0):
            e = np.broadcast_to(np.array([y, 1 - y]), (n, K, 2))
            m2, c2 = self._kalman(m_rep, c_rep, S, e)
            post_cov = c2
            gain = (-(m2 @ self._L.T)).max(-1)
            evoi += (p if y else 1 - p) * gain
        evoi = np.maximum(evoi - best[:, None], 0.0)
        z = self.rng.standard_normal((self.n_samples, K))
        e0 = self._expected_max(self.cov, z)  # (n,)
        epistemic = np.maximum(e0 - best, 0.0)
        if not self.asymptotic:
            return evoi, np.zeros_like(evoi), epistemic
        e1 = self._expected_max(post_cov, z)  # (n, K): covariance after one signal of a
        return evoi, np.maximum(e0[:, None] - e1, 0.0), epistemic

    def select(self, t: int) -> np.ndarray:
        w_epi, w_voi = self.weights(t - 1)
        evoi, avoi, epistemic = self.voi()
        mu_hat = self.reward_mean()
        ir = (mu_hat.max(1, keepdims=True) - mu_hat) if self.variant != "epi" else 0 * mu_hat
        pr = ir - w_voi * np.maximum(evoi, avoi)
        arms = self._argmax(-pr)
        self.bound = w_epi * epistemic + pr[np.arange(len(arms)), arms]
        return arms


def _variant(name: str, variant: str, asymptotic: bool = True) -> type:
    return type(name.replace("-", "_"), (PricingEBRM,),
                {"name": name, "variant": variant, "asymptotic": asymptotic})


AnytimePricingEBRM = _variant("Anytime-EBRM", "anytime")
EpiPricingEBRM = _variant("Epi-EBRM", "epi")
GreedyPricingEBRM = _variant("Greedy-EBRM", "bayes", asymptotic=False)
PRICING_POLICIES = {"Bayes-EBRM": PricingEBRM, "Anytime-EBRM": AnytimePricingEBRM,
                    "Epi-EBRM": EpiPricingEBRM, "Greedy-EBRM": GreedyPricingEBRM,
                    "BPM-TS": BPMTS}


def run_pricing_trials(problem: DynamicPricing, names, horizon: int, n_trials: int,
                       rng: np.random.Generator, checkpoints=()) -> dict:
    """Every policy in ``names`` on the same ``theta`` and customers; returns ``{name:
    {"regret": (n,), "curves": {"regret": (C, n), "epistemic": (C, n)}, "us": float}}``."""
    import time

    g_theta, g_x, g_pol = rng.spawn(3)
    theta = problem.sample_theta(n_trials, g_theta)
    x = problem.sample_outcomes(theta, horizon, g_x)
    mu = -(theta @ problem.loss.T)  # (n, K)
    best = mu.max(1)
    rows = np.arange(n_trials)
    checkpoints = tuple(sorted({int(c) for c in checkpoints if 1 <= c <= horizon}))
    out = {}
    for name, g in zip(names, g_pol.spawn(len(names)), strict=True):
        pol = PRICING_POLICIES[name](problem, n_trials, horizon, g)
        regret = np.zeros(n_trials)
        curves: dict[str, list] = {"regret": [], "epistemic": []}
        elapsed = 0.0
        for t in range(1, horizon + 1):
            t0 = time.perf_counter()
            a = pol.select(t)
            sales = (a <= x[t - 1]).astype(np.float64)
            pol.update(a, sales)
            elapsed += time.perf_counter() - t0
            regret += best - mu[rows, a]
            if t in checkpoints:
                curves["regret"].append(regret.copy())
                curves["epistemic"].append(_epistemic(pol, g))
        out[name] = {"regret": regret, "us": elapsed / (horizon * n_trials) * 1e6,
                     "curves": {k: np.stack(v) for k, v in curves.items() if v}}
    return out


def _epistemic(pol: _PricingPolicy, rng: np.random.Generator, n_samples: int = 256
               ) -> np.ndarray:
    """``E[max mu] - max mu_hat`` under the policy's Gaussian belief (Monte Carlo)."""
    chol = np.linalg.cholesky(pol.cov + 1e-12 * np.eye(pol.problem.k))
    z = rng.standard_normal((n_samples, pol.problem.k))
    theta = pol.m[:, None, :] + np.einsum("nij,sj->nsi", chol, z)
    mu = -(theta @ pol._L.T)
    return np.maximum(mu.max(-1).mean(-1) - pol.reward_mean().max(1), 0.0)
