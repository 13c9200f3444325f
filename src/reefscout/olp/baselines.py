"""Further bandit baselines of Tables 5.11-5.13 (beyond :mod:`.policies`): KG Explore, KG*,
top-two expected improvement, information-directed sampling (IDS, V-IDS) and double sampling.

All act on many trials at once through :class:`~reefscout.olp.policies.Policy`.
"""

from __future__ import annotations

import numba
import numpy as np

from .._stats import norm_cdf, norm_pdf
from .bandit_risks import BanditBelief
from .bandits import BernoulliBandit
from .policies import Greedy

__all__ = ["IDS", "TTEI", "VIDS", "DoubleSampling", "KGExplore", "KGStar", "KGStarExplore",
           "double_sampling_count"]


def _f(z):
    """``z Phi(z) + phi(z)``: ``E[(X)^+] = s f(m / s)`` for ``X ~ N(m, s^2)``."""
    return z * norm_cdf(z) + norm_pdf(z)


def _mean_sd(belief: BanditBelief) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(belief.problem, BernoulliBandit):
        a, b = belief.alpha, belief.beta
        return belief.mean, np.sqrt(a * b / ((a + b) ** 2 * (a + b + 1)))
    return belief.mean, belief.sd


class KGExplore(Greedy):
    """KG Explore (Frazier et al. 2008): play the arm with the largest knowledge gradient
    (Greedy-EBRM for best-arm identification)."""

    name = "KG Explore"

    def select(self, t: int) -> np.ndarray:
        return self._argmax(BanditBelief(self.problem, self.n, self.s).expected_voi())


class KGStar(Greedy):
    """KG* (Ryzhov, Frazier & Powell 2010) as a linear lookahead: for each arm k and pull count
    m, the value ``m mu_k + (R - m) E[max(mu'_k(m), c_k)]`` of pulling k m times and then playing
    the best arm for the remaining ``R`` turns (``c_k`` = best other mean, ``mu'_k(m)`` the
    preposterior mean, normal with variance ``Var(mu_k) - Var_post(m)``; for Beta beliefs
    ``Var(mu_k) m / (alpha + beta + m)``, a normal approximation); play the arm of the largest
    value.  ``m`` runs over ``n_m`` geometrically spaced counts in ``1..R`` (O(K n_m) per
    decision rather than the O(K T) of the full scan)."""

    name = "KG*"
    n_m = 48

    def select(self, t: int) -> np.ndarray:
        R = self.horizon - t + 1
        mean, _best, gain, ms = self._lookahead(R)
        value = ms * mean[..., None] + (R - ms) * gain
        return self._argmax(value.max(-1))

    def _lookahead(self, R: int):
        """``(mean (n, K), best (n, 1), E[max(mu'_k(m), c_k)] (n, K, M), m (M,))``."""
        belief = BanditBelief(self.problem, self.n, self.s)
        mean, sd = _mean_sd(belief)
        ms = np.unique(np.geomspace(1, max(R, 1), self.n_m).round()).astype(np.float64)
        order = np.sort(mean, axis=1)
        best = order[:, -1:]
        others = np.where(mean == best, order[:, -2:-1], best)
        if isinstance(self.problem, BernoulliBandit):
            conc = belief.alpha + belief.beta
            st = sd[..., None] * np.sqrt(ms / (conc[..., None] + ms))
        else:
            nv = self.problem.noise_sd**2
            post = 1 / (1 / sd[..., None] ** 2 + ms / nv)
            st = np.sqrt(np.maximum(sd[..., None] ** 2 - post, 1e-300))
        return mean, best, others[..., None] + st * _f((mean - others)[..., None] / st), ms


class KGStarExplore(KGStar):
    """KG* Explore: the best-arm-identification form of KG* (Ryzhov et al. 2010), the largest
    knowledge gradient *per measurement* over m pulls, ``max_m (E[max(mu'_k(m), c_k)] -
    max mu_hat) / m``, on the same preposterior as :class:`KGStar`."""

    name = "KG* Explore"

    def select(self, t: int) -> np.ndarray:
        _, best, gain, ms = self._lookahead(self.horizon - t + 1)
        return self._argmax(((gain - best[..., None]) / ms).max(-1))


class TTEI(Greedy):
    """Top-two expected improvement (Qin, Klabjan & Russo 2017), beta = 1/2: the arm ``I`` of
    largest ``E[(mu_i - max_j mu_hat_j)^+]`` with probability beta, otherwise the arm ``J != I``
    of largest ``E[(mu_j - mu_I)^+]``.  Beta beliefs use their moment-matched normals."""

    name = "TTEI"
    beta = 0.5

    def select(self, t: int) -> np.ndarray:
        mean, sd = _mean_sd(BanditBelief(self.problem, self.n, self.s))
        ei = sd * _f((mean - mean.max(1, keepdims=True)) / sd)
        top = self._argmax(ei)
        rows = np.arange(len(top))
        d_mean = mean - mean[rows, top][:, None]
        d_sd = np.sqrt(sd**2 + sd[rows, top][:, None] ** 2)
        rel = d_sd * _f(d_mean / d_sd)
        rel[rows, top] = -np.inf
        second = self._argmax(rel)
        return np.where(self.rng.random(len(top)) < self.beta, top, second)


