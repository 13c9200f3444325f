"""Online learning problems with two hidden outcomes and one Beta-distributed parameter: the
thesis' coin game (Problem 1, Examples 1-2) and apple tasting (Problem 2, Example 3), with
exact risks and the Greedy-/AsympGreedy-EBRM policies (Algs. 1-2) for a temporal horizon.

Outcome ``x`` is 0 with probability ``theta`` and 1 otherwise, ``theta ~ Beta(alpha, beta)``.
Action ``a`` earns ``W[x, a]`` and shows the symbol ``O[x, a]``; an action whose two symbols
differ reveals ``x`` (a Beta update), one whose symbols agree reveals nothing.  The expected
reward ``r_a(theta) = theta W[0, a] + (1 - theta) W[1, a]`` is linear in theta, so every
expectation of a maximum over actions is exact: integrate the upper envelope of the lines
piece by piece with the Beta CDF and its first partial moment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special

from ..errors import ConfigError, ValueRangeError

__all__ = ["BinaryOLP", "apple_tasting", "coin_game", "expected_max_linear"]


def expected_max_linear(c: np.ndarray, d: np.ndarray, alpha: float, beta: float) -> float:
    """``E[max_a (c_a + d_a theta)]`` for ``theta ~ Beta(alpha, beta)``, exactly."""
    c, d = np.asarray(c, float), np.asarray(d, float)
    cuts = {0.0, 1.0}
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            if d[i] != d[j]:
                x = (c[j] - c[i]) / (d[i] - d[j])
                if 0 < x < 1:
                    cuts.add(float(x))
    pts = np.array(sorted(cuts))
    mean = alpha / (alpha + beta)
    F = special.betainc(alpha, beta, pts)
    G = special.betainc(alpha + 1, beta, pts)  # E[theta 1(theta <= x)] / mean
    total = 0.0
    for lo, hi, f0, f1, g0, g1 in zip(pts[:-1], pts[1:], F[:-1], F[1:], G[:-1], G[1:],
                                      strict=True):
        k = int(np.argmax(c + d * (lo + hi) / 2))
        total += c[k] * (f1 - f0) + d[k] * mean * (g1 - g0)
    return float(total)


@dataclass(frozen=True)
class BinaryOLP:
    """Reward matrix ``W (2, A)``, observation matrix ``O (2, A)``; see the module docstring."""

    W: np.ndarray
    O: np.ndarray

    def __post_init__(self) -> None:
        W, O = np.asarray(self.W, float), np.asarray(self.O)
        if W.ndim != 2 or W.shape[0] != 2 or O.shape != W.shape:
            raise ConfigError(f"W {W.shape} and O {O.shape} must both be (2, A)")
        object.__setattr__(self, "W", W)
        object.__setattr__(self, "O", O)

    @property
    def n_actions(self) -> int:
        return self.W.shape[1]

    @property
    def reveals(self) -> np.ndarray:
        return self.O[0] != self.O[1]

    def rewards(self, mean: float) -> np.ndarray:
        """Expected reward of each action at ``theta = mean``."""
        return mean * self.W[0] + (1 - mean) * self.W[1]

    def _lines(self):
        return self.W[1], self.W[0] - self.W[1]

    # -- risks (Table 5.3), for R remaining turns --------------------------------------
    def aleatoric_bayes_risk(self, alpha: float, beta: float, remaining: int) -> float:
        """``R (E[max_a W[x, a]] - E[max_a r_a(theta)])`` (Def. 3; Example 1: n / 4)."""
        m = alpha / (alpha + beta)
        ex = m * self.W[0].max() + (1 - m) * self.W[1].max()
        return remaining * (ex - expected_max_linear(*self._lines(), alpha, beta))

    def epistemic_risk(self, alpha: float, beta: float, remaining: int) -> float:
        """``R (E[max_a r_a(theta)] - max_a r_a(E theta))`` (Def. 4; Example 2)."""
        m = alpha / (alpha + beta)
        return remaining * (expected_max_linear(*self._lines(), alpha, beta)
                            - self.rewards(m).max())

    def immediate_risk(self, alpha: float, beta: float) -> np.ndarray:
        """Def. 12 with the ODOL policy 'best expected action for every remaining turn'."""
        r = self.rewards(alpha / (alpha + beta))
        return r.max() - r

    def expected_voi(self, alpha: float, beta: float, remaining: int) -> np.ndarray:
        """Eq. (5.4.7) exactly: ``(R - 1)(E_y[max_a r_a(posterior mean)] - max_a r_a)``."""
        m = alpha / (alpha + beta)
        r_now = self.rewards(m)
        r_up = self.rewards((alpha + 1) / (alpha + beta + 1))
        r_down = self.rewards(alpha / (alpha + beta + 1))
        if np.argmax(r_up) == np.argmax(r_down) == np.argmax(r_now):
            gain = 0.0  # the posterior ODOL policy never changes (by linearity, exactly 0)
        else:
            gain = m * r_up.max() + (1 - m) * r_down.max() - r_now.max()
        return np.where(self.reveals, (remaining - 1) * max(gain, 0.0), 0.0)

    def asymptotic_voi(self, alpha: float, beta: float, remaining: int) -> np.ndarray:
        """Eq. (5.4.29) with the Beta family (Remark 1): a revealing action adds Fisher
        information ``1 / (theta (1 - theta))``, moment-matched by
        ``Beta(alpha + m, beta + 1 - m)``; a non-revealing one adds none."""
        m = alpha / (alpha + beta)
        e0 = expected_max_linear(*self._lines(), alpha, beta)
        e1 = expected_max_linear(*self._lines(), alpha + m, beta + 1 - m)
        return np.where(self.reveals, (remaining - 1) * max(e0 - e1, 0.0), 0.0)

    def decide(self, alpha: float, beta: float, remaining: int, *, asymptotic: bool = True
               ) -> tuple[int, float]:
        """Greedy-EBRM (Alg. 1, ``asymptotic=False``) or AsympGreedy-EBRM (Alg. 2): the action
        of least process risk (ties: lowest index) and the risk bound ``U_t``."""
        if remaining < 1:
            raise ValueRangeError("no turns remain")
        voi = self.expected_voi(alpha, beta, remaining)
        if asymptotic:
            voi = np.maximum(voi, self.asymptotic_voi(alpha, beta, remaining))
        pr = self.immediate_risk(alpha, beta) - voi
        a = int(np.argmin(pr))
        bound = (self.aleatoric_bayes_risk(alpha, beta, remaining)
                 + self.epistemic_risk(alpha, beta, remaining) + pr[a])
        return a, float(bound)

    def simulate(self, theta: np.ndarray, horizon: int, alpha: float, beta: float,
                 rng: np.random.Generator, *, asymptotic: bool = True) -> dict:
        """Play ``horizon`` turns for each ``theta`` (trials,) from belief ``(alpha, beta)``;
        returns per-trial ``regret`` (expected, vs the theta-optimal action), ``actions``
        (trials, horizon) and ``reward`` (realised)."""
        theta = np.atleast_1d(np.asarray(theta, float))
        n = len(theta)
        x = (rng.random((n, horizon)) >= theta[:, None]).astype(int)  # 0 w.p. theta
        acts = np.zeros((n, horizon), int)
        regret = np.zeros(n)
        reward = np.zeros(n)
        decided: dict[tuple[float, float, int], int] = {}  # the decision is a function of these
        for i in range(n):
            a_, b_ = alpha, beta
            best = (theta[i] * self.W[0] + (1 - theta[i]) * self.W[1]).max()
            for t in range(horizon):
                key = (a_, b_, horizon - t)
                if key not in decided:
                    decided[key] = self.decide(a_, b_, horizon - t, asymptotic=asymptotic)[0]
                a = decided[key]
                acts[i, t] = a
                reward[i] += self.W[x[i, t], a]
                regret[i] += best - (theta[i] * self.W[0, a] + (1 - theta[i]) * self.W[1, a])
                if self.reveals[a]:
                    a_, b_ = a_ + (x[i, t] == 0), b_ + (x[i, t] == 1)
        return {"regret": regret, "actions": acts, "reward": reward}


def coin_game() -> BinaryOLP:
    """Problem 1: action 1 wins on heads, action 2 on tails; both reveal the flip."""
    return BinaryOLP(W=np.array([[1.0, 0.0], [0.0, 1.0]]), O=np.array([[1, 1], [0, 0]]))


def apple_tasting() -> BinaryOLP:
    """Problem 2: ``W = I``, ``O = [[1, 0], [0, 0]]``: only action 1 (taste) reveals x."""
    return BinaryOLP(W=np.eye(2), O=np.array([[1, 0], [0, 0]]))
