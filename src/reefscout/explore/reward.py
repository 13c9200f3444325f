"""Reward models: what the supervisor finds interesting, per semantic class (Sec. 6.4.2).

:class:`BetaConcentration` (Eqs. 6.4.3-6.4.9): each class k has a concentration
``rho_k ~ Beta(alpha_k, beta_k)`` of interesting observations and an observation with class
distribution ``z`` is interesting with probability ``rho^T z``; a label ``y`` on ``z`` updates
``alpha += y z``, ``beta += (1 - y) z`` (Eqs. 6.4.21-6.4.22; exact for one-hot ``z``).

:class:`LogisticReward` (Eq. 6.4.2): Bayesian logistic regression ``sigma(w^T z)`` with a
Gaussian prior ``w ~ N(0, sigma_w^2 I)``, fitted by Laplace's approximation (the MAP weights
by scikit-learn's L2-regularised ``LogisticRegression`` with ``C = sigma_w^2``, the Hessian at
the MAP as posterior precision): the baseline of Fig. 6.12.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import positive_float
from ..errors import ShapeError, ValueRangeError
from ..olp.beta import beta_mean, beta_posterior

__all__ = ["BetaBelief", "BetaConcentration", "LogisticReward"]


def _as_z(z, k: int) -> np.ndarray:
    z = np.asarray(z, np.float64)
    if z.ndim != 1 or z.shape[0] != k:
        raise ShapeError(f"class distribution z has shape {z.shape}; expected ({k},)")
    if not np.all(np.isfinite(z)) or np.any(z < 0):
        raise ValueRangeError("class distribution z must be finite and non-negative")
    return z


class BetaBelief:
    """What a belief of independent per-class ``Beta(alpha_k, beta_k)`` concentrations
    answers, from its ``alpha``, ``beta`` (k,) and ``k``: shared by
    :class:`BetaConcentration` and :class:`~.hierarchical.HierarchicalBeta` (whose
    per-class posteriors are moment-matched Betas)."""

    @property
    def mean(self) -> np.ndarray:
        """Posterior mean concentrations ``alpha / (alpha + beta)``, (k,)."""
        return beta_mean(self.alpha, self.beta)

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Equal-tailed credible interval of each concentration."""
        from scipy.stats import beta

        q = (1 - level) / 2
        return beta.ppf(q, self.alpha, self.beta), beta.ppf(1 - q, self.alpha, self.beta)

    def predict(self, Z: np.ndarray) -> np.ndarray:
        """Expected reward ``mean^T z`` (Eq. 6.4.9) for ``Z (..., k)``."""
        return np.asarray(Z, np.float64) @ self.mean

    def sample(self, n: int, rng: np.random.Generator | None = None, *,
               quantiles: np.ndarray | None = None) -> np.ndarray:
        """``(n, k)`` concentration draws; with ``quantiles (n, k)`` in (0, 1) the draws are
        those quantiles of the posterior (common random numbers across beliefs)."""
        if quantiles is not None:
            from scipy.special import betaincinv

            return betaincinv(self.alpha, self.beta, quantiles)
        rng = rng or np.random.default_rng()
        return rng.beta(self.alpha, self.beta, (n, self.k))

    def sample_rewards(self, ZT: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(S, M)``: ``rho_s^T z`` for concentration draws ``rho_s`` at quantiles ``u (S, k)``
        and the cells ``ZT (k, M)``."""
        return self.sample(0, quantiles=u) @ ZT


@dataclass
class BetaConcentration(BetaBelief):
    """Beta-concentration reward model over ``k`` classes, prior ``Beta(alpha0, beta0)``."""

    k: int
    alpha0: float = 1.0
    beta0: float = 1.0
    alpha: np.ndarray = field(default=None)  # type: ignore[assignment]
    beta: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        positive_float(self.alpha0, "alpha0")
        positive_float(self.beta0, "beta0")
        if self.alpha is None:
            self.alpha = np.full(self.k, float(self.alpha0))
        if self.beta is None:
            self.beta = np.full(self.k, float(self.beta0))

    def copy(self) -> BetaConcentration:
        return type(self)(self.k, self.alpha0, self.beta0, self.alpha.copy(), self.beta.copy())

    def prior(self) -> BetaConcentration:
        """The prior ``Beta(alpha0, beta0)`` on all ``k`` classes: no labels."""
        return type(self)(self.k, self.alpha0, self.beta0)

    def belief_key(self) -> bytes:
        return self.alpha.tobytes() + self.beta.tobytes()

    def to_dict(self) -> dict:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist()}

    def grow(self, k: int) -> None:
        """Add classes (new topics) with the prior, keeping what was learned."""
        if k > self.k:
            self.alpha = np.concatenate([self.alpha, np.full(k - self.k, self.alpha0)])
            self.beta = np.concatenate([self.beta, np.full(k - self.k, self.beta0)])
            self.k = k

    def update(self, z, y: float) -> BetaConcentration:
        """Eqs. (6.4.21)-(6.4.22) in place; ``y`` in [0, 1] (fractional for the asymptotic
        belief of Eq. 6.4.24).  Returns self."""
        z = _as_z(z, self.k)
        if not 0.0 <= float(y) <= 1.0:
            raise ValueRangeError(f"label y = {y}; expected a value in [0, 1]")
        self.alpha, self.beta = beta_posterior(self.alpha, self.beta, float(y) * z,
                                               (1.0 - float(y)) * z)
        return self

    def updated(self, z, y: float) -> BetaConcentration:
        """The counterfactual posterior after label ``y`` on ``z`` (a copy)."""
        return self.copy().update(z, y)

@dataclass
class LogisticReward:
    """Bayesian logistic regression reward model (Eq. 6.4.2), Laplace approximation: the
    posterior over the weights ``w (k,)`` is ``N(w_MAP, cov)``."""

    k: int
    prior_sd: float = 1.0
    tol: float = 1e-8
    max_iter: int = 100
    Phi: list = field(default_factory=list)
    y: list = field(default_factory=list)
    w: np.ndarray = field(default=None)  # type: ignore[assignment]
    cov: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        positive_float(self.prior_sd, "prior_sd")
        if self.w is None:
            self.w = np.zeros(self.k)
            self.cov = self.prior_sd**2 * np.eye(self.k)

    def copy(self) -> LogisticReward:
        return type(self)(self.k, self.prior_sd, self.tol, self.max_iter, list(self.Phi),
                          list(self.y), self.w.copy(), self.cov.copy())

    def prior(self) -> LogisticReward:
        return type(self)(self.k, self.prior_sd, self.tol, self.max_iter)

    def grow(self, k: int) -> None:
        """Add classes with zero weight at the prior (past examples have none of them)."""
        if k > self.k:
            n = k - self.k
            self.Phi = [np.concatenate([z, np.zeros(n)]) for z in self.Phi]
            self.w = np.concatenate([self.w, np.zeros(n)])
            cov = self.prior_sd**2 * np.eye(k)
            cov[:self.k, :self.k] = self.cov
            self.cov, self.k = cov, k

    def update(self, z, y: float) -> LogisticReward:
        """Add a labelled example and refit the MAP weights and the Laplace covariance from
        all examples (what 'training' costs in Fig. 6.12).  A fractional ``y`` in [0, 1] is a
        soft label (the asymptotic belief of Eq. 6.4.24)."""
        from sklearn.linear_model import LogisticRegression

        if not 0.0 <= float(y) <= 1.0:
            raise ValueRangeError(f"label y = {y}; expected a value in [0, 1]")
        self.Phi.append(_as_z(z, self.k))
        self.y.append(float(y))
        X, t = np.array(self.Phi), np.array(self.y)
        prec0 = np.eye(self.k) / self.prior_sd**2
        hard = np.all((t == 0) | (t == 1))
        if hard and 0 < t.sum() < len(t):  # both classes seen: the regularised MLE = the MAP
            clf = LogisticRegression(C=self.prior_sd**2, fit_intercept=False, tol=self.tol,
                                     max_iter=self.max_iter)
            w = clf.fit(X, t.astype(int)).coef_[0]
        else:  # one class only, or soft labels: Newton steps on the log posterior
            w = self.w.copy()
            for _ in range(25):
                p = 1 / (1 + np.exp(-(X @ w)))
                H = (X.T * (p * (1 - p))) @ X + prec0
                w -= np.linalg.solve(H, X.T @ (p - t) + prec0 @ w)
        p = 1 / (1 + np.exp(-(X @ w)))
        H = (X.T * (p * (1 - p))) @ X + prec0
        self.w, self.cov = w, np.linalg.inv(H)
        return self

    def updated(self, z, y: float) -> LogisticReward:
        return self.copy().update(z, y)

    def predict(self, Z: np.ndarray) -> np.ndarray:
        """Predictive ``P(y = 1 | z)`` with MacKay's probit approximation of the integral over
        the Laplace posterior."""
        Z = np.asarray(Z, np.float64)
        m = Z @ self.w
        v = np.einsum("...i,ij,...j->...", Z, self.cov, Z)
        return 1 / (1 + np.exp(-m / np.sqrt(1 + np.pi * v / 8)))

    def belief_key(self) -> bytes:
        return self.w.tobytes() + self.cov.tobytes()

    def sample_rewards(self, ZT: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(S, M)``: ``sigma(w_s^T z)`` for weight draws ``w_s = w + L Phi^-1(u_s)`` (``L``
        the Cholesky factor of the Laplace covariance)."""
        from scipy.special import ndtri

        L = np.linalg.cholesky(self.cov)
        W = self.w + ndtri(np.asarray(u, np.float64)) @ L.T  # (S, k)
        return 1 / (1 + np.exp(-(W @ ZT)))

    @property
    def mean(self) -> np.ndarray:
        return self.predict(np.eye(self.k))

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Per class, ``sigma(w_k -+ q sd_k)`` with ``q`` the normal quantile of ``level``."""
        from scipy.special import ndtri

        q = ndtri(0.5 + level / 2)
        sd = np.sqrt(np.diag(self.cov))
        return 1 / (1 + np.exp(-(self.w - q * sd))), 1 / (1 + np.exp(-(self.w + q * sd)))

    def to_dict(self) -> dict:
        return {"w": self.w.tolist(), "cov": self.cov.tolist()}
