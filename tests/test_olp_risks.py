"""EBRM risk quantities against closed forms, quadrature, brute force and Monte Carlo."""

import itertools

import numpy as np
import pytest
from scipy import integrate, special, stats

from reefscout.olp import BernoulliBandit, GaussianBandit
from reefscout.olp.bandit_risks import BanditBelief, gaussian_kg
from reefscout.olp.binary import apple_tasting, coin_game, expected_max_linear
from reefscout.olp.expected_max import beta_expected_max, normal_expected_max
from reefscout.olp.feasibility import Knapsack, Temporal, count_value
from reefscout.olp.ids_kernel import normal_optimal_arm_moments, optimal_arm_moments


def _quad_max_beta(a, b):
    f = lambda x: 1 - np.prod(special.betainc(a, b, x))  # noqa: E731
    return integrate.quad(f, 0, 1, limit=500, points=list(a / (a + b)), epsabs=1e-13)[0]


def _random_beta_arms(rng, k=6):
    n = rng.integers(0, 600, k)
    s = rng.binomial(n, rng.random(k))
    return 1.0 + s, 1.0 + n - s


@pytest.mark.parametrize("seed", range(4))
def test_beta_expected_max_and_contraction_match_quadrature(seed):
    rng = np.random.default_rng(seed)
    a, b = _random_beta_arms(rng)
    m = a / (a + b)
    a1, b1 = a + m, b + 1 - m  # the moment-matched asymptotic posterior
    e0, e1 = beta_expected_max(a, b, a1, b1)
    assert abs(e0 - _quad_max_beta(a, b)) < 1e-7
    for k in range(len(a)):
        ak, bk = a.copy(), b.copy()
        ak[k], bk[k] = a1[k], b1[k]
        ref = _quad_max_beta(a, b) - _quad_max_beta(ak, bk)
        assert abs((e0 - e1[k]) - ref) < 1e-8 + 1e-3 * abs(ref)
        assert e0 - e1[k] >= 0  # a mean-preserving contraction lowers E[max]


