"""The per-frame guards of a DeepSeeColor correction (issue #26 item 5): a frame's own dark
pixels bound the subtracted backscatter (``dark_quantile``), its own highlights the exposure
(``bright_quantile``).  Checked against closed forms (order statistics of known ratios) and,
as properties, against the clipping budget they promise."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reefscout.color import DeepSeeColor
from reefscout.errors import CorruptFileError

GAMMA, BETA = np.array([0.20, 0.30, 0.40]), np.array([0.6, 0.5, 0.4])


def _model() -> DeepSeeColor:
    """A model with a known veiling light ``GAMMA (1 - exp(-BETA z))`` (what the default
    ``residual="envelope"`` subtracts) and unit gain at every range (zero attenuation is
    out of reach of the softplus; 1e-6 /m is a gain of 1 + 1e-5 at 10 m)."""
    dsc = DeepSeeColor()
    dsc.bs.set_values(gamma_inf=GAMMA, beta=BETA, eta=(1e-3,) * 3, alpha=(1.0,) * 3)
    dsc.ac.set_values(w=(1e-6,) * 3, v=(0.0,) * 3, y=(0.0,) * 3, x=(1.0,) * 3)
    return dsc


def _veiling(z: np.ndarray) -> np.ndarray:
    return GAMMA * -np.expm1(-BETA * z[..., None])


def _frame_of_ratios(rng: np.random.Generator, rho: np.ndarray, shape=(30, 40)):
    """A frame whose pixel ``i`` is ``rho_i`` times the model's backscatter at its range in
    every channel: ``min_c I_c / B_c = rho_i`` exactly."""
    z = rng.uniform(1.0, 8.0, shape).astype(np.float32)
    img = (rho.reshape(shape)[..., None] * _veiling(z.astype(np.float64))).astype(np.float32)
    return img, z


@pytest.mark.parametrize("intermediates", [False, True])  # the tabulated and the torch path
def test_dark_scale_is_the_order_statistic_below_the_budget(rng, intermediates):
    """Pixels at ``rho`` times the backscatter in every channel: each channel's scale is the
    ``k``-th smallest ``rho`` (``k = floor((1 - q) n / 3)``, a third of the budget each) just
    under, so exactly ``k`` pixels correct to 0 or below, the rest above; a frame whose
    every pixel is above the backscatter keeps scale 1."""
    n = 30 * 40
    rho = rng.permutation(np.linspace(0.3, 2.5, n))
    img, z = _frame_of_ratios(rng, rho)
    dsc = _model()
    dsc.dark_quantile = 0.95
    res = dsc.correct(img, z, intermediates=intermediates)
    k = int(0.05 / 3 * n)
    want = np.sort(rho)[k]
    assert res.backscatter_scale == pytest.approx((want,) * 3, rel=1e-4)
    # (float32 pixels: the ratios are exact to ~1e-7, the scale 1e-6 under the k-th)
    assert (res.J <= 0).any(-1).sum() == k
    assert res.exposure_scale == 1.0
    bright = rng.permutation(np.linspace(1.2, 2.5, n))  # no pixel below its backscatter
    res = dsc.correct(*_frame_of_ratios(rng, bright), intermediates=intermediates)
    assert res.backscatter_scale == (1.0, 1.0, 1.0)
    dsc.dark_quantile = None
    assert dsc.correct(img, z, intermediates=intermediates).backscatter_scale == (1.0,) * 3


def test_each_channel_is_bounded_by_its_own_dark_pixels(rng):
    """Only the red channel of the frame is darker than the backscatter: red's scale comes
    down to its order statistic, green and blue keep theirs whole."""
    n = 30 * 40
    rho = rng.permutation(np.linspace(0.3, 2.5, n))
    img, z = _frame_of_ratios(rng, rho)
    img[..., 1:] = (1.5 * _veiling(z.astype(np.float64))[..., 1:]).astype(np.float32)
    dsc = _model()
    dsc.dark_quantile = 0.97
    s = dsc.correct(img, z).backscatter_scale
    assert s[0] == pytest.approx(np.sort(rho)[int(0.01 * n)], rel=1e-4)
    assert s[1:] == (1.0, 1.0)


def test_black_pixels_are_no_evidence_and_invalid_ones_none_either(rng):
    """A pixel at the sensor's black level (a dead or vignetted pixel) says nothing of the
    backscatter; nor does a pixel whose range is invalid (filled, ``fill_invalid=True``)."""
    n = 30 * 40
    rho = rng.permutation(np.linspace(1.2, 2.5, n))
    img, z = _frame_of_ratios(rng, rho)
    img[:10] = 0.0  # a quarter of the frame black
    dsc = _model()
    dsc.dark_quantile = 0.99
    assert dsc.correct(img, z).backscatter_scale == (1.0, 1.0, 1.0)
    img2, z2 = _frame_of_ratios(rng, rho)
    img2[:10] = 0.5 * _veiling(z2[:10].astype(np.float64))  # dark, but of invalid range
    z2[:10] = np.nan
    assert dsc.correct(img2, z2).backscatter_scale == (1.0, 1.0, 1.0)
    assert dsc.correct(img2, z2, fill_invalid=False).backscatter_scale == (1.0, 1.0, 1.0)


@pytest.mark.parametrize("intermediates", [False, True])
def test_bright_scale_is_the_order_statistic_at_the_budget(rng, intermediates):
    """At a grey gain of 2.5 and the backscatter known, a pixel's corrected peak is ``2.5
    max_c (I_c - B_c)``: the exposure scale is ``1 / P_q`` just under (``P_q`` the order
    statistic at or above the q-quantile), and at most ``1 - q`` of the pixels reach 1."""
    shape = (30, 40)
    z = rng.uniform(1.0, 8.0, shape).astype(np.float32)
    J = rng.uniform(0.05, 0.3, (*shape, 3))
    J[rng.random(shape) < 0.2] *= 2.0  # highlights: corrected up to 1.5
    img = (J + _veiling(z.astype(np.float64))).astype(np.float32)
    dsc = _model()
    dsc.white_balance = np.full(3, 2.5)
    dsc.bright_quantile = 0.9
    res = dsc.correct(img, z, intermediates=intermediates)
    peak = 2.5 * (img.astype(np.float64) - _veiling(z.astype(np.float64))).max(-1)
    top = np.quantile(peak, 0.9, method="higher")
    assert top > 1 and res.exposure_scale == pytest.approx(1 / top, rel=1e-4)
    assert (res.J >= 1).any(-1).mean() <= 0.1
    assert res.backscatter_scale == (1.0, 1.0, 1.0)
    dim = (0.2 * J / J.max() + _veiling(z.astype(np.float64))).astype(np.float32)
    assert dsc.correct(dim, z, intermediates=intermediates).exposure_scale == 1.0


def test_the_tabulated_and_torch_paths_agree_with_both_guards(rng):
    img = rng.uniform(0.0, 1.0, (50, 60, 3)).astype(np.float32)
    z = rng.uniform(0.5, 9.0, (50, 60)).astype(np.float32)
    dsc = _model()
    dsc.white_balance = np.array([1.8, 1.2, 1.0])
    dsc.dark_quantile, dsc.bright_quantile = 0.97, 0.98
    a, b = dsc.correct(img, z), dsc.correct(img, z, intermediates=True)
    assert a.backscatter_scale == pytest.approx(b.backscatter_scale, rel=1e-5)
    assert min(a.backscatter_scale) < 1 and a.exposure_scale < 1  # both guards at work
    assert a.exposure_scale == pytest.approx(b.exposure_scale, rel=1e-5)
    np.testing.assert_allclose(a.J, b.J, atol=1e-5)
    np.testing.assert_array_equal(a.lost, b.lost)
    c = dsc.correct(img, z, lut=False)  # the torch path without asking for its intermediates
    np.testing.assert_array_equal(c.J, b.J)
    np.testing.assert_array_equal(c.lost, b.lost)
    assert (c.exposure_scale, c.backscatter_scale) == (b.exposure_scale, b.backscatter_scale)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.3, 3.0), st.floats(0.5, 4.0),
       st.floats(0.8, 1.0), st.floats(0.8, 1.0))
def test_the_guards_keep_every_frame_within_its_budget(seed, b_scale, gain, qd, qb):
    """Whatever the frame, the backscatter and the gain: the scales are in [0, 1], at most
    ``1 - qd`` of the pixels correct to 0 or below (every channel counted), and of the pixels
    with no channel lost at most ``1 - qb`` correct to 1 or above."""
    rng = np.random.default_rng(seed)
    img = rng.random((12, 14, 3)).astype(np.float32)
    z = rng.uniform(0.3, 9.0, (12, 14)).astype(np.float32)
    dsc = DeepSeeColor()
    dsc.bs.set_values(gamma_inf=GAMMA * b_scale, beta=BETA, eta=(1e-3,) * 3,
                      alpha=(1.0,) * 3)
    dsc.white_balance = np.full(3, gain)
    dsc.dark_quantile, dsc.bright_quantile = qd, qb
    res = dsc.correct(img, z, intermediates=True)
    assert all(0 <= s <= 1 for s in res.backscatter_scale) and 0 < res.exposure_scale <= 1
    seen = (img > DeepSeeColor.BLACK).any(-1)  # a black pixel is no evidence (above)
    assert (res.direct <= 0).any(-1)[seen].mean() <= 1 - qd + 1e-9
    kept = ~res.lost.any(-1)
    assert ((res.direct * res.gain)[kept].max(-1) >= 1).sum() <= (1 - qb) * kept.sum() + 1e-9
    lut = dsc.correct(img, z)
    assert (lut.J <= 0).any(-1)[seen].mean() <= 1 - qd + 1e-9


def test_the_guards_are_saved_and_a_corrupt_one_refused(tmp_path):
    dsc = _model()
    dsc.dark_quantile, dsc.bright_quantile = 0.99, 0.995
    back = DeepSeeColor.from_json(dsc.to_json(tmp_path / "p.json"))
    assert (back.dark_quantile, back.bright_quantile) == (0.99, 0.995)
    assert DeepSeeColor.from_json(DeepSeeColor().to_json(tmp_path / "d.json")).dark_quantile \
        is None
    for bad in (0, 1.5, "0.9", True):
        data = json.loads((tmp_path / "p.json").read_text())
        data["dark_quantile"] = bad
        (tmp_path / "bad.json").write_text(json.dumps(data))
        with pytest.raises(CorruptFileError, match="dark_quantile"):
            DeepSeeColor.from_json(tmp_path / "bad.json")
