"""Online-learning benchmarks (issue targets): time per decision per trial for K = 10 bandits
in the vectorised runner (target <= 0.1 ms), its independence of the horizon T, and the wall
time of all of Table 5.11 (2000 trials, every algorithm; target <= 15 min), against a plain
per-trial Python loop of Thompson sampling as the baseline run in the same process."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.olp import BernoulliBandit, GaussianBandit
from reefscout.olp.ebrm import BayesEBRM

OUT = Path("bench-results/olp")
SEED = 1


def _loop_ts(n_trials: int, horizon: int, rng: np.random.Generator) -> float:
    """Reference: Thompson sampling one trial at a time in plain numpy; seconds/decision."""
    t0 = time.perf_counter()
    for _ in range(n_trials):
        mu = rng.random(10)
        a, b = np.ones(10), np.ones(10)
        for _t in range(horizon):
            k = int(np.argmax(rng.beta(a, b)))
            r = rng.random() < mu[k]
            a[k] += r
            b[k] += 1 - r
    return (time.perf_counter() - t0) / (n_trials * horizon)


def _decision_time(problem, horizon: int, turn: int, n_trials: int = 2000) -> float:
    """Seconds per decision per trial of Bayes-EBRM at ``turn`` of a ``horizon``-turn run,
    on belief states with ``turn - 1`` observations spread over the arms."""
    rng = np.random.default_rng(SEED)
    pol = BayesEBRM(problem, n_trials, horizon, rng)
    pol.n = rng.multinomial(turn - 1, np.full(problem.k, 1 / problem.k), n_trials).astype(float)
    if isinstance(problem, BernoulliBandit):
        pol.s = rng.binomial(pol.n.astype(int), rng.random((n_trials, problem.k))).astype(float)
    else:
        pol.s = rng.normal(size=pol.n.shape) * np.sqrt(pol.n)
    pol.select(turn)  # compile
    t0 = time.perf_counter()
    for _ in range(5):
        pol.select(turn)
    return (time.perf_counter() - t0) / (5 * n_trials)


def _pricing_decision(n_trials: int = 1000, turns: int = 20) -> tuple[float, float]:
    """Seconds per decision per trial of dynamic-pricing Bayes-EBRM (K = 5): the shipped
    expected maxima, and the plain form (draw theta first, einsum) on the same beliefs."""
    from reefscout.olp.pricing import DynamicPricing, PricingEBRM

    class Plain(PricingEBRM):
        def _expected_max(self, cov, z):
            chol = np.linalg.cholesky(cov + 1e-12 * np.eye(self.problem.k))
            m = self.m if chol.ndim == 3 else self.m[:, None]
            theta = m[..., None, :] + np.einsum("...ij,sj->...si", chol, z)
            return (-(theta @ self._L.T)).max(-1).mean(-1)

    out = []
    for cls in (PricingEBRM, Plain):
        pol = cls(DynamicPricing(), n_trials, 1000, np.random.default_rng(SEED))
        g = np.random.default_rng(SEED + 1)
        t0 = time.perf_counter()
        for t in range(1, turns + 1):
            pol.update(pol.select(t), (g.random(n_trials) < 0.5).astype(float))
        out.append((time.perf_counter() - t0) / (turns * n_trials))
    return out[0], out[1]


def main() -> int:
    from reefscout.experiments.olp import run_experiment

    console = Console()
    base = _loop_ts(20, 1000, np.random.default_rng(SEED))
    rows = []
    for prob, label in ((BernoulliBandit(10), "Bernoulli"), (GaussianBandit(10), "Gaussian")):
        ref = None
        for horizon in (10**3, 10**4, 10**5):
            dt = _decision_time(prob, horizon, turn=500)
            ref = ref or dt
            rows.append(dict(name=f"Bayes-EBRM {label} K=10 decision at t=500 of T={horizon}",
                             value=dt * 1e6, unit="us", baseline="T=1000 time; target 100 us",
                             ratio=f"{dt / ref:.2f}x T=1000; {dt / 1e-4:.2f}x target"))
    fast, plain = _pricing_decision()
    rows.append(dict(name="Dynamic-pricing Bayes-EBRM K=5: decision (select + update)",
                     value=fast * 1e6, unit="us", baseline=f"plain theta-first form "
                     f"{plain * 1e6:.0f} us", ratio=f"{plain / fast:.2f}x faster"))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = run_experiment("table-5.11", Path(tmp) / "t", seed=SEED)
        table = (folder / "table.md").read_text()
    wall = time.perf_counter() - t0
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) > 12 and cells[1] not in ("algorithm", "---"):
            us = float(cells[-1])
            rows.append(dict(name=f"Table 5.11 {cells[1]}: us/decision/trial (regret "
                             f"{float(cells[2]):.1f}, published {cells[11]})", value=us,
                             unit="us", baseline=f"loop TS {base * 1e6:.1f} us",
                             ratio=f"{us / 100:.3f}x target; {us / (base * 1e6):.2f}x the "
                                   "loop's time"))
    rows.append(dict(name="Table 5.11: every algorithm x 2000 trials x 1000 turns (2 cores)",
                     value=wall, unit="s", baseline="target 900 s", ratio=f"{wall / 900:.3f}x"))
    report(rows, "reefscout online-learning benchmarks", OUT, {"table": "5.11"}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
