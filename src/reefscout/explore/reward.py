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

from .._stats import beta_ppf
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


def _image_answer(alpha, beta, z, rule) -> tuple[float, tuple[float, float],
                                                 tuple[float, float]]:
    """``(P(yes), (ds, df) for "yes", (ds, df) for "no")`` of an answer given by a counting
    rule ``rule = (n_cells, n_min)``: "yes" when at least ``n_min`` of the image's
    ``n_cells`` cells hold a target.

    The image's rate ``q = rho^T z`` (``z`` normalised) is given the Beta with the mean and
    variance it has under the per-class Betas (independent classes); the number of target
    cells is ``Binomial(n_cells, q)``, so the posterior of ``q`` after the answer is a finite
    mixture of ``Beta(a + s, b + n_cells - s)`` over the counts the answer allows, which is
    moment-matched to ``Beta(a', b')``; the answer adds ``a' - a`` successes and ``b' - b``
    failures (clipped at 0), shared out by ``z`` as Eqs. (6.4.21)-(6.4.22) share one label.
    ``rule = (1, 1)`` is the thesis' update exactly."""
    from scipy.special import betaln, gammaln

    n, n_min = rule
    w = z / z.sum()
    ab = alpha + beta
    m = float(w @ (alpha / ab))
    v = float((w**2) @ (alpha * beta / (ab**2 * (ab + 1))))
    kappa = max(m * (1 - m) / max(v, 1e-300) - 1, 1e-6)
    a, b = m * kappa, (1 - m) * kappa
    s = np.arange(n + 1)
    logw = (gammaln(n + 1) - gammaln(s + 1) - gammaln(n - s + 1)
            + betaln(a + s, b + n - s) - betaln(a, b))
    p = np.exp(logw - logw.max())
    p /= p.sum()
    yes = s >= n_min
    p_yes = float(p[yes].sum())
    out = []
    for sel in (yes, ~yes):
        ps = p[sel] / max(p[sel].sum(), 1e-300)
        c, tot = a + s[sel], a + b + n
        m1 = float(ps @ (c / tot))
        m2 = float(ps @ (c * (c + 1) / (tot * (tot + 1))))
        var = max(m2 - m1**2, 1e-300)
        k2 = max(m1 * (1 - m1) / var - 1, 1e-6)
        out.append((max(m1 * k2 - a, 0.0), max((1 - m1) * k2 - b, 0.0)))
    return p_yes, out[0], out[1]


def _check_rule(rule):
    """``answer_rule`` as ``(n_cells, n_min)`` ints with ``1 <= n_min <= n_cells``, or None."""
    if rule is None:
        return None
    n, n_min = (int(v) for v in rule)
    if not 1 <= n_min <= n:
        raise ValueRangeError(f"answer_rule={rule!r}; expected (n_cells, n_min) with "
                              "1 <= n_min <= n_cells")
    return (n, n_min)


class BetaBelief:
    """What a belief of independent per-class ``Beta(alpha_k, beta_k)`` concentrations
    answers, from its ``alpha``, ``beta`` (k,) and ``k``: shared by
    :class:`BetaConcentration` and :class:`~.hierarchical.HierarchicalBeta` (whose
    per-class posteriors are moment-matched Betas).

    ``answer_rule``: how the supervisor's answers relate to the concentrations.  None (the
    thesis): an answer about ``z`` is a Bernoulli draw with probability ``rho^T z``.
    ``(n_cells, n_min)``: "yes" when at least ``n_min`` of the image footprint's ``n_cells``
    cells hold a target (the image rule of Sec. 6.5.1 in cells:
    :func:`~.truth.image_answer_rule`); updates and :meth:`answer_prob` follow it."""

    answer_rule: tuple[int, int] | None = None

    def answer_counts(self, z: np.ndarray, y: float) -> tuple[np.ndarray, np.ndarray]:
        """``(successes (k,), failures (k,))`` that a label ``y`` (in [0, 1]; fractional for
        the asymptotic belief of Eq. 6.4.24) on ``z`` adds: ``(y z, (1 - y) z)`` (Eqs.
        6.4.21-6.4.22) under the Bernoulli rule, else the counting rule's moment-matched
        counts (:func:`_image_answer`) mixed by ``y``.  The posterior is read only for the
        latter."""
        y = float(y)
        if self.answer_rule is None or not z.sum() > 0:
            return y * z, (1.0 - y) * z
        _, (s1, f1), (s0, f0) = _image_answer(self.alpha, self.beta, z, self.answer_rule)
        return (y * s1 + (1 - y) * s0) * z, (y * f1 + (1 - y) * f0) * z

    def answer_prob(self, z) -> float:
        """The probability that the supervisor answers "yes" about an image of class
        distribution ``z`` (k,): ``mean^T z`` under the Bernoulli rule."""
        z = _as_z(z, self.k)
        if self.answer_rule is None or not z.sum() > 0:
            return float(self.predict(z))
        return _image_answer(self.alpha, self.beta, z, self.answer_rule)[0]

    @property
    def mean(self) -> np.ndarray:
        """Posterior mean concentrations ``alpha / (alpha + beta)``, (k,)."""
        return beta_mean(self.alpha, self.beta)

    def interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Equal-tailed credible interval of each concentration."""
        q = (1 - level) / 2
        return beta_ppf(q, self.alpha, self.beta), beta_ppf(1 - q, self.alpha, self.beta)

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
    answer_rule: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        self.answer_rule = _check_rule(self.answer_rule)
        positive_float(self.alpha0, "alpha0")
        positive_float(self.beta0, "beta0")
        if self.alpha is None:
            self.alpha = np.full(self.k, float(self.alpha0))
        if self.beta is None:
            self.beta = np.full(self.k, float(self.beta0))

    def copy(self) -> BetaConcentration:
        return type(self)(self.k, self.alpha0, self.beta0, self.alpha.copy(), self.beta.copy(),
                          self.answer_rule)

    def prior(self) -> BetaConcentration:
        """The prior ``Beta(alpha0, beta0)`` on all ``k`` classes: no labels."""
        return type(self)(self.k, self.alpha0, self.beta0, answer_rule=self.answer_rule)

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
        self.alpha, self.beta = beta_posterior(self.alpha, self.beta,
                                               *self.answer_counts(z, y))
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
