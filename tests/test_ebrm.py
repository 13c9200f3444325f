"""EBRM policies and the extra baselines against published numbers and exact optima."""

import numpy as np
import pytest
from scipy.stats import norm

from reefscout.olp import BernoulliBandit, GaussianBandit, ThompsonSampling, run_trials
from reefscout.olp.bandit_risks import BanditBelief
from reefscout.olp.baselines import IDS, VIDS, KGExplore, KGStar
from reefscout.olp.bayes_optimal import bayes_optimal_regret
from reefscout.olp.ebrm import AnytimeEBRM, BayesEBRM, EpiEBRM, GreedyEBRM, TaskEBRM

# Table 5.11 (mean, SE); KG*, IDS, V-IDS there are Russo & Van Roy's
PUB_5_11 = {"Bayes-EBRM": (17.2, 0.3), "Anytime-EBRM": (19.8, 0.4), "KG*": (18.4, 0.6),
            "IDS": (18.0, 0.4), "V-IDS": (18.1, 0.4)}
PUB_5_12 = {"Bayes-EBRM": (49.6, 0.6), "Anytime-EBRM": (57.2, 0.8), "KG*": (52.4, 1.3),
            "V-IDS": (58.4, 1.7)}


def _check_published(res, pub):
    z = norm.ppf(1 - 0.05 / (2 * len(res)))  # Bonferroni over the algorithms compared
    for r in res:
        mean, se = pub[r.name]
        assert abs(r.mean - mean) < z * np.hypot(r.sem, se), (r.name, r.mean, r.sem)


@pytest.mark.slow  # over 30 s: make test-all
def test_bernoulli_ebrm_and_baselines_match_table_5_11_on_fewer_trials():
    res = run_trials(BernoulliBandit(10), [BayesEBRM, AnytimeEBRM, KGStar, VIDS], 1000, 300,
                     np.random.default_rng(511))
    _check_published(res, PUB_5_11)


@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_table_5_11_in_full_and_the_bayes_ebrm_target():
    res = run_trials(BernoulliBandit(10), [BayesEBRM, AnytimeEBRM, KGStar, IDS, VIDS], 1000,
                     2000, np.random.default_rng(5110))
    _check_published(res, PUB_5_11)
    by = {r.name: r for r in res}
    assert by["Bayes-EBRM"].mean <= 17.5


@pytest.mark.slow  # ~3 min: make test-all
def test_gaussian_ebrm_and_baselines_match_table_5_12_on_fewer_trials():
    """Table 5.12 on 200 of its 5000 trials (the full table, ~80 min on one core, is
    ``reefscout olp reproduce table-5.12``, docs/guide/olp.md: Bayes-EBRM 49.6 +- 0.6).
    At 200 trials each mean's standard error is the published one (0.6-1.7 at 5000) times
    sqrt(25): ~3 (Bayes-EBRM) to ~8.5 (V-IDS), so this checks each algorithm against its
    published figure to ~+-8 (Bayes-EBRM) to ~+-22 (V-IDS) (Bonferroni, 95 %): a loose check
    of the table, the full one is the reproduction's."""
    res = run_trials(GaussianBandit(10), [BayesEBRM, AnytimeEBRM, KGStar, VIDS], 1000, 200,
                     np.random.default_rng(5120))
    _check_published(res, PUB_5_12)


def test_two_arm_bayes_ebrm_is_near_but_not_below_the_bayes_optimal_policy():
    """No policy beats the exact Bayes-optimal DP; Bayes-EBRM is far closer to it than TS.

    Horizon 100, 4000 trials: regret gaps to the optimum 0.155 +- 0.042 (EBRM) and 0.98 +- 0.035
    (TS) at this seed, so the factor-2 claim holds by about 8 standard errors."""
    opt = bayes_optimal_regret(100)
    res = {r.name: r for r in run_trials(BernoulliBandit(2), [BayesEBRM, ThompsonSampling], 100,
                                         4000, np.random.default_rng(2))}
    ebrm, ts = res["Bayes-EBRM"], res["TS"]
    assert ebrm.mean > opt - 4 * ebrm.sem
    assert (ebrm.mean - opt) < 0.5 * (ts.mean - opt)


def test_greedy_ebrm_is_the_knowledge_gradient_without_asymptotic_voi():
    """On a belief state where some arm has EVoI = 0 but AVoI > 0, the two differ."""
    p = BernoulliBandit(2)
    n = np.array([[0.0, 40.0]])
    s = np.array([[0.0, 28.0]])  # arm 2 looks good (0.69); arm 1 unexplored
    b = BanditBelief(p, n, s)
    assert b.asymptotic_voi()[0, 0] > 0
    pols = {c.name: c(p, 1, 100, np.random.default_rng(0)) for c in (BayesEBRM, GreedyEBRM)}
    for pol in pols.values():
        pol.n, pol.s = n.copy(), s.copy()
        pol.select(1)
    assert np.all(pols["Bayes-EBRM"].process_risk <= pols["Greedy-EBRM"].process_risk + 1e-12)


