"""Synthetic worlds match their configuration: field statistics, proportions, target rates."""

import numpy as np
import pytest

from reefscout.errors import ConfigError, InputError
from reefscout.world import (
    HabitatClass,
    WorldConfig,
    gaussian_random_field,
    generate_world,
    load_world,
    preset,
    save_world,
    world_from_labels,
)
from reefscout.world.fields import empirical_correlation, indicator_correlation, squared_exponential
from reefscout.world.habitat import layer_habitats


def _corr_sd(length_cells: float, area_cells: int, n_fields: int) -> float:
    """Bartlett bound on the standard error of a sample autocorrelation averaged over
    ``n_fields`` fields: var <= 2 sum_s C(s)^2 / A with sum_s C(s)^2 = pi l^2 for the
    squared-exponential covariance on a unit lattice."""
    return float(np.sqrt(2 * np.pi * length_cells**2 / area_cells / n_fields))


def _mean_bias(length_cells: float, area_cells: int) -> float:
    """Normalising by the sample mean biases correlations by about Var(mean) = 2 pi l^2 / A."""
    return 2 * np.pi * length_cells**2 / area_cells


def test_gaussian_field_covariance_matches_closed_form():
    n, ell, m = 384, 6.0, 16
    gens = np.random.default_rng(1).spawn(m)
    fields = [gaussian_random_field((n, n), 1.0, ell, g) for g in gens]
    lags = np.arange(19)
    emp = np.mean([empirical_correlation(f, 18) for f in fields], axis=0)
    tol = 4 * _corr_sd(ell, n * n, m) + _mean_bias(ell, n * n)
    np.testing.assert_allclose(emp, squared_exponential(lags, ell), atol=tol)
    # unit variance, zero mean (pooled)
    stack = np.stack(fields)
    assert abs(stack.mean()) < 4 * np.sqrt(2 * np.pi * ell**2 / (n * n) / m)
    assert abs(stack.var() - 1) < tol
    # the physical spacing only rescales: l = 3 m on 0.5 m cells is l = 6 cells
    f2 = gaussian_random_field((n, n), 0.5, 3.0, np.random.default_rng(1).spawn(m)[0])
    np.testing.assert_allclose(f2, fields[0])


def test_top_habitat_indicator_correlation_matches_orthant_formula():
    """The topmost class is {g > t}; its indicator correlation is (Phi2(t,t;rho)-p^2)/(p(1-p))."""
    n, ell, p, m = 384, 6.0, 0.2, 12
    classes = [HabitatClass("bg", 0.0, 10.0), HabitatClass("top", p, ell)]
    emp = []
    for g in np.random.default_rng(5).spawn(m):
        lab = layer_habitats(classes, (n, n), 1.0, g, field_spacing_m=1.0)
        assert lab.mean() == pytest.approx(p, abs=1 / (n * n))  # exact proportion
        emp.append(empirical_correlation((lab == 1).astype(float), 18))
    emp = np.mean(emp, axis=0)
    theory = indicator_correlation(squared_exponential(np.arange(19), ell), p)
    tol = 4 * _corr_sd(ell, n * n, m) + _mean_bias(ell, n * n)
    np.testing.assert_allclose(emp, theory, atol=tol)


@pytest.mark.parametrize("name", ["booby", "tektite"])
def test_presets_have_the_thesis_site_shapes_and_exact_proportions(name):
    cfg = preset(name)
    w = generate_world(cfg, 3)
    expect = {"booby": (60, 64), "tektite": (90, 120)}[name]
    assert w.grid.shape == expect and w.grid.cell_m == 0.5
    n = w.fine_labels.size
    frac = np.bincount(w.fine_labels.ravel(), minlength=w.n_classes) / n
    for k, c in enumerate(cfg.classes[1:], start=1):
        assert abs(frac[k] - c.proportion) <= 1 / n
    np.testing.assert_allclose(w.fractions.sum(-1), 1, atol=1e-6)
    np.testing.assert_allclose(w.fractions.reshape(-1, w.n_classes).mean(0), frac, atol=1e-6)
    assert np.all(w.elevation_m < 0) and abs(w.elevation_m.mean() + cfg.depth_m) < 1.5


def test_target_rates_per_class_match_concentrations():
    """Pure cells of class k hold a target with probability theta_k (Sec. 2.3.4)."""
    cfg = preset("tektite")
    hits = np.zeros(len(cfg.classes))
    count = np.zeros(len(cfg.classes))
    total, expected, var = 0, 0.0, 0.0
    for seed in range(4):
        w = generate_world(cfg, seed)
        pure = w.fractions.max(-1) == 1.0
        lab = w.cell_labels
        for k in range(w.n_classes):
            m = pure & (lab == k)
            hits[k] += w.targets[m].sum()
            count[k] += m.sum()
        q = w.target_prob.astype(np.float64)
        np.testing.assert_allclose(q, np.einsum("rck,k->rc", w.fractions,
                                                [c.target_concentration for c in cfg.classes]),
                                   rtol=1e-5)
        total += w.targets.sum()
        expected += q.sum()
        var += (q * (1 - q)).sum()
        assert len(w.fan_xy) == w.targets.sum()
        rc = w.grid.world_to_cell(w.fan_xy)
        assert np.all(w.targets[rc[:, 0], rc[:, 1]])  # each fan lies in its target cell
    for k, c in enumerate(cfg.classes):
        if count[k] < 50:
            continue
        th = c.target_concentration
        assert abs(hits[k] / count[k] - th) <= 4 * np.sqrt(th * (1 - th) / count[k]) + 1e-12
    assert abs(total - expected) <= 4 * np.sqrt(var)


