"""Bandit baselines and the trial runner against closed forms and published numbers."""

from typing import ClassVar

import numpy as np
import pytest
from scipy.stats import norm

from reefscout.olp import (
    MOSS,
    UCB1,
    AnyMOSS,
    BernoulliBandit,
    GaussianBandit,
    Greedy,
    Policy,
    ThompsonSampling,
    draw_trials,
    run_trials,
)


def test_one_turn_regret_is_the_closed_form():
    """With K = 2 arms, mu ~ Beta(1, 1) and one turn, any arm choice independent of mu has
    Bayes regret E[max(mu1, mu2)] - E[mu] = 2/3 - 1/2 = 1/6."""
    (r,) = run_trials(BernoulliBandit(2), [Greedy], 1, 200_000, np.random.default_rng(0))
    assert abs(r.mean - 1 / 6) < 4 * r.sem
    # Gaussian N(0, 1) prior: E[max of 2] = 1 / sqrt(pi)
    (g,) = run_trials(GaussianBandit(2), [Greedy], 1, 200_000, np.random.default_rng(1))
    assert abs(g.mean - 1 / np.sqrt(np.pi)) < 4 * g.sem


# Table 5.11 (10-arm Bernoulli, Beta(1,1), T = 1000, 2000 trials): mean +- SE, median
TABLE_5_11 = {"TS": (28.4, 0.3, 25.1), "UCB1": (133.6, 0.4, 135.0),
              "UCB-MOSS": (51.2, 0.2, 49.8), "Any-MOSS": (53.9, 0.2, 52.1)}
# Table 5.12 (10-arm Gaussian, N(0,1) prior, unit noise, T = 1000, 5000 trials)
TABLE_5_12 = {"TS": (69.5, 0.5, 61.7), "UCB1": (94.4, 0.4, 90.3), "UCB-MOSS": (51.2, 0.6, 40.2),
              "Any-MOSS": (58.0, 0.8, 41.3)}


@pytest.mark.parametrize("table", ["5.11", "5.12"])
def test_baselines_match_published_tables(table):
    problem, n, pub = ((BernoulliBandit(10), 2000, TABLE_5_11) if table == "5.11" else
                       (GaussianBandit(10), 5000, TABLE_5_12))
    res = run_trials(problem, [ThompsonSampling, UCB1, MOSS, AnyMOSS], 1000, n,
                     np.random.default_rng(2011 if table == "5.11" else 2012))
    # family-wise 95 % over the algorithms compared (Bonferroni): z = Phi^-1(1 - 0.05 / 2m)
    z = norm.ppf(1 - 0.05 / (2 * len(res)))
    for r in res:
        mean, se, median = pub[r.name]
        assert abs(r.mean - mean) < z * np.hypot(r.sem, se), r.name
        # medians: the sample median's SE is ~1.25 x the mean's for these skewed regrets
        assert abs(r.percentiles()[50] - median) < 4 * 1.25 * np.hypot(r.sem, se), r.name


def test_policies_share_hidden_parameters_and_order_sensibly():
    res = {r.name: r for r in run_trials(BernoulliBandit(10), [ThompsonSampling, MOSS, UCB1],
                                         300, 400, np.random.default_rng(3))}
    assert res["TS"].mean < res["UCB-MOSS"].mean < res["UCB1"].mean
    lo, hi = res["TS"].ci95()
    assert lo < res["TS"].mean < hi


class _RoundRobin(Policy):
    """Plays arm (t - 1) mod K and keeps every reward it receives, (horizon, trials)."""

    name = "round-robin"
    seen: ClassVar[list] = []

    def select(self, t):
        return np.full(self.n.shape[0], (t - 1) % self.problem.k)

    def update(self, arms, rewards):
        super().update(arms, rewards)
        _RoundRobin.seen.append(rewards.copy())


@pytest.mark.parametrize("means", [None, np.array([0.2, 0.5, 0.9])])
def test_draw_trials_hands_out_exactly_the_runners_trials(means):
    """An outside implementation given draw_trials' outcomes sees what our policies see, and
    the regret of a fixed arm sequence is sum_t (max mu - mu_{a_t}) on draw_trials' means."""
    problem, horizon, n = BernoulliBandit(3), 7, 50
    _RoundRobin.seen = []
    (r,) = run_trials(problem, [_RoundRobin], horizon, n, np.random.default_rng(9), means=means)
    mu, x, _ = draw_trials(problem, horizon, n, np.random.default_rng(9), means=means)
    assert x.shape == (horizon, n, 3) and mu.shape == (n, 3)
    arms = np.arange(horizon) % 3
    np.testing.assert_array_equal(np.stack(_RoundRobin.seen), x[np.arange(horizon), :, arms])
    expected = sum(mu.max(1) - mu[:, a] for a in arms)
    np.testing.assert_allclose(r.regret, expected)
    if means is not None:
        np.testing.assert_array_equal(mu, np.broadcast_to(means, (n, 3)))