def test_risk_bound_never_exceeds_the_initial_risk():
    """U_t = initial risk + ProcessRisk(a*) and ProcessRisk(a*) <= ProcessRisk(greedy) <= 0."""
    p = BernoulliBandit(5)
    pol = BayesEBRM(p, 50, 200, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    pol.n = rng.integers(0, 30, (50, 5)).astype(float)
    pol.s = rng.binomial(pol.n.astype(int), 0.5).astype(float)
    arms = pol.select(20)
    b = BanditBelief(p, pol.n, pol.s)
    initial = (200 - 19) * (b.epistemic() + b.aleatoric())
    assert np.all(pol.bound <= initial + 1e-9)
    assert np.all(pol.process_risk[np.arange(50), arms] <= 1e-12)


def test_epi_ebrm_identifies_the_best_arm_better_than_kg_explore_and_bayes_ebrm():
    """Horizon 150, 150 trials: the paired differences are 9.3 and 6.3 standard errors at
    this seed (4 required)."""
    res = {r.name: r for r in run_trials(BernoulliBandit(10), [EpiEBRM, KGExplore, BayesEBRM],
                                         150, 150, np.random.default_rng(11),
                                         checkpoints=[150])}
    epi = res["Epi-EBRM"].curves["epistemic"][-1]
    for other in ("KG Explore", "Bayes-EBRM"):
        d = res[other].curves["epistemic"][-1] - epi
        assert d.mean() > 4 * d.std(ddof=1) / np.sqrt(len(d)), other


def test_task_ebrm_with_no_post_trial_patients_is_bayes_ebrm():
    p = BernoulliBandit(4)
    rng = np.random.default_rng(3)
    n = rng.integers(0, 20, (100, 4)).astype(float)
    s = rng.binomial(n.astype(int), 0.5).astype(float)
    picks = []
    for cls in (BayesEBRM, TaskEBRM.with_post(0)):
        pol = cls(p, 100, 50, np.random.default_rng(0))  # same tie-breaking stream
        pol.n, pol.s = n.copy(), s.copy()
        picks.append((pol.select(7), pol.bound.copy()))
    assert np.array_equal(picks[0][0], picks[1][0]) and np.allclose(picks[0][1], picks[1][1])
    big = TaskEBRM.with_post(10**6)(p, 2, 50, np.random.default_rng(0))
    assert big.weights(10) == (10**6 + 40.0, 10**6 + 39.0)


def test_ids_is_bernoulli_only():
    with pytest.raises(TypeError, match="VIDS"):
        run_trials(GaussianBandit(3), [IDS], 5, 4, np.random.default_rng(0))


def test_double_sampling_count_follows_the_truncated_normal_false_alarm_rule():
    from scipy.stats import truncnorm

    from reefscout.olp.baselines import double_sampling_count

    rng = np.random.default_rng(7)
    p = rng.dirichlet(np.full(5, 0.4), size=200)
    got = double_sampling_count(p, n_max=1000)
    for row, n in zip(p, got, strict=True):
        best = row.argmax()
        pfa = []
        for a, pa in enumerate(row):
            if a == best:
                continue
            sd = np.sqrt(pa * (1 - pa))
            pfa.append(0.0 if sd == 0 else
                       truncnorm.sf(row[best], -pa / sd, (1 - pa) / sd, loc=pa, scale=sd))
        want = np.clip(np.log(1 / np.mean(pfa)), 1, 1000) if np.mean(pfa) > 0 else 1000
        assert n == int(want)
    # sure of the best arm -> the cap (greedy); no idea -> one draw (Thompson sampling)
    assert double_sampling_count(np.array([[1.0, 0.0, 0.0]]), n_max=50)[0] == 50
    assert double_sampling_count(np.full((1, 4), 0.25))[0] == 1
    with pytest.raises(ValueError, match="K >= 2"):
        double_sampling_count(np.ones((3, 1)))


def test_double_sampling_matches_probability_when_uncertain_and_thompson_rates():
    """With a flat belief DS draws one candidate: it plays each arm w.p. P(a* = a) = 1/K."""
    from reefscout.olp.baselines import DoubleSampling

    n = 20_000
    pol = DoubleSampling(BernoulliBandit(4), n, 100, np.random.default_rng(3))
    freq = np.bincount(pol.select(1), minlength=4) / n
    assert np.all(np.abs(freq - 0.25) < 4 * np.sqrt(0.25 * 0.75 / n))
    # one arm has clearly won: DS exploits it in every trial
    pol.n[:, 0], pol.s[:, 0] = 200, 180
    pol.n[:, 1:], pol.s[:, 1:] = 200, 40
    assert np.all(pol.select(2) == 0)
