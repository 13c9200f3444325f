"""Which AVoI weight would pass #6's 2-arm target, and what it costs on Table 5.11 (session 16).

    python scripts/olp_avoi_weight.py        # ~2 min on 2 cores

Bayes-EBRM (Table 5.8) weights both values of information by the turns left, T - t - 1.  The
variant here keeps that weight for the EVoI and gives the AVoI min(t, T - t - 1), Anytime-EBRM's
weight early in the trial (Table 5.10).  It is a measurement for the person steering, not the
thesis' algorithm and not used by the library.  Printed: the ratio to the exact Bayes-optimal
regret on the 2-arm Bernoulli bandit, T = 200 (decision gaps over 4000 trials, as
``reefscout olp reproduce two-arm``), for Bayes-EBRM, Anytime-EBRM and the variant; then
Table 5.11 (10 arms, T = 1000, 2000 trials, seed 2011 as the tests use) for Bayes-EBRM and the
variant on the same trials, with the paired difference.
"""

from __future__ import annotations

import numpy as np

from reefscout.olp import (
    AnytimeEBRM,
    BayesEBRM,
    BayesOptimalTable,
    BernoulliBandit,
    decision_gaps,
    run_trials,
)
from reefscout.olp.bandit_risks import BanditBelief
from reefscout.olp.ebrm import EBRMPolicy


class CappedAVoI(EBRMPolicy):
    """EVoI weighted by T - t - 1 (Table 5.8), AVoI by min(t, T - t - 1)."""

    name = "capped-AVoI"

    def select(self, t: int) -> np.ndarray:
        belief = BanditBelief(self.problem, self.n, self.s, grid=self.grid)
        done = t - 1
        w_evoi = float(self.horizon - done - 1)
        w_avoi = float(min(done, self.horizon - done - 1))
        voi = np.maximum(w_evoi * belief.expected_voi(), w_avoi * belief.asymptotic_voi())
        self.bound = None
        return self._argmax(voi - belief.immediate_risk())


def main() -> None:
    table = BayesOptimalTable(200)
    for cls in (BayesEBRM, AnytimeEBRM, CappedAVoI):
        gaps = decision_gaps(table, cls, 4000, np.random.default_rng(0))["gaps"]  # (T, trials)
        excess = gaps.sum(0).mean()
        print(f"2-arm, T = 200: {cls.name:13s} {(table.regret + excess) / table.regret:.3f} x "
              f"the optimum ({table.regret:.3f})")
    res = run_trials(BernoulliBandit(10), [BayesEBRM, CappedAVoI], 1000, 2000,
                     np.random.default_rng(2011))
    for r in res:
        lo, hi = r.ci95()
        print(f"Table 5.11: {r.name:13s} {r.mean:.1f} [{lo:.1f}, {hi:.1f}]")
    d = res[1].regret - res[0].regret
    print(f"paired, capped-AVoI - Bayes-EBRM: {d.mean():+.2f} +- "
          f"{1.959964 * d.std(ddof=1) / np.sqrt(len(d)):.2f}")


if __name__ == "__main__":
    main()
