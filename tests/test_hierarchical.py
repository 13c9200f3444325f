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