@numba.njit(cache=True)
def _ids_choice(delta, gain, u):
    """Minimise the information ratio ``(q D_a + (1-q) D_b)^2 / (q g_a + (1-q) g_b)`` over
    pairs (a, b) and q in [0, 1] (the optimum has support on two actions; R&VR 2018 Prop. 6);
    sample a with probability q."""
    n, k = delta.shape
    out = np.empty(n, np.int64)
    for i in range(n):
        best, ba, bb, bq = np.inf, 0, 0, 1.0
        for a in range(k):
            for b in range(a, k):
                da, db, ga, gb = delta[i, a], delta[i, b], gain[i, a], gain[i, b]
                cands = [0.0, 1.0]
                if da != db and ga != gb:
                    q = db / (db - da) - 2 * gb / (ga - gb)
                    if 0.0 < q < 1.0:
                        cands.append(q)
                for q in cands:
                    g = q * ga + (1 - q) * gb
                    d = q * da + (1 - q) * db
                    r = d * d / g if g > 0 else (0.0 if d <= 0 else np.inf)
                    if r < best:
                        best, ba, bb, bq = r, a, b, q
        out[i] = ba if u[i] < bq else bb
    return out


class _IDSBase(Greedy):
    variance = True

    def select(self, t: int) -> np.ndarray:
        belief = BanditBelief(self.problem, self.n, self.s)
        p, M = belief.optimal_arm()
        mean = belief.mean
        rho = np.einsum("nj,njj->n", p, M)  # E[max mu]
        delta = np.maximum(rho[:, None] - mean, 0.0)
        if self.variance:
            gain = np.einsum("nj,naj->na", p, (M - mean[..., None]) ** 2)
        else:  # mutual information of the Bernoulli outcome and a*
            q = np.clip(M, 1e-12, 1 - 1e-12)
            m = np.clip(mean, 1e-12, 1 - 1e-12)[..., None]
            kl = q * np.log(q / m) + (1 - q) * np.log((1 - q) / (1 - m))
            gain = np.einsum("nj,naj->na", p, kl)
        return _ids_choice(delta, gain, self.rng.random(len(mean)))


class VIDS(_IDSBase):
    """Variance-based IDS (Russo & Van Roy 2018, Alg. 3 on a grid)."""

    name = "V-IDS"


class IDS(_IDSBase):
    """IDS with the mutual-information gain (Russo & Van Roy 2018, Alg. 2 on a grid);
    Bernoulli bandits only."""

    name = "IDS"
    variance = False

    def select(self, t: int) -> np.ndarray:
        if not isinstance(self.problem, BernoulliBandit):
            raise TypeError("IDS (mutual information) is implemented for Bernoulli bandits; "
                            "use VIDS for Gaussian bandits")
        return super().select(t)


def double_sampling_count(p: np.ndarray, n_max: int = 1000) -> np.ndarray:
    """Number of candidate-arm draws of double sampling (Urteaga & Wiggins 2018, Eq. 11).

    ``p``: ``(n, K)`` probabilities that each arm is optimal.  With ``w = max_a p_a`` and the
    per-arm "false alarm" probability ``p_FA(a) = 1 - F_a(w)``, ``F_a`` the CDF of a normal of
    mean ``p_a`` and variance ``p_a (1 - p_a)`` (the variance of the optimality indicator)
    truncated to ``[0, 1]``, the count is ``N = log(1 / mean_{a != a_hat} p_FA(a))`` clipped to
    ``[1, n_max]`` (``n_max`` when no other arm can be optimal).  Returns ``(n,)`` int64.
    """
    p = np.asarray(p, np.float64)
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"p must be (trials, K >= 2) optimal-arm probabilities, got {p.shape}")
    if n_max < 1:
        raise ValueError(f"n_max must be >= 1, got {n_max}")
    best = p.argmax(1)
    w = p[np.arange(len(p)), best][:, None]
    sd = np.sqrt(p * (1 - p))
    safe = np.where(sd > 0, sd, 1.0)
    lo, hi = norm_cdf(-p / safe), norm_cdf((1 - p) / safe)
    cdf = (norm_cdf((w - p) / safe) - lo) / np.maximum(hi - lo, 1e-300)
    # a point mass (sd = 0) sits at 0 here (p_a = 1 only for the best arm): never above w
    pfa = np.where(sd > 0, np.clip(1.0 - cdf, 0.0, 1.0), 0.0)
    others = np.ones_like(p, dtype=bool)
    others[np.arange(len(p)), best] = False
    mean_pfa = (pfa * others).sum(1) / (p.shape[1] - 1)
    with np.errstate(divide="ignore"):
        n = np.log(1.0 / mean_pfa)
    return np.clip(np.nan_to_num(n, posinf=n_max), 1, n_max).astype(np.int64)


class DoubleSampling(Greedy):
    """Double sampling (Urteaga & Wiggins 2018, Alg. 1): draw ``N`` candidate arms from the
    probability that each arm is optimal and play the most frequent (ties at random); ``N``
    from :func:`double_sampling_count` grows as the belief about the best arm firms up, so DS
    is Thompson sampling (``N = 1``) while uncertain and greedy on ``P(a* = a)`` when sure.

    The paper estimates ``P(a* = a)`` from ``M = 1000`` posterior draws and notes larger ``M``
    does not change the regret; here it comes from the same grid quadrature as IDS (the
    ``M -> infinity`` limit), which is exact to ~1e-6 and cheaper.
    """

    name = "DS"
    n_max = 1000

    def select(self, t: int) -> np.ndarray:
        p, _ = BanditBelief(self.problem, self.n, self.s).optimal_arm()
        p = np.clip(p, 0.0, None)
        p /= p.sum(1, keepdims=True)
        counts = self.rng.multinomial(double_sampling_count(p, self.n_max), p)
        return self._argmax(counts.astype(np.float64))