def test_varying_concentrations_preserve_the_mean():
    s, ell, theta = 0.5, 5.0, (0.1, 0.3)
    cfg = WorldConfig("var", 200.0, 200.0,
                      (HabitatClass("a", 0, 10, 0, theta[0]), HabitatClass("b", 0.5, 4, 0,
                                                                           theta[1])),
                      fine_m=0.5, concentration_variation=s, concentration_length_m=ell)
    w = generate_world(cfg, 2)
    mult = w.concentration / np.asarray(theta, np.float32)
    unclipped = w.concentration[..., 1] < 1  # theta_k exp(.) is capped at probability 1
    assert unclipped.mean() > 0.99
    np.testing.assert_allclose(mult[..., 0][unclipped], mult[..., 1][unclipped], rtol=1e-5)
    ell_cells = ell / cfg.cell_m
    a = w.grid.n_cells
    sd = np.sqrt((np.exp(s * s) - 1) * 2 * np.pi * ell_cells**2 / a)
    assert abs(mult[..., 0].mean() - 1) < 4 * sd
    assert abs(np.log(mult[..., 0]).std() - s) < 4 * s * _corr_sd(ell_cells, a, 1)
    flat = generate_world(cfg.replace(concentration_variation=0.0), 2)
    assert np.all(flat.concentration == np.asarray(theta, np.float32))


def test_world_from_label_raster(rng):
    labels = rng.integers(0, 3, (40, 60))
    classes = [HabitatClass(n, 0, 1, 0, c) for n, c in [("sand", 0.0), ("reef", 0.5),
                                                        ("rock", 0.2)]]
    w = world_from_labels(labels, 0.25, classes, 4)
    assert (w.config.width_m, w.config.height_m) == (15.0, 10.0)
    assert w.grid.shape == (20, 30)
    fg = w.fine_grid
    xy = fg.centres_xy()
    src = np.floor(xy / 0.25).astype(int)
    np.testing.assert_array_equal(w.fine_labels, labels[src[..., 1], src[..., 0]])
    with pytest.raises(ConfigError, match="one class per value"):
        world_from_labels(labels + 5, 0.25, classes, 4)
    with pytest.raises(InputError):
        world_from_labels(labels.astype(float), 0.25, classes, 4)


def test_world_save_load_round_trip(tmp_path, small_world):
    save_world(small_world, tmp_path / "w")
    back = load_world(tmp_path / "w")
    assert back.config == small_world.config and back.seed == small_world.seed
    for k in ("fine_labels", "elevation_m", "fractions", "targets", "fan_xy", "tint"):
        np.testing.assert_array_equal(getattr(back, k), getattr(small_world, k))


def test_same_seed_same_world_and_independent_parts():
    a = generate_world("small", 7)
    b = generate_world("small", 7)
    np.testing.assert_array_equal(a.fine_labels, b.fine_labels)
    np.testing.assert_array_equal(a.targets, b.targets)
    c = generate_world(preset("small").replace(concentration_variation=0.3), 7)
    np.testing.assert_array_equal(a.fine_labels, c.fine_labels)  # layout untouched


def test_bad_world_configs():
    base = preset("small")
    with pytest.raises(ConfigError, match="sum to"):
        base.replace(classes=(HabitatClass("a", 0, 1), HabitatClass("b", 0.7, 1),
                              HabitatClass("c", 0.6, 1)))
    with pytest.raises(ConfigError, match="whole multiple"):
        base.replace(fine_m=0.3)
    with pytest.raises(ConfigError, match="unique"):
        base.replace(classes=(HabitatClass("a", 0, 1), HabitatClass("a", 0.1, 1)))
    with pytest.raises(ConfigError):
        HabitatClass("a", 1.5, 1)
    with pytest.raises(ConfigError):
        HabitatClass("a", 0.5, -1)
    with pytest.raises(ConfigError, match="preset"):
        preset("atlantis")
    with pytest.raises(ConfigError):
        base.replace(width_m=0.1)


@pytest.mark.parametrize("n", [1, 2, 37, 100])
def test_survey_trajectory_is_an_evenly_spaced_lawnmower(small_world, n):
    from reefscout.world import lawnmower_xy, survey_trajectory

    t = survey_trajectory(small_world, n, altitude_m=2.0, speed_mps=0.5, margin_m=1.0)
    assert len(t) == n
    xy = t.xyz_m[:, :2]
    np.testing.assert_allclose(xy[0], [1.0, 1.0])  # start at the corner inside the margin
    # altitude above the local sea floor, time = arc length / speed
    np.testing.assert_allclose(t.xyz_m[:, 2] - small_world.seafloor_z(xy), 2.0, atol=1e-9)
    dense, _ = lawnmower_xy(small_world.grid.extent_xy, 2.0, 0.001, margin_m=1.0)
    total = np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()
    if n > 1:
        np.testing.assert_allclose(t.t_s[-1] * 0.5, total, atol=0.002)
        np.testing.assert_allclose(np.diff(t.t_s), t.t_s[-1] / (n - 1))
    # every point lies on a leg (y on the 2 m grid) or on a link between legs (x at an end)
    on_leg = np.isclose((xy[:, 1] - 1.0) % 2.0, 0) | np.isclose((xy[:, 1] - 1.0) % 2.0, 2.0)
    at_end = np.isclose(xy[:, 0], 1.0) | np.isclose(xy[:, 0], small_world.grid.width_m - 1)
    assert np.all(on_leg | at_end)