def test_normal_expected_max_matches_closed_form_for_two_arms():
    """E[max(X1, X2)] = m1 Phi(d/s) + m2 Phi(-d/s) + s phi(d/s), s^2 = s1^2 + s2^2."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        m, sd = rng.normal(size=2), rng.uniform(0.05, 2, 2)
        s = np.hypot(*sd)
        d = m[0] - m[1]
        ref = (m[0] * stats.norm.cdf(d / s) + m[1] * stats.norm.cdf(-d / s)
               + s * stats.norm.pdf(d / s))
        e0, e1 = normal_expected_max(m, sd, sd / 2)
        assert abs(e0 - ref) < 1e-7
        s1 = np.hypot(sd[0] / 2, sd[1])
        ref1 = (m[0] * stats.norm.cdf(d / s1) + m[1] * stats.norm.cdf(-d / s1)
                + s1 * stats.norm.pdf(d / s1))
        assert abs(e1[0] - ref1) < 1e-7


def test_optimal_arm_moments_match_monte_carlo():
    rng = np.random.default_rng(3)
    a, b = _random_beta_arms(rng, 5)
    a[:2] = [40, 45]  # two arms close enough that both can be best
    b[:2] = [60, 58]
    p, M = optimal_arm_moments(a[None], b[None])
    draws = rng.beta(a, b, (400_000, 5))
    best = draws.argmax(1)
    for j in range(5):
        pj = (best == j).mean()
        assert abs(p[0, j] - pj) < 4 * np.sqrt(pj * (1 - pj) / len(best)) + 1e-6
        sel = draws[best == j]
        if len(sel) > 1000:
            se = sel.std(0) / np.sqrt(len(sel))
            assert np.all(np.abs(M[0, :, j] - sel.mean(0)) < 4 * se + 1e-6)
    m, sd = rng.normal(size=4), rng.uniform(0.2, 1, 4)
    p, M = normal_optimal_arm_moments(m[None], sd[None])
    draws = m + sd * rng.standard_normal((400_000, 4))
    best = draws.argmax(1)
    freq = np.bincount(best, minlength=4) / len(best)
    assert np.all(np.abs(p[0] - freq) < 4 * np.sqrt(freq * (1 - freq) / len(best)) + 1e-6)


def test_gaussian_kg_matches_monte_carlo():
    rng = np.random.default_rng(9)
    mean, sd = np.array([0.1, 0.3, -0.2]), np.array([0.5, 0.2, 0.8])
    kg = gaussian_kg(mean, sd, 1.0)
    for k in range(3):
        y = mean[k] + np.sqrt(sd[k] ** 2 + 1) * rng.standard_normal(400_000)
        post = (mean[k] + sd[k] ** 2 * y) / (1 + sd[k] ** 2)  # unit noise, prior N(mean, sd^2)
        gain = np.maximum(post, np.delete(mean, k).max()) - mean.max()
        assert abs(gain.mean() - kg[k]) < 4 * gain.std() / np.sqrt(len(gain))


def test_example_1_and_2_closed_forms():
    g = coin_game()
    for n in (1, 10, 37):
        assert g.aleatoric_bayes_risk(1, 1, n) == pytest.approx(n / 4, rel=1e-12)
    for al, be in [(1, 1), (2, 5), (7.5, 3.2), (30, 31)]:
        pdf = stats.beta(al, be).pdf
        e_max = integrate.quad(lambda t, pdf=pdf: max(t, 1 - t) * pdf(t), 0, 1, points=[0.5])[0]
        closed = 10 * e_max - 10 * max(al, be) / (al + be)  # Example 2
        assert g.epistemic_risk(al, be, 10) == pytest.approx(closed, abs=1e-9)


def test_expected_max_linear_matches_quadrature():
    rng = np.random.default_rng(1)
    for _ in range(5):
        c, d = rng.normal(size=4), rng.normal(size=4)
        al, be = rng.uniform(0.5, 9, 2)
        pdf = stats.beta(al, be).pdf
        ref = integrate.quad(lambda t, c=c, d=d, pdf=pdf: np.max(c + d * t) * pdf(t), 0, 1,
                             limit=200)[0]
        assert expected_max_linear(c, d, al, be) == pytest.approx(ref, abs=1e-7)


def test_risk_decomposition_by_monte_carlo():
    """Eq. (5.3.8): total = aleatoric + epistemic + process, each estimated by simulation of
    the coin game (n = 10 rounds, Beta(2, 3) belief) and checked against its closed form."""
    g, n, al, be = coin_game(), 10, 2.0, 3.0
    rng = np.random.default_rng(4)
    trials = 100_000
    theta = rng.beta(al, be, trials)
    heads = rng.random((trials, n)) < theta[:, None]
    v_x = np.full(trials, float(n))  # X-optimal: always the winning side
    v_theta = np.where(theta > 0.5, heads.sum(1), n - heads.sum(1)).astype(float)
    v_odol = (n - heads.sum(1)).astype(float)  # E[theta] = 0.4 < 0.5: always action 2
    # the policy: action 1 for the first 3 rounds, then action 2
    v_pi = heads[:, :3].sum(1) + (n - 3 - heads[:, 3:].sum(1))
    parts = {"aleatoric": v_x - v_theta, "epistemic": v_theta - v_odol, "process": v_odol - v_pi}
    closed = {"aleatoric": g.aleatoric_bayes_risk(al, be, n),
              "epistemic": g.epistemic_risk(al, be, n),
              "process": 3 * (g.rewards(0.4)[1] - g.rewards(0.4)[0])}
    for k, v in parts.items():
        assert abs(v.mean() - closed[k]) < 4 * v.std() / np.sqrt(trials), k
    total = v_x - v_pi
    assert abs(total.mean() - sum(closed.values())) < 4 * total.std() / np.sqrt(trials)


def test_apple_tasting_greedy_ebrm_never_tastes_but_asympgreedy_learns():
    """Example 3: from Beta(1, 3) Greedy-EBRM's EVoI is zero for both actions so it never
    tastes (regret exactly T (2 theta - 1), linear); AsympGreedy-EBRM tastes, learns that the
    apples are good and stops losing."""
    p = apple_tasting()
    assert np.all(p.expected_voi(1, 3, 100) == 0)
    assert p.asymptotic_voi(1, 3, 100)[0] > 0 and p.asymptotic_voi(1, 3, 100)[1] == 0
    T = 300
    for theta in (0.7, 0.9):
        th = np.full(30, theta)
        greedy = p.simulate(th, T, 1, 3, np.random.default_rng(1), asymptotic=False)
        asym = p.simulate(th, T, 1, 3, np.random.default_rng(1), asymptotic=True)
        assert (greedy["actions"] == 0).sum() == 0
        assert np.allclose(greedy["regret"], T * (2 * theta - 1))
        d = greedy["regret"] - asym["regret"]
        assert d.mean() > 4 * d.std(ddof=1) / np.sqrt(len(d))
        assert d.mean() > 0.5 * T * (2 * theta - 1)


def _brute_force(rewards, gamma, feasible_seq, max_len):
    best = 0.0
    k = len(rewards)
    for h in range(max_len + 1):
        for seq in itertools.product(range(k), repeat=h):
            if feasible_seq(seq):
                best = max(best, sum(gamma**i * rewards[a] for i, a in enumerate(seq)))
    return best


@pytest.mark.parametrize("gamma", [1.0, 0.8])
def test_temporal_odol_counts_are_optimal_by_brute_force(gamma):
    rng = np.random.default_rng(2)
    for _ in range(4):
        r = rng.uniform(0, 1, 3)
        crit = Temporal(horizon=5)
        n = crit.odol_counts(r, xi=1)
        brute = _brute_force(r, gamma, lambda s: len(s) == 4, 4)
        assert count_value(n, r, gamma) == pytest.approx(brute)


def test_knapsack_odol_counts_are_optimal_and_feasible():
    rng = np.random.default_rng(6)
    for _ in range(6):
        r = rng.uniform(-0.2, 1, 3)
        w = tuple(int(v) for v in rng.integers(1, 4, 3))
        crit = Knapsack(budget=8, weights=w, bounds=(2, None, 3))
        xi = np.array([1, 0, 0])
        n = crit.odol_counts(r, xi)
        total = xi + n
        assert np.dot(w, total) <= 8 and total[0] <= 2 and total[2] <= 3  # feasibility
        cap = 8 - w[0]

        def ok(seq, xi=xi, w=w):
            c = np.bincount(np.array(seq, int), minlength=3) + xi
            return np.dot(w, c) <= 8 and c[0] <= 2 and c[2] <= 3

        assert count_value(n, r) == pytest.approx(_brute_force(r, 1.0, ok, cap))
    with pytest.raises(Exception, match="infeasible"):
        Knapsack(budget=2, weights=(2, 1)).step(np.array([1, 0]), 0)


def test_bandit_belief_risks_are_consistent():
    """EVoI <= epistemic-risk reduction bound (Lemma 3, per turn) and everything >= 0."""
    rng = np.random.default_rng(0)
    p = BernoulliBandit(5)
    n = rng.integers(0, 50, (30, 5)).astype(float)
    s = rng.binomial(n.astype(int), 0.4).astype(float)
    b = BanditBelief(p, n, s)
    assert np.all(b.immediate_risk() >= 0) and np.all(b.epistemic() >= 0)
    assert np.all(b.asymptotic_voi() >= 0) and np.all(b.aleatoric() >= 0)
    # Lemma 3: EVoI <= EpistemicRisk(b) - E[EpistemicRisk(b')] where the posterior's E[max] is
    # the same in expectation; per turn this is E[max mu] - max mu_hat
    assert np.all(b.expected_voi() <= b.epistemic()[:, None] + 1e-9)
    g = BanditBelief(GaussianBandit(4), np.zeros((3, 4)), np.zeros((3, 4)))
    assert np.allclose(g.epistemic(), stats.norm.expect(lambda x: x, loc=0) + 1.0293759, atol=1e-6)


def test_lemma_4_estimator_is_unbiased_and_nonnegative():
    rng = np.random.default_rng(12)
    for prob in (BernoulliBandit(4), GaussianBandit(4)):
        n = np.array([[3.0, 10.0, 1.0, 6.0]])
        s = np.array([[2.0, 6.0, 0.0, 3.0]]) if isinstance(prob, BernoulliBandit) else \
            np.array([[0.5, 3.0, -0.2, 1.0]])
        b = BanditBelief(prob, n, s)
        draws = np.stack([b.expected_voi_sampled(1, rng) for _ in range(40_000)])
        assert np.all(draws >= -1e-12)
        se = draws.std(0) / np.sqrt(len(draws))
        assert np.all(np.abs(draws.mean(0) - b.expected_voi()) < 4 * se + 1e-12)


def test_simplex_projection_is_the_nearest_point():
    from scipy.optimize import minimize

    from reefscout.olp.pricing import project_simplex

    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=4) * 2
        p = project_simplex(v)
        assert p.min() >= 0 and abs(p.sum() - 1) < 1e-12
        res = minimize(lambda q, v=v: ((q - v) ** 2).sum(), np.full(4, 0.25),
                       constraints=[{"type": "eq", "fun": lambda q: q.sum() - 1}],
                       bounds=[(0, 1)] * 4, method="SLSQP", options={"ftol": 1e-12})
        assert np.allclose(p, res.x, atol=1e-5)


def test_bpm_update_is_the_exact_gaussian_posterior():
    """The Kalman step equals conditioning the joint Gaussian of (theta, signal) directly."""
    from reefscout.olp.pricing import BPMTS, DynamicPricing

    prob = DynamicPricing(k=3)
    pol = BPMTS(prob, 1, 10, np.random.default_rng(0))
    m0, c0 = pol.m[0].copy(), pol.cov[0].copy()
    pol.update(np.array([1]), np.array([1.0]))
    S = np.array([prob.sale[1], 1 - prob.sale[1]])
    R = prob.noise_sd**2 * np.eye(2)
    K = c0 @ S.T @ np.linalg.inv(S @ c0 @ S.T + R)
    assert np.allclose(pol.m[0], m0 + K @ (np.array([1.0, 0.0]) - S @ m0))
    assert np.allclose(pol.cov[0], c0 - K @ S @ c0)


def test_pricing_loss_matrix_is_eq_5_5_1():
    from reefscout.olp.pricing import DynamicPricing

    L = DynamicPricing(k=3, c=2.0).loss
    assert np.array_equal(L, [[0, 1, 2], [2, 0, 1], [2, 2, 0]])


def test_pricing_expected_max_is_the_monte_carlo_maximum_and_clarks_closed_form():
    """``PricingEBRM._expected_max`` equals the plain estimate (draw ``theta = m + C z``, take
    the best reward, average) on the same draws, for one covariance per trial and one per
    (trial, arm); with two prices it converges to Clark's (1961) E[max] of two normals."""
    from scipy.stats import norm

    from reefscout.olp.pricing import DynamicPricing, PricingEBRM

    rng = np.random.default_rng(4)
    prob = DynamicPricing(k=4, prior_scale=0.3)
    pol = PricingEBRM(prob, 3, 50, rng)
    pol.m = rng.dirichlet(np.ones(4), 3)
    A = rng.normal(size=(3, 4, 4, 4)) * 0.3
    covs = A @ np.swapaxes(A, -1, -2) + 0.01 * np.eye(4)
    z = rng.standard_normal((64, 4))
    L = prob.loss
    for cov, m in ((covs[:, 0], pol.m), (covs, pol.m[:, None])):
        C = np.linalg.cholesky(cov + 1e-12 * np.eye(4))
        theta = m[..., None, :] + np.einsum("...ij,sj->...si", C, z)
        plain = (-(theta @ L.T)).max(-1).mean(-1)
        np.testing.assert_allclose(pol._expected_max(cov, z), plain, rtol=1e-12, atol=1e-12)
    two = DynamicPricing(k=2)
    pol2 = PricingEBRM(two, 1, 10, rng)
    pol2.m = np.array([[0.6, 0.4]])
    cov = np.array([[[0.05, 0.01], [0.01, 0.08]]])
    zz = rng.standard_normal((400_000, 2))
    est = pol2._expected_max(cov, zz)[0]
    mu = -(two.loss @ pol2.m[0])
    V = two.loss @ cov[0] @ two.loss.T
    th = np.sqrt(V[0, 0] + V[1, 1] - 2 * V[0, 1])
    al = (mu[0] - mu[1]) / th
    clark = mu[0] * norm.cdf(al) + mu[1] * norm.cdf(-al) + th * norm.pdf(al)
    draws_sd = np.sqrt(max(V[0, 0], V[1, 1]))  # Gaussian Poincare: Var max(X1, X2) <= max Var
    assert abs(est - clark) < 4 * draws_sd / np.sqrt(len(zz))
