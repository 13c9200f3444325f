"""A beta-concentration reward model whose prior is learned from the mission's own labels.

The thesis' model (:class:`~.reward.BetaConcentration`, Eqs. 6.4.3-6.4.9) gives every class
``k`` an independent ``rho_k ~ Beta(alpha0, beta0)`` with a fixed, hand-set prior; under the
flat Beta(1, 1) a class never asked about has mean 0.5, far above any reef's rate of targets,
so one likely "no" about a class sends the robot towards classes it knows nothing of.

:class:`HierarchicalBeta` shares the prior instead: ``rho_k ~ Beta(m nu, (1 - m) nu)`` for
every class, with the prior mean ``m`` and strength ``nu`` unknown and given a weak
hyperprior (uniform over a grid in logit ``m`` and log ``nu``).  Every label, on any class,
informs ``(m, nu)`` through the beta-binomial marginal likelihood of all classes' counts, and
so the belief about the classes not yet asked about: "targets are rare" is learned, not
assumed.  The posterior over the grid is exact (a finite mixture); each class's posterior is
the mixture of ``Beta(m nu + s_k, (1 - m) nu + f_k)`` over the grid, and is handed to the
planner and to EBRM as the Beta with the same mean and variance (moment matching, as the
thesis' asymptotic belief of Eq. 6.4.24 does), so every part built for Beta beliefs works
unchanged.  Counts are those of Eqs. (6.4.21)-(6.4.22): a label ``y`` on ``z`` adds ``y z``
successes and ``(1 - y) z`` failures, exact for one-hot ``z`` (or, with ``answer_rule``,
the counting rule's moment-matched counts: :meth:`~.reward.BetaBelief.answer_counts`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.special import betaln

from .._validate import positive_int
from ..errors import ConfigError, ValueRangeError
from .reward import BetaBelief, _as_z, _check_rule

__all__ = ["HierarchicalBeta"]


@functools.lru_cache(maxsize=16)
def _grid(m_range, nu_range, n_m, n_nu):
    """``(a, b, betaln(a, b))``, each ``(n_m * n_nu,)`` and read-only: the grid's Beta
    parameters (made once per grid: every hypothetical update copies the model)."""
    lo, hi = (np.log(v / (1 - v)) for v in m_range)
    m = 1 / (1 + np.exp(-np.linspace(lo, hi, n_m)))
    nu = np.exp(np.linspace(np.log(nu_range[0]), np.log(nu_range[1]), n_nu))
    M, NU = np.meshgrid(m, nu, indexing="ij")
    out = ((M * NU).ravel(), ((1 - M) * NU).ravel())
    out += (betaln(*out),)
    for v in out:
        v.flags.writeable = False
    return out


def _logsumexp(x: np.ndarray) -> float:
    """``scipy.special.logsumexp(x)`` of a finite 1-D ``x``, to the bit (SciPy 1.17's
    algorithm: the maxima apart, ``log1p``), without its array-API overhead (~100 us a call,
    most of a posterior's cost when EVoI asks for one per candidate and answer)."""
    mx = x.max()
    top = x == mx
    m = float(top.sum())
    s = np.exp(np.where(top, -np.inf, x) - mx).sum()
    if s != 0:
        s = s / m
    return float(np.log1p(s) + np.log(m) + mx)


@dataclass
class HierarchicalBeta(BetaBelief):
    """Per-class target concentrations with a shared, learned Beta prior (see the module).

    Parameters
    ----------
    k : number of classes
    m_range : range of the prior mean ``m`` on the grid (uniform in logit ``m``)
    nu_range : range of the prior strength ``nu = alpha + beta`` (uniform in log ``nu``)
    n_m, n_nu : grid points along each
    """

    k: int
    m_range: tuple[float, float] = (0.005, 0.95)
    nu_range: tuple[float, float] = (0.5, 50.0)
    n_m: int = 25
    n_nu: int = 9
    s: np.ndarray = field(default=None)  # type: ignore[assignment]
    f: np.ndarray = field(default=None)  # type: ignore[assignment]
    answer_rule: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        self.answer_rule = _check_rule(self.answer_rule)
        positive_int(self.k, "k")
        positive_int(self.n_m, "n_m")
        positive_int(self.n_nu, "n_nu")
        lo, hi = self.m_range
        if not 0 < lo < hi < 1:
            raise ConfigError(f"m_range={self.m_range}; expected 0 < lo < hi < 1")
        lo, hi = self.nu_range
        if not 0 < lo < hi:
            raise ConfigError(f"nu_range={self.nu_range}; expected 0 < lo < hi")
        self.s = np.zeros(self.k) if self.s is None else np.asarray(self.s, float).copy()
        self.f = np.zeros(self.k) if self.f is None else np.asarray(self.f, float).copy()
        self.m_range = (float(self.m_range[0]), float(self.m_range[1]))
        self.nu_range = (float(self.nu_range[0]), float(self.nu_range[1]))
        # (G,) the grid and its prior's normaliser betaln(a, b), per class
        self._a, self._b, self._b0 = _grid(self.m_range, self.nu_range, self.n_m, self.n_nu)
        self._cache = None
        self._memo: dict = {}  # updated()'s results, by (counts, z, y)
        # (s, f, T): T[g, k] = betaln(a_g + s_k, b_g + f_k) for the counts s, f; a posterior
        # for new counts recomputes only the columns whose counts changed (a label touches
        # the classes in its image; EVoI asks for a posterior per candidate and answer)
        self._terms = None

    # -- the posterior ---------------------------------------------------------------------
    def _post(self):
        """``(log weights (G,), alpha (k,), beta (k,))``: the grid posterior and each class's
        moment-matched Beta."""
        s, f = self.s, self.f  # read once: another thread may update the model meanwhile
        key = s.tobytes() + f.tobytes()
        cache = self._cache
        if cache is not None and cache[0] == key:
            return cache[1]
        a, b = self._a[:, None], self._b[:, None]  # (G, 1)
        terms = self._terms
        if terms is not None and terms[0].shape == s.shape:
            T = terms[2].copy()
            cols = np.flatnonzero((terms[0] != s) | (terms[1] != f))
            if cols.size:
                T[:, cols] = betaln(a + s[cols], b + f[cols])
        else:
            T = betaln(a + s, b + f)  # (G, k)
        self._terms = (s, f, T)
        # the beta-binomial marginal likelihood of every class's counts, uniform hyperprior
        logw = (T - self._b0[:, None]).sum(1)
        logw -= _logsumexp(logw)
        w = np.exp(logw)[:, None]
        s, f = s[None], f[None]  # (1, k)
        n = a + b + s + f
        m1 = (a + s) / n  # E[rho_k | grid point]
        m2 = m1 * (a + s + 1) / (n + 1)  # E[rho_k^2 | grid point]
        mean = (w * m1).sum(0)
        var = np.maximum((w * m2).sum(0) - mean**2, 1e-12)
        kappa = np.maximum(mean * (1 - mean) / var - 1, 1e-6)
        out = (logw, mean * kappa, (1 - mean) * kappa)
        # kept with the counts it is for: a reader on another thread (the supervisor's page)
        # that computed it from counts since updated cannot leave a stale posterior behind
        self._cache = (key, out)
        return out

    @property
    def alpha(self) -> np.ndarray:
        """``(k,)`` moment-matched Beta parameters of each class's posterior."""
        return self._post()[1]

    @property
    def beta(self) -> np.ndarray:
        return self._post()[2]

    def prior_mean(self) -> float:
        """The posterior mean of the shared prior mean ``m``: what a class never asked about
        is believed to hold now."""
        logw = self._post()[0]
        return float(np.exp(logw) @ (self._a / (self._a + self._b)))

    # -- the RewardModel protocol ----------------------------------------------------------
    def update(self, z, y: float) -> HierarchicalBeta:
        z = _as_z(z, self.k)
        if not 0.0 <= float(y) <= 1.0:
            raise ValueRangeError(f"label y = {y}; expected a value in [0, 1]")
        ds, df = self.answer_counts(z, y)
        self.s = self.s + ds
        self.f = self.f + df
        self._cache = None
        return self

    def updated(self, z, y: float) -> HierarchicalBeta:
        # memoised by (counts, z, y): while the link idles EBRM values the same candidates
        # (the classes' exemplars) against the same beliefs at every step
        z = _as_z(z, self.k)
        key = (self.belief_key(), z.tobytes(), float(y))
        hit = self._memo.get(key)
        if hit is None:
            hit = self.copy().update(z, y)
            hit._post()
            if len(self._memo) >= 256:
                self._memo.clear()
            self._memo[key] = hit
        return hit.copy()

    def copy(self) -> HierarchicalBeta:
        out = type(self)(self.k, self.m_range, self.nu_range, self.n_m, self.n_nu, self.s,
                         self.f, self.answer_rule)
        out._cache, out._terms = self._cache, self._terms
        return out

    def prior(self) -> HierarchicalBeta:
        return type(self)(self.k, self.m_range, self.nu_range, self.n_m, self.n_nu,
                          answer_rule=self.answer_rule)

    def grow(self, k: int) -> None:
        if k > self.k:
            self.s = np.concatenate([self.s, np.zeros(k - self.k)])
            self.f = np.concatenate([self.f, np.zeros(k - self.k)])
            self.k = k
            self._cache = None

    def belief_key(self) -> bytes:
        return self.s.tobytes() + self.f.tobytes()

    def to_dict(self) -> dict:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist(),
                "successes": self.s.tolist(), "failures": self.f.tolist(),
                "prior_mean": self.prior_mean()}