def test_bayes_optimal_dp_closed_forms_and_limit():
    from reefscout.olp.bayes_optimal import (
        bayes_optimal_regret,
        bayes_optimal_value,
        expected_max_of_two,
    )

    assert expected_max_of_two(1, 1) == pytest.approx(2 / 3)
    # T = 1: any first pull earns 1/2; T = 2 by hand: 1/2 + (1/2 * 2/3 + 1/2 * 1/2) = 13/12
    assert bayes_optimal_value(1) == pytest.approx(0.5)
    assert bayes_optimal_value(2) == pytest.approx(13 / 12)
    assert bayes_optimal_regret(2) == pytest.approx(2 * 2 / 3 - 13 / 12)
    # no policy beats it: Thompson sampling's Bayes regret at T = 200 is higher
    r_opt = bayes_optimal_regret(200)
    (ts,) = run_trials(BernoulliBandit(2), [ThompsonSampling], 200, 4000,
                       np.random.default_rng(7))
    assert r_opt < ts.mean - 2 * ts.sem
    assert r_opt > 0


@pytest.mark.slow  # an end-to-end reproduction over 10 s: make test-all
def test_table_reproduction_quick(tmp_path):
    import csv
    import json

    from reefscout.experiments.olp import run_experiment

    out = run_experiment("two-arm", tmp_path / "t", trials=300, seed=1)
    with (out / "results.csv").open() as fh:
        rows = {r["algorithm"]: r for r in csv.DictReader(fh)}
    assert float(rows["Bayes-optimal (exact DP)"]["mean"]) < float(rows["TS"]["mean"])
    assert set(rows) >= {"TS", "UCB1", "UCB-MOSS", "Bayes-EBRM", "Epi-EBRM"}
    epi = float(rows["Epi-EBRM"]["final_epistemic"])
    assert epi < float(rows["Bayes-EBRM"]["final_epistemic"])
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == 1 and meta["status"] == "complete"
    assert list((out / "figures").glob("*.png"))
    # the exact optimum's MC row agrees with the DP, and every gap-decomposed algorithm has
    # a non-negative excess over it
    opt = float(rows["Bayes-optimal (exact DP)"]["mean"])
    mc = rows["Bayes-optimal (DP)"]
    assert abs(float(mc["mean"]) - opt) < 4 * float(mc["sem"])
    with (out / "gaps.csv").open() as fh:
        gaps = {r["algorithm"]: r for r in csv.DictReader(fh)}
    assert float(gaps["Bayes-EBRM"]["excess"]) > 0 and float(gaps["TS"]["ratio"]) > 1
    with (out / "explore.csv").open() as fh:  # per turn, the share of trials exploring
        turns = list(csv.DictReader(fh))
    assert [int(r["turn"]) for r in turns] == list(range(1, 201))
    assert {"Bayes-optimal (DP)", "Bayes-EBRM", "TS"} <= set(turns[0])
    assert all(0.0 <= float(v) <= 1.0 for r in turns for k, v in r.items() if k != "turn")
    assert float(turns[0]["Bayes-optimal (DP)"]) == 0.0  # both arms at Beta(1, 1): no lower


def test_bernoulli_kg_closed_form_against_monte_carlo():
    from reefscout.olp import bernoulli_kg

    rng = np.random.default_rng(8)
    a = rng.integers(1, 20, (6, 4)).astype(float)
    b = rng.integers(1, 20, (6, 4)).astype(float)
    kg = bernoulli_kg(a, b)
    n = 200_000
    for i in range(len(a)):
        m = a[i] / (a[i] + b[i])
        for k in range(4):
            # simulate the next outcome of arm k from its predictive, update, take the max
            y = rng.random(n) < m[k]
            mk = (a[i, k] + y) / (a[i, k] + b[i, k] + 1)
            others = np.delete(m, k).max()
            gains = np.maximum(mk, others) - m.max()
            se = gains.std() / np.sqrt(n)
            assert abs(kg[i, k] - gains.mean()) < 4 * se + 1e-12
    assert np.all(kg >= -1e-15)  # information never hurts the terminal decision


