"""Peer benchmark: our bandit baselines against two independent implementations, SMPyBandits
(Besson 2018) and bayesianbandits, on the same trials.

Table 5.11's problem (10-arm Bernoulli, Beta(1, 1) prior, T = 1000).  `olp.draw_trials` gives
the hidden means and outcomes; a peer playing arm a at turn t of trial i receives
``x[t - 1, i, a]``, exactly what our policy receives, so each trial's regret can be compared
pair by pair.  Each peer seeds its own random numbers (numpy's global state for SMPyBandits, a
Generator for bayesianbandits) from the trial's seed.

Pairs (ours / peer):
- TS / SMPyBandits ``Thompson`` and bayesianbandits ``ThompsonSampling`` (Beta(1, 1) posterior);
- UCB1, UCB-MOSS (horizon T) and Any-MOSS (alpha = 1.35), the textbook versions on the sample
  mean (``empirical = True``), / SMPyBandits ``UCB``, ``MOSSH``, ``MOSSAnytime``;
- V-IDS (quadrature grid) / bayesianbandits ``InformationDirectedSampling`` (1000 posterior
  samples, Russo & Van Roy's variance-based gain).

Reported per pair: both Bayes regrets, the mean paired difference (ours - peer) with its 95 %
interval, whether the pair agrees at the 5 % familywise level (the interval widened by
Bonferroni over the six pairs, z = 2.64, holds 0), and the time per decision per trial of each
(ours: the vectorised runner's time per turn divided by the trials it runs at once).  The
peers' TS and V-IDS are randomised differently from ours, so their paired differences carry
both policies' noise; the index policies differ only in the clock (SMPyBandits uses t - 1
rewards seen, we use turn t) and in tie-breaking.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from scipy.stats import norm

from bench_foundation import report

OUT = Path("bench-results/peers-olp")
SEED = 5
K, HORIZON = 10, 1000
N_SMPY = 400   # trials for the SMPyBandits pairs (~30 us per decision)
N_BB = 48      # trials for the bayesianbandits pairs (~1-2 ms per decision)


def _problem():
    from reefscout.olp import BernoulliBandit

    return BernoulliBandit(K)


def _trials(n: int):
    from reefscout.olp import draw_trials

    mu, x, _ = draw_trials(_problem(), HORIZON, n, np.random.default_rng(SEED))
    return mu, x


def _smpy_policy(name: str):
    import scipy.special

    # SMPyBandits 0.9.7 imports scipy.special.btdtri, which SciPy 1.14 removed; it is the
    # inverse regularised incomplete beta function, betaincinv (used only for quantiles)
    if not hasattr(scipy.special, "btdtri"):
        scipy.special.btdtri = scipy.special.betaincinv
    with contextlib.redirect_stdout(io.StringIO()):  # SMPyBandits prints on import
        from SMPyBandits.Policies import MOSSH, UCB, MOSSAnytime, Thompson
    return {"TS": lambda: Thompson(K), "UCB1": lambda: UCB(K),
            "UCB-MOSS": lambda: MOSSH(K, horizon=HORIZON),
            "Any-MOSS": lambda: MOSSAnytime(K, alpha=1.35)}[name]()


def _bb_agent(name: str, rng: np.random.Generator):
    from bayesianbandits import (
        Agent,
        Arm,
        DirichletClassifier,
        InformationDirectedSampling,
        ThompsonSampling,
    )

    arms = [Arm(k, reward_function=lambda s: np.take(s, 1, axis=-1),
                learner=DirichletClassifier({0: 1.0, 1: 1.0})) for k in range(K)]
    policy = {"TS": ThompsonSampling, "V-IDS": InformationDirectedSampling}[name]()
    return Agent(arms, policy, random_seed=rng)


def peer_job(spec: tuple, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Run one peer on trials ``lo..hi-1``: ``(per-trial regret, seconds)``."""
    peer, name, n, lo, hi = spec
    mu, x = _trials(n)
    regret = np.zeros(hi - lo)
    seconds = 0.0
    for j, i in enumerate(range(lo, hi)):
        g = np.random.default_rng(rng.integers(2**63))
        t0 = time.perf_counter()
        if peer == "SMPyBandits":
            # SMPyBandits draws from numpy's global state; seed it from the trial's seed
            np.random.seed(int(g.integers(2**32)))  # noqa: NPY002
            pol = _smpy_policy(name)
            pol.startGame()
            for t in range(HORIZON):
                a = int(pol.choice())
                pol.getReward(a, float(x[t, i, a]))
                regret[j] += mu[i].max() - mu[i, a]
        else:
            agent = _bb_agent(name, g)
            for t in range(HORIZON):
                (a,) = agent.pull()
                agent.update(np.array([float(x[t, i, a])]))
                regret[j] += mu[i].max() - mu[i, a]
        seconds += time.perf_counter() - t0
    return regret, seconds


