"""Online-learning benchmarks: Table 5.11's baselines (10-arm Bernoulli, T = 1000, 2000
trials) in the vectorised runner: time per decision per trial (target <= 0.1 ms) and the whole
table's wall time, against a plain per-trial Python loop of Thompson sampling as baseline."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.olp import (
    MOSS,
    UCB1,
    BernoulliBandit,
    KnowledgeGradient,
    ThompsonSampling,
    run_trials,
)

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


def main() -> int:
    console = Console()
    t0 = time.perf_counter()
    res = run_trials(BernoulliBandit(10), [ThompsonSampling, UCB1, MOSS, KnowledgeGradient],
                     1000, 2000, np.random.default_rng(SEED))
    wall = time.perf_counter() - t0
    base = _loop_ts(20, 1000, np.random.default_rng(SEED))
    rows = []
    for r in res:
        ratio = f"{r.seconds_per_decision / 1e-4:.3f}x target 0.1 ms"
        if r.name == "TS":
            ratio += f"; {base / r.seconds_per_decision:.0f}x faster than a per-trial loop"
        rows.append(dict(name=f"{r.name}: time per decision per trial (Bayes regret "
                         f"{r.mean:.1f})", value=r.seconds_per_decision * 1e6, unit="us",
                         baseline=f"loop TS {base * 1e6:.1f} us" if r.name == "TS" else "",
                         ratio=ratio))
    rows.append(dict(name="Table 5.11 baselines (4 algorithms x 2000 trials x 1000 turns)",
                     value=wall, unit="s", baseline="target 900 s for every algorithm",
                     ratio=f"{wall / 900:.4f}x"))
    report(rows, "reefscout online-learning benchmarks", OUT, {"table": "5.11"}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