def test_knowledge_gradient_matches_russo_van_roy():
    """KG on Table 5.11's problem: 51.0 +- 1.5 (Russo & Van Roy 2018, quoted by the thesis)."""
    from reefscout.olp import KnowledgeGradient

    (kg,) = run_trials(BernoulliBandit(10), [KnowledgeGradient], 1000, 2000,
                       np.random.default_rng(2018))
    assert abs(kg.mean - 51.0) < 1.96 * np.hypot(kg.sem, 1.5)


def test_runner_records_decision_time_per_turn():
    res = run_trials(BernoulliBandit(3), [ThompsonSampling], 40, 16, np.random.default_rng(4))
    ts = res[0].turn_seconds
    assert ts.shape == (40,) and np.all(ts > 0)
    assert res[0].seconds_per_decision == pytest.approx(ts.mean())


def test_expected_task_regret_matches_realized_under_the_prior():
    """With theta drawn from the prior, the posterior's forecast of the post-trial failures
    (``post * epistemic``) and the failures against the true means have the same expectation
    (tower property)."""
    post = 200
    (ts,) = run_trials(BernoulliBandit(2), [ThompsonSampling], 20, 20_000,
                       np.random.default_rng(11), checkpoints=(20,), post=post)
    realized = ts.curves["task_regret"][-1]
    expected = ts.curves["expected_task_regret"][-1]
    d = realized - expected
    assert abs(d.mean()) < 4 * d.std(ddof=1) / np.sqrt(len(d))
    # the in-trial part is shared, and neither post-trial part is negative
    in_trial = ts.curves["regret"][-1]
    assert np.all(expected >= in_trial - 1e-12) and np.all(realized >= in_trial - 1e-12)


def test_bayes_optimal_table_agrees_with_the_value_dp_and_with_simulation():
    from reefscout.olp import BayesOptimal, BayesOptimalTable
    from reefscout.olp.bayes_optimal import bayes_optimal_value

    for T in range(1, 13):  # two separately written recursions
        assert BayesOptimalTable(T).value == pytest.approx(bayes_optimal_value(T), rel=1e-12)
    assert BayesOptimalTable(5, 2.0, 3.0).value == pytest.approx(bayes_optimal_value(5, 2, 3))
    table = BayesOptimalTable(50)
    (opt,) = run_trials(BernoulliBandit(2), [BayesOptimal], 50, 20_000,
                        np.random.default_rng(12))
    assert abs(opt.mean - table.regret) < 4 * opt.sem


def test_decision_gaps_add_up_to_the_excess_regret():
    """Performance-difference lemma: the mean summed gap of a policy is its Bayes regret minus
    the optimum's; the optimal policy has no gap, and no gap is negative."""
    from reefscout.olp import BayesOptimal, BayesOptimalTable, decision_gaps

    table = BayesOptimalTable(30)
    d = decision_gaps(table, ThompsonSampling, 20_000, np.random.default_rng(13))
    assert d["gaps"].shape == (30, 20_000) and d["gaps"].min() >= -1e-12
    g = d["gaps"].sum(0)
    (ts,) = run_trials(BernoulliBandit(2), [ThompsonSampling], 30, 100_000,
                       np.random.default_rng(14))
    se = np.hypot(g.std(ddof=1) / np.sqrt(len(g)), ts.sem)
    assert abs(g.mean() - (ts.mean - table.regret)) < 4 * se
    best = decision_gaps(table, BayesOptimal, 2000, np.random.default_rng(15))
    assert np.abs(best["gaps"]).max() < 1e-12


def test_bayes_optimal_refuses_what_it_cannot_solve():
    from reefscout.errors import ConfigError
    from reefscout.olp import BayesOptimal, BayesOptimalTable

    with pytest.raises(ConfigError, match="2-arm Bernoulli"):
        BayesOptimal(BernoulliBandit(3), 4, 10, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="O\\(T\\^4\\)"):
        BayesOptimalTable(1000)
    table = BayesOptimalTable(4)
    with pytest.raises(ConfigError, match="not a state"):
        table.q(2, np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]]))  # counts sum to 1, not 2
    with pytest.raises(ConfigError, match="not a state"):
        table.q(2, np.array([[1.0, 1.0]]), np.array([[2.0, 0.0]]))  # 2 successes in 1 pull