def _ours(n: int) -> dict:
    from reefscout.olp import MOSS, UCB1, AnyMOSS, ThompsonSampling, run_trials
    from reefscout.olp.baselines import VIDS

    textbook = [type(f"{c.__name__}Textbook", (c,), {"empirical": True})
                for c in (UCB1, MOSS, AnyMOSS)]
    res = run_trials(_problem(), [ThompsonSampling, *textbook, VIDS], HORIZON, n,
                     np.random.default_rng(SEED))
    return {r.name: r for r in res}


def _paired(d: np.ndarray, z: float = 1.959964) -> tuple[float, float]:
    """Mean of the paired differences and the half-width ``z * sem``."""
    return float(d.mean()), float(z * d.std(ddof=1) / np.sqrt(len(d)))


def main() -> int:
    console = Console()
    missing = []
    for mod in ("SMPyBandits", "bayesianbandits"):
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        console.print(f"{', '.join(missing)} not installed (pip install smpybandits "
                      "bayesianbandits): bandit peer benchmark skipped")
        return 0
    from reefscout.parallel import run_jobs

    pairs = [("SMPyBandits", n, N_SMPY) for n in ("TS", "UCB1", "UCB-MOSS", "Any-MOSS")]
    pairs += [("bayesianbandits", n, N_BB) for n in ("TS", "V-IDS")]
    specs, owner = [], []
    for p, (peer, name, n) in enumerate(pairs):
        for lo in range(0, n, max(n // 4, 1)):  # four chunks per pair, two processes
            specs.append((peer, name, N_SMPY, lo, min(lo + max(n // 4, 1), n)))
            owner.append(p)
    console.print(f"peers: {len(specs)} chunks of {HORIZON}-turn trials ...")
    done = run_jobs(peer_job, specs, seed=SEED, n_workers=2)
    ours = _ours(N_SMPY)
    z_family = float(norm.ppf(1 - 0.05 / (2 * len(pairs))))  # Bonferroni, two-sided
    rows = []
    for p, (peer, name, n) in enumerate(pairs):
        parts = [d for d, o in zip(done, owner, strict=True) if o == p]
        theirs = np.concatenate([r for r, _ in parts])
        peer_s = sum(s for _, s in parts) / (n * HORIZON)
        mine = ours[name]
        m, h = _paired(mine.regret[:n] - theirs)
        _, h_family = _paired(mine.regret[:n] - theirs, z_family)
        agree = "agree" if abs(m) <= h_family else "DIFFER"
        rows.append(dict(
            name=f"{name} vs {peer}: Bayes regret, {n} paired trials", value=mine.regret[:n].mean(),
            unit="regret", baseline=f"{peer} {theirs.mean():.1f}",
            ratio=f"ours - peer {m:+.1f} +- {h:.1f} ({agree})"))
        rows.append(dict(
            name=f"{name} vs {peer}: time per decision per trial",
            value=1e6 * mine.seconds_per_decision,
            unit="us", baseline=f"{peer} {1e6 * peer_s:.0f} us",
            ratio=f"{peer_s / mine.seconds_per_decision:.0f}x faster"))
    report(rows, f"reefscout bandit baselines vs SMPyBandits and bayesianbandits "
                 f"(Bernoulli K = {K}, T = {HORIZON}, same trials)", OUT,
           {"k": K, "horizon": HORIZON, "trials_smpybandits": N_SMPY,
            "trials_bayesianbandits": N_BB}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
