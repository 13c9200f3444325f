"""The sRGB transfer function against its closed form (IEC 61966-2-1), the residual term's two
readings against the formation model, and ``color correct --encoding srgb`` on a camera-style
encoded image."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.color import DeepSeeColor, DSCConfig, linear_to_srgb, srgb_to_linear
from reefscout.color.scenes import oblique_range
from reefscout.errors import ConfigError, DTypeError, InputError, ValueRangeError
from reefscout.io import load_image, save_range
from reefscout.water import water_type
from reefscout.world.fields import smooth_colour_image


def test_srgb_closed_form_points():
    x = np.array([0.0, 0.04045, 0.5, 1.0], np.float32)
    np.testing.assert_allclose(srgb_to_linear(x), [0.0, 0.04045 / 12.92,
                                                   (0.555 / 1.055) ** 2.4, 1.0], rtol=1e-6)
    y = np.array([0.0, 0.0031308, 0.2140411, 1.0], np.float32)
    np.testing.assert_allclose(linear_to_srgb(y), [0.0, 0.0031308 * 12.92, 0.5, 1.0],
                               rtol=1e-5, atol=1e-7)
    # the two pieces meet: just below and above each knee the values agree
    knee = np.array([0.04045 - 1e-6, 0.04045 + 1e-6], np.float32)
    np.testing.assert_allclose(*srgb_to_linear(knee), rtol=1e-3)
    knee = np.array([0.0031308 - 1e-7, 0.0031308 + 1e-7], np.float32)
    np.testing.assert_allclose(*linear_to_srgb(knee), rtol=1e-3)
    assert srgb_to_linear(np.float32(2.0)) == 1.0  # clipped, never above 1


@settings(max_examples=60, deadline=None)
@given(arrays(np.float32, st.integers(1, 40), elements=st.floats(0, 1, width=32)))
def test_srgb_round_trip_and_monotone(x):
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=2e-6)
    s = np.sort(x)
    assert np.all(np.diff(srgb_to_linear(s)) >= 0)
    assert np.all(srgb_to_linear(x) <= x + 1e-7)  # decoding darkens: the curve is below y = x


def test_encoding_refuses_bad_input():
    with pytest.raises(DTypeError, match="to_float_image"):
        srgb_to_linear(np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(ValueRangeError, match="NaN"):
        linear_to_srgb(np.array([0.1, np.nan]))
    with pytest.raises(ConfigError, match="residual"):
        DSCConfig(residual="half")
    assert DSCConfig.thesis().residual == "subtract"


def _scene(rng, shape=(90, 120)):
    J = smooth_colour_image(shape, rng).astype(np.float64)
    z = oblique_range(shape, 1.0, 6.0).astype(np.float64)
    return J, z


def test_residual_readings_against_the_formation_model(rng):
    """The residual term read as dark pixels' direct signal (``"envelope"``) is not removed:
    with the true water plus a residual, the correction returns the true J exactly, and
    subtracting it (Eq. 4.2.8 with all of Eq. 4.2.1) darkens J by ``eta exp(-alpha z)`` times
    the gain."""
    from dataclasses import replace

    J, z = _scene(rng)
    truth = replace(water_type("coastal"), eta=(0.0,) * 3, alpha=(0.0,) * 3)  # B of Eq. 4.1.5
    I = truth.form_image(J, z).astype(np.float32)
    with_residual = replace(truth, eta=(0.04, 0.05, 0.03), alpha=(0.3, 0.3, 0.3))
    out = {}
    for mode in ("envelope", "subtract"):
        d = DeepSeeColor(DSCConfig(residual=mode, attenuation="range"))
        d.set_water(with_residual)
        out[mode] = d.correct(I, z.astype(np.float32)).J
    np.testing.assert_allclose(out["envelope"], J, atol=2e-5)
    gain = 1 / truth.attenuation(z)
    expect = np.clip(J - with_residual.eta * np.exp(-np.array(with_residual.alpha) * z[..., None])
                     * gain, 0, 1)
    np.testing.assert_allclose(out["subtract"], expect, atol=2e-5)


def test_color_correct_linearises_an_srgb_image(tmp_path, rng):
    """A camera stores sRGB-encoded values; the formation model adds linear light.  On an
    image formed in linear light and saved sRGB-encoded, ``--encoding srgb`` lands nearer the
    encoded true colour than treating the encoded values as linear."""
    J, z = _scene(rng, (120, 160))
    I = water_type("hard").form_image(J, z)
    enc = linear_to_srgb(np.clip(I, 0, 1).astype(np.float32))
    cv2.imwrite(str(tmp_path / "i.png"), (enc[..., ::-1] * 255).round().astype(np.uint8))
    save_range(tmp_path / "r.tif", z.astype(np.float32))
    runner = CliRunner()
    err = {}
    for mode in ("linear", "srgb"):
        res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"),
                                  str(tmp_path / "r.tif"), "-o", str(tmp_path / f"{mode}.png"),
                                  "--iters", "300", "--encoding", mode])
        assert res.exit_code == 0, res.output
        err[mode] = np.abs(load_image(tmp_path / f"{mode}.png")
                           - linear_to_srgb(J.astype(np.float32))).mean()
    assert err["srgb"] < 0.7 * err["linear"], err
    for bad in (["--encoding", "gamma"], ["--residual", "half"], ["--intensity", "grey"],
                ["--attenuation", "linear"]):
        res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"),
                                  str(tmp_path / "r.tif"), "-o", str(tmp_path / "x.png"), *bad])
        assert isinstance(res.exception, InputError) and bad[0] in str(res.exception), bad
    assert not (tmp_path / "x.png").exists()
    # --params keeps its saved settings unless told otherwise
    import json

    DeepSeeColor(DSCConfig.grey_world()).to_json(tmp_path / "p.json")  # not the defaults
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"), str(tmp_path / "r.tif"),
                              "-o", str(tmp_path / "o"), "--params", str(tmp_path / "p.json"),
                              "--iters", "2", "--save-intermediates", "--intensity", "brightness"])
    assert res.exit_code == 0, res.output
    saved = json.loads((tmp_path / "o" / "parameters.json").read_text())["config"]
    assert (saved["residual"], saved["intensity"], saved["attenuation"]) == (
        "subtract", "brightness", "range")
    # the attenuation model is the file's: another one is refused, not silently ignored
    res = runner.invoke(app, ["color", "correct", str(tmp_path / "i.png"), str(tmp_path / "r.tif"),
                              "-o", str(tmp_path / "y.png"), "--params", str(tmp_path / "p.json"),
                              "--attenuation", "constant"])
    assert isinstance(res.exception, InputError) and "--attenuation" in str(res.exception)
    assert not (tmp_path / "y.png").exists()


def test_survey_map_corrects_srgb_frames_in_linear_light(rng):
    """``survey map --encoding srgb``'s colour step (:func:`correct_frame` after its
    calibration on the linearised frames) lands nearer the encoded true colour than fitting
    the encoded values as if linear, and its output stays sRGB-encoded in [0, 1]."""
    from reefscout.color.stream import StreamCalibration
    from reefscout.experiments.survey_map import _linear, correct_frame
    from reefscout.frame import Frame

    frames, truth = [], []
    for _ in range(3):
        J, z = _scene(rng, (90, 120))
        I = np.clip(water_type("hard").form_image(J, z), 0, 1).astype(np.float32)
        frames.append(Frame.from_arrays(linear_to_srgb(I), z.astype(np.float32)))
        truth.append(linear_to_srgb(J.astype(np.float32)))
    err = {}
    for srgb in (False, True):
        cal = StreamCalibration(first_frames=3, iters=300)
        for f in frames:
            cal.add(_linear(f, srgb), f.range_m, f.valid)
        dsc = cal.model
        out = [correct_frame(dsc, f, srgb=srgb) for f in frames]
        assert all(o.dtype == np.float32 and o.min() >= 0 and o.max() <= 1 for o in out)
        err[srgb] = np.mean([np.abs(o - t).mean() for o, t in zip(out, truth, strict=True)])
    assert err[True] < 0.7 * err[False], err


def test_survey_map_refuses_an_unknown_encoding_before_any_work(tmp_path):
    from reefscout.experiments.survey_map import map_survey

    with pytest.raises(InputError, match="encoding"):
        map_survey(object(), tmp_path / "out", encoding="gamma")
    assert not (tmp_path / "out").exists()
    res = CliRunner().invoke(app, ["survey", "map", str(tmp_path / "missing.bag"), "-o",
                                   str(tmp_path / "o"), "--encoding", "gamma"])
    assert isinstance(res.exception, InputError) and "--encoding" in str(res.exception)