def test_trial_notes_pair_task_ebrm_with_the_best_other_algorithm(tmp_path):
    """Figs. 5.1/5.8: the notes give, per N and measure, Task-EBRM minus the best other
    algorithm paired by trial; its mean is the difference of the two means in results.csv."""
    import csv
    import re

    from reefscout.experiments.olp import run_experiment

    out = run_experiment("trial", tmp_path / "t", trials=8, quick=True, seed=3)
    with (out / "results.csv").open() as fh:
        rows = {(r["setting"], r["algorithm"]): r for r in csv.DictReader(fh)}
    notes = (out / "table.md").read_text()
    found = re.findall(r"- (trial N=\d+), expected: .*Task-EBRM - ([^:]+): ([+-][\d.]+) "
                       r"\[([+-][\d.]+), ([+-][\d.]+)\]", notes)
    assert [f[0] for f in found] == ["trial N=0", "trial N=500", "trial N=2500",
                                     "trial N=25000"]
    for setting, other, m, lo, hi in found:
        n = setting.split("=")[1]
        task = float(rows[(setting, f"Task-EBRM (N={n})")]["final_expected_task_regret"])
        best = float(rows[(setting, other)]["final_expected_task_regret"])
        assert float(m) == pytest.approx(task - best, abs=0.006)
        assert float(lo) <= float(m) <= float(hi)
        others = [float(r["final_expected_task_regret"]) for (s, a), r in rows.items()
                  if s == setting and not a.startswith("Task-EBRM")]
        assert best == min(others)


def test_the_normal_functions_are_scipy_stats_norms_floats(rng):
    """``reefscout._stats`` (kept apart so that ``scipy.stats``' ~1 s import is not paid by
    every process) gives exactly ``scipy.stats.norm``'s values, tails and specials included."""
    from reefscout._stats import norm_cdf, norm_pdf, norm_ppf

    z = np.concatenate([rng.normal(0, 3, 2000), [0.0, -0.0, 1e-300, 40.0, -40.0, np.inf,
                                                   -np.inf, np.nan]])
    np.testing.assert_array_equal(norm_cdf(z), norm.cdf(z))
    np.testing.assert_array_equal(norm_pdf(z), norm.pdf(z))
    p = np.concatenate([rng.random(2000), [0.0, 1.0, 1e-300, 1 - 1e-16, np.nan]])
    np.testing.assert_array_equal(norm_ppf(p), norm.ppf(p))
    assert norm_cdf(0.3) == norm.cdf(0.3) and np.ndim(norm_pdf(0.3)) == 0


def test_the_beta_quantile_is_scipy_stats_betas_floats(rng):
    """``reefscout._stats.beta_ppf`` (the credible intervals the page shows) gives exactly
    ``scipy.stats.beta.ppf``'s values over the shapes a mission's beliefs reach."""
    from scipy.stats import beta

    from reefscout._stats import beta_ppf

    a, b = rng.uniform(0.05, 60, 3000), rng.uniform(0.05, 600, 3000)
    for q in (0.0, 1e-12, 0.025, 0.5, 0.975, 1.0):
        np.testing.assert_array_equal(beta_ppf(q, a, b), beta.ppf(q, a, b))
    q = rng.random(3000)
    np.testing.assert_array_equal(beta_ppf(q, a, b), beta.ppf(q, a, b))


def test_run_trials_names_a_wrong_policies_argument_and_nan_means():
    """A dict of policies failed as "'str' object is not callable" deep in the loop."""
    from reefscout.errors import ConfigError, ValueRangeError

    p = BernoulliBandit(k=3)
    for bad in ({"ts": ThompsonSampling}, [], ["ts"]):
        with pytest.raises(ConfigError, match="list of policy classes"):
            run_trials(p, bad, 10, 5, np.random.default_rng(0))
    with pytest.raises(ValueRangeError, match="NaN"):
        run_trials(p, [ThompsonSampling], 10, 5, np.random.default_rng(0),
                   means=np.array([np.nan, 0.5, 0.5]))


@pytest.mark.parametrize("policy", [UCB1, Greedy, ThompsonSampling, MOSS, AnyMOSS])
def test_a_policy_refuses_impossible_trials_horizons_and_seeds(policy):
    """Zero trials, a negative horizon or a seed where a Generator belongs is refused by name
    at construction (a NaN trial count was a TypeError from numpy; an int seed failed at the
    first tie)."""
    from reefscout.errors import ConfigError
    from reefscout.olp import DynamicPricing, PricingEBRM

    g = np.random.default_rng(0)
    for args, name in (((0, 10, g), "n_trials"), ((float("nan"), 10, g), "n_trials"),
                       ((4, -1, g), "horizon"), ((4, 10, 3), "rng")):
        with pytest.raises(ConfigError, match=name):
            policy(BernoulliBandit(3), *args)
    with pytest.raises(ConfigError, match="rng"):
        PricingEBRM(DynamicPricing(), 4, 10, np.random.RandomState(0))
