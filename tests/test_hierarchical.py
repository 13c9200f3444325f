"""The hierarchical beta-concentration model against numerical Bayes on its grid."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from reefscout.explore.hierarchical import HierarchicalBeta
from reefscout.explore.reward import BetaConcentration

_x, _w = np.polynomial.legendre.leggauss(400)
_NODES = ((_x + 1) / 2, _w / 2)  # on [0, 1]; computed once (an eigenproblem of size 400)


def _brute(model, k):
    """Posterior mean and variance of class ``k`` by quadrature (Gauss-Legendre on [0, 1],
    400 nodes: the grid's Betas have alpha, beta >= 1, so the integrands are smooth): grid
    weights from each class's marginal likelihood integral, then the mixture's moments."""
    r, wq = _NODES
    pdf = stats.beta(model._a[:, None], model._b[:, None]).pdf(r[None])  # (G, nodes)
    like = [(pdf * r ** model.s[j] * (1 - r) ** model.f[j]) @ wq for j in range(model.k)]
    w = np.prod(like, axis=0)
    w /= w.sum()
    own = pdf * r ** model.s[k] * (1 - r) ** model.f[k]
    z, m1, m2 = own @ wq, (own * r) @ wq, (own * r**2) @ wq
    mean = (w * m1 / z).sum()
    return mean, (w * m2 / z).sum() - mean**2


@given(st.lists(st.tuples(st.integers(0, 2), st.sampled_from([0.0, 1.0])), max_size=6))
@settings(max_examples=40, deadline=None)
def test_posterior_moments_match_numerical_bayes(labels):
    m = HierarchicalBeta(3, m_range=(0.2, 0.8), nu_range=(5.0, 20.0), n_m=5, n_nu=3)
    for k, y in labels:
        m.update(np.eye(3)[k], y)
    for k in range(3):
        mean, var = _brute(m, k)
        assert m.mean[k] == pytest.approx(mean, rel=1e-6, abs=1e-9)
        a, b = m.alpha[k], m.beta[k]  # the moment-matched Beta has the mixture's moments
        assert a * b / ((a + b) ** 2 * (a + b + 1)) == pytest.approx(var, rel=1e-5, abs=1e-9)


def test_no_about_some_classes_lowers_the_belief_about_the_others():
    """What the thesis' fixed prior cannot do: answers about reef and sand teach the model
    that targets are rare, so the class never asked about drops too (monotonically), while
    under Beta(1, 1) it stays at 1/2."""
    hier, flat = HierarchicalBeta(4), BetaConcentration(4)
    before = [hier.mean[3]]
    for k in (0, 1, 2, 0, 1, 2):
        hier.update(np.eye(4)[k], 0.0)
        flat.update(np.eye(4)[k], 0.0)
        before.append(hier.mean[3])
    assert np.all(np.diff(before) < 0) and before[-1] < 0.15
    assert flat.mean[3] == 0.5
    # and the class asked about stays below the unasked one (it has direct evidence)
    assert hier.mean[0] < hier.mean[3]


def test_a_yes_raises_its_class_above_the_others():
    m = HierarchicalBeta(3)
    for _ in range(3):
        m.update(np.eye(3)[0], 0.0)
    m.update(np.eye(3)[2], 1.0)
    assert m.mean[2] > m.mean[1] > m.mean[0]


@given(st.lists(st.tuples(st.lists(st.floats(0, 1), min_size=4, max_size=4),
                          st.floats(0, 1)), min_size=1, max_size=8))
@settings(max_examples=40, deadline=None)
def test_a_posterior_reused_across_updates_is_the_fresh_one_to_the_bit(labels):
    """The posterior is recomputed only in the classes whose counts changed (EVoI asks for
    one per candidate and answer); read along the way, through copies and hypothetical
    updates, it is bit for bit the posterior of a model given the same counts at once."""
    m = HierarchicalBeta(4)
    for z, y in labels:
        z = np.asarray(z) + 1e-3
        z /= z.sum()
        for hypo in (m.updated(z, 0.0), m.updated(z, 1.0)):  # what EBRM reads
            fresh = HierarchicalBeta(4, s=hypo.s, f=hypo.f)
            assert hypo.alpha.tobytes() == fresh.alpha.tobytes()
            assert hypo.beta.tobytes() == fresh.beta.tobytes()
        m.update(z, y)
        fresh = HierarchicalBeta(4, s=m.s, f=m.f)
        assert m.alpha.tobytes() == fresh.alpha.tobytes()
        assert m.prior_mean() == fresh.prior_mean()


def test_a_hypothetical_update_is_a_new_model_each_time():
    """updated() is memoised by (counts, z, y), but hands out a model of its own: updating
    what it returned changes neither the model nor the next hypothetical."""
    m = HierarchicalBeta(3)
    z = np.array([0.2, 0.8, 0.0])
    a = m.updated(z, 1.0)
    a.update(np.eye(3)[2], 0.0)
    b = m.updated(z, 1.0)
    assert b is not a and np.array_equal(b.s, [0.2, 0.8, 0.0]) and not b.f.any()
    assert not m.s.any() and not m.f.any()
    m.update(np.eye(3)[0], 0.0)  # new counts: a new hypothetical
    c = m.updated(z, 1.0)
    assert np.array_equal(c.f, [1.0, 0.0, 0.0])
    assert c.alpha.tobytes() == HierarchicalBeta(3, s=c.s, f=c.f).alpha.tobytes()


# -- the image answer rule (answer_rule = (n_cells, n_min)) --------------------------------


def _by_quadrature(a, b, n, n_min, yes: bool):
    """P(answer) and the posterior mean and variance of q ~ Beta(a, b) given that
    Binomial(n, q) >= n_min (yes) or < n_min (no), by numerical integration."""
    from scipy import integrate

    def lik(q):
        tail = stats.binom.sf(n_min - 1, n, q)
        return tail if yes else 1 - tail

    mom = [integrate.quad(lambda q, j=j: q**j * stats.beta.pdf(q, a, b) * lik(q), 0, 1,
                          epsabs=1e-13, epsrel=1e-11, limit=200)[0] for j in range(3)]
    mean = mom[1] / mom[0]
    return mom[0], mean, mom[2] / mom[0] - mean**2


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@settings(max_examples=25, deadline=None)
@given(st.floats(0.3, 8), st.floats(0.3, 30), st.integers(1, 30), st.data())
def test_an_image_answer_updates_one_class_as_the_exact_posterior_does(a, b, n, data):
    """One class, one-hot z: P(yes) is the beta-binomial tail, and the answer's counts give
    the Beta with the exact posterior's mean and variance (quadrature)."""
    n_min = data.draw(st.integers(1, n))
    m = BetaConcentration(1, a, b, answer_rule=(n, n_min))
    z = np.ones(1)
    p_yes, mean1, var1 = _by_quadrature(a, b, n, n_min, True)
    assert m.answer_prob(z) == pytest.approx(p_yes, rel=1e-7, abs=1e-12)
    for y, (p, mean, var) in ((1.0, (p_yes, mean1, var1)),
                              (0.0, _by_quadrature(a, b, n, n_min, False))):
        if p < 1e-9:  # an answer the prior all but rules out: its posterior is not needed
            continue
        post = m.updated(z, y)
        ab = post.alpha[0] + post.beta[0]
        got_mean = post.alpha[0] / ab
        got_var = post.alpha[0] * post.beta[0] / (ab**2 * (ab + 1))
        # the answer moves the mean its way (also where a count had to be clipped at 0)
        assert (got_mean - a / (a + b)) * (1 if y else -1) >= -1e-12
        if post.alpha[0] > a and post.beta[0] > b:  # ~6 % of draws clip a negative count
            assert got_mean == pytest.approx(mean, rel=1e-6, abs=1e-10)
            assert got_var == pytest.approx(var, rel=1e-5, abs=1e-12)


def test_the_one_cell_rule_is_the_thesis_update_and_none_is_untouched(rng):
    """``answer_rule=(1, 1)``: "yes" when the one cell holds a target, Eqs. (6.4.21)-(6.4.22)
    exactly (up to rounding); None leaves both models' updates and EBRM's p(y) as they were."""
    k = 5
    for _ in range(20):
        z = np.eye(k)[rng.integers(k)]  # one-hot: where Eq. (6.4.21) is exact
        y = float(rng.integers(2))
        thesis = BetaConcentration(k, 1.0, 2.0).update(z, y)
        one = BetaConcentration(k, 1.0, 2.0, answer_rule=(1, 1)).update(z, y)
        np.testing.assert_allclose(one.alpha, thesis.alpha, rtol=1e-9)
        np.testing.assert_allclose(one.beta, thesis.beta, rtol=1e-9)
    h = HierarchicalBeta(k)
    assert h.answer_prob(z) == float(h.predict(z))
    assert h.copy().answer_rule is None and HierarchicalBeta(k, answer_rule=(25, 7)).prior() \
        .answer_rule == (25, 7)


def test_under_the_image_rule_a_no_about_a_class_believed_rare_says_little():
    """A class believed rare (Beta(2, 60): mean 0.03) seldom fills 7 of 25 cells, so a "no"
    is expected and moves its belief far less than Eq. (6.4.22)'s one failure; a "yes" is
    a surprise that moves it far more than one success."""
    z = np.array([0.0, 1.0, 0.0])
    bern = BetaConcentration(3, 2.0, 60.0)
    img = BetaConcentration(3, 2.0, 60.0, answer_rule=(25, 7))
    assert img.answer_prob(z) < 1e-3 < bern.answer_prob(z)
    drop_bern = bern.mean[1] - bern.updated(z, 0.0).mean[1]
    drop_img = img.mean[1] - img.updated(z, 0.0).mean[1]
    assert 0 <= drop_img < drop_bern / 10  # 12x less here
    assert img.updated(z, 1.0).mean[1] - img.mean[1] > \
        4 * (bern.updated(z, 1.0).mean[1] - bern.mean[1])  # 4.9x here
    np.testing.assert_array_equal(img.updated(z, 0.0).alpha[[0, 2]], [2.0, 2.0])  # by z


def test_image_answer_rule_comes_from_the_footprint_and_the_fan_size():
    """The rule in cells is the one the simulated supervisor answers by: the smallest count
    of fan cells whose discs cover the fraction of the footprint (brute force over counts),
    and a mission with ``answer_likelihood="image"`` gives its model that rule."""
    from reefscout.explore.config import MissionConfig
    from reefscout.explore.simulate import make_mission
    from reefscout.explore.truth import footprint_cells, image_answer_rule
    from reefscout.world.reef import generate_world

    world = generate_world("small", 3)
    cfg = MissionConfig(answer_likelihood="image")
    n, n_min = image_answer_rule(world, cfg)
    rows, cols = footprint_cells(cfg.image_targets, world.grid.cell_m)
    assert n == rows * cols
    cover = [c / n * np.pi * world.config.fan_radius_m**2 / world.grid.cell_m**2
             for c in range(n + 1)]
    assert n_min == next(c for c in range(n + 1) if cover[c] >= cfg.image_target_fraction)
    m = make_mission(world, cfg, np.random.default_rng(0))
    assert m.model.answer_rule == (n, n_min) and m.model.prior().answer_rule == (n, n_min)
    with pytest.raises(Exception, match="image_targets"):
        MissionConfig(answer_likelihood="image", image_targets=None)
    with pytest.raises(Exception, match="Beta reward model"):
        make_mission(world, MissionConfig(answer_likelihood="image", reward="logistic"),
                     np.random.default_rng(0))
