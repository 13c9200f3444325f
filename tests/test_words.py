"""The default visual words (CIELAB chroma and lightness, LBP texture, metric patches): layout,
closed forms, and the invariances issue #26 asks of them, measured on real reef imagery."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reefscout.errors import InputError
from reefscout.grid import GridSpec
from reefscout.semantics import TopicModel, WordExtractor, default_extractor
from reefscout.semantics.words import N_LBP, _riu2_table, lbp_words


def _riu2_by_definition(code: int) -> int:
    bits = [(code >> i) & 1 for i in range(8)]
    transitions = sum(bits[i] != bits[(i + 1) % 8] for i in range(8))
    return sum(bits) if transitions <= 2 else 9


def test_riu2_table_is_the_definition():
    t = _riu2_table()
    assert [int(t[c]) for c in range(256)] == [_riu2_by_definition(c) for c in range(256)]
    assert set(t.tolist()) == set(range(N_LBP))


@given(st.integers(0, 255), st.integers(1, 7))
def test_riu2_is_rotation_invariant(code, r):
    rotated = ((code << r) | (code >> (8 - r))) & 0xFF
    assert _riu2_table()[code] == _riu2_table()[rotated]


def test_lbp_of_flat_and_of_a_peak():
    """A flat patch: every neighbour >= the centre (8 ones, label 8), zero contrast (bin 0).
    A bright single pixel on a dark floor: no neighbour >= it (label 0), high contrast."""
    flat = lbp_words(np.full((5, 5), 0.4, np.float32), 4)
    assert np.all(flat == 8 * 4 + 0)
    peak = np.full((5, 5), 0.1, np.float32)
    peak[2, 2] = 0.9
    w = lbp_words(peak, 4)
    assert w[2, 2] == 0 * 4 + 3
    # a multiplicative brightness change leaves every comparison, so every pattern, alone
    rng = np.random.default_rng(0)
    g = rng.random((16, 16)).astype(np.float32)
    assert np.array_equal(lbp_words(g, 1), lbp_words(0.5 * g, 1))


def test_lab_layout_and_the_words_of_grey():
    """V = ORB 256 + chroma 12^2 + lightness 16 + texture 10 x 4; a uniform mid-grey image
    (sRGB 0.5: L* = 53.39, a* = b* = 0) gives only the centre chroma bin and L* bin 8."""
    ex = WordExtractor(use_orb=False, thumb_width=16)
    assert ex.V == 256 + 144 + 16 + 40 and ex.offsets["chroma"] == 256
    w = ex(np.full((24, 32, 3), 0.5, np.float32))
    o = ex.offsets
    chroma = w.ids[(w.ids >= o["chroma"]) & (w.ids < o["lightness"])] - o["chroma"]
    light = w.ids[(w.ids >= o["lightness"]) & (w.ids < o["texture"])] - o["lightness"]
    assert len(chroma) == len(light) == 16 * 12
    assert np.all(chroma == 6 * 12 + 6) and np.all(light == int(53.39 / 100 * 16))
    assert np.sum(w.ids >= o["texture"]) == 32 * 24  # texture at twice the resolution
    # pure sRGB red: a* = 80.1, b* = 67.2, beyond chroma_max: the (+, +) corner bin
    red = ex(np.tile(np.array([1.0, 0, 0], np.float32), (24, 32, 1)))
    chroma = red.ids[(red.ids >= o["chroma"]) & (red.ids < o["lightness"])] - o["chroma"]
    assert np.all(chroma == 11 * 12 + 11)


def test_metric_patches_follow_the_range():
    """One thumbnail pixel per patch_m of sea floor: a frame twice as far away (twice the
    metres per pixel) has a thumbnail twice as wide relative to its pixels; without the scale
    the thumbnail is thumb_width wide.  The default model's patches are a quarter cell."""
    ex = WordExtractor(patch_m=0.02)
    assert ex.thumbnail_width(640, 0.002) == 64 and ex.thumbnail_width(640, 0.004) == 128
    assert ex.thumbnail_width(640, None) == 32 and ex.thumbnail_width(640, 1e-6) == 8
    grid = GridSpec((10, 10), 0.5)
    assert default_extractor(grid).patch_m == 0.125
    assert TopicModel(grid).extractor.patch_m == 0.125
    for bad in ({"patch_m": 0}, {"colour": "rgb"}, {"n_contrast": 3}, {"texture_scale": 0}):
        with pytest.raises(InputError):
            WordExtractor(**bad)


def test_each_texture_scale_is_the_single_scale_extractors_words(tmp_path):
    """``texture_scale=(2, 1, 0.5)``: one block per scale, each holding exactly the texture
    words (ids and places) a single-scale extractor at that scale gives, shifted to its own
    offset; the first block keeps the single-scale layout; a model saved with several scales
    loads with them."""
    img = np.random.default_rng(3).random((37, 300, 3)).astype(np.float32)
    multi = WordExtractor(patch_m=0.02, texture_scale=(2, 1, 0.5))
    w = multi(img, metres_per_px=0.01)
    assert list(multi.sizes)[-3:] == ["texture", "texture@1", "texture@0.5"]
    assert multi.V == WordExtractor(patch_m=0.02).V + 2 * N_LBP * multi.n_contrast
    for name, s in (("texture", 2), ("texture@1", 1), ("texture@0.5", 0.5)):
        one = WordExtractor(patch_m=0.02, texture_scale=s)
        w1 = one(img, metres_per_px=0.01)
        keep1 = w1.ids >= one.offsets["texture"]
        o = multi.offsets[name]
        keep = (w.ids >= o) & (w.ids < o + multi.sizes[name])
        np.testing.assert_array_equal(w.ids[keep] - o, w1.ids[keep1] - one.offsets["texture"])
        np.testing.assert_array_equal(w.uv[keep], w1.uv[keep1])
    # colour thumbnail 150 x 18 (1.5 m / 0.02 m): the 0.5 scale is 75 x 9 pixels
    assert np.sum(w.ids >= multi.offsets["texture@0.5"]) == 75 * 9
    for bad in (0, -1.0, (2, 2), (), "2", True, float("nan")):
        with pytest.raises(InputError, match="texture_scale"):
            WordExtractor(texture_scale=bad)
    from reefscout.camera import CameraIntrinsics, Pose
    from reefscout.frame import Frame

    grid = GridSpec((20, 20), 0.1, (-1.0, -1.0))
    m = TopicModel(grid, extractor=default_extractor(grid, texture_scale=(2, 1, 0.5)))
    K = CameraIntrinsics.from_fov(64, 37, 60)
    m.observe(Frame(img[:, :64], K.z_to_range(np.full((37, 64), 1.0, np.float32)),
                    np.ones((37, 64), bool), Pose.look_down(0.0, 0.0, 0.0), K, 0.0))
    back = TopicModel.load(m.save(tmp_path / "multi"))
    assert back.extractor.texture_scale == (2, 1, 0.5) and back.V == m.V


def test_models_saved_with_the_first_words_load_with_them(tmp_path):
    from reefscout.camera import CameraIntrinsics, Pose
    from reefscout.frame import Frame

    grid = GridSpec((20, 20), 0.1, (-1.0, -1.0))
    m = TopicModel(grid, extractor=WordExtractor(colour="hue", texture=False))
    K = CameraIntrinsics.from_fov(64, 48, 60)
    img = np.random.default_rng(0).random((48, 64, 3)).astype(np.float32)
    m.observe(Frame(img, K.z_to_range(np.full((48, 64), 1.0, np.float32)),
                    np.ones((48, 64), bool), Pose.look_down(0.0, 0.0, 0.0), K, 0.0))
    m.save(tmp_path / "old")
    import json

    side = tmp_path / "old.json"
    meta = json.loads(side.read_text())
    for key in ("colour", "texture", "patch_m", "n_chroma", "relative_chroma"):
        meta["extractor"].pop(key, None)  # as a file written before these settings existed
    side.write_text(json.dumps(meta))
    old = TopicModel.load(tmp_path / "old")
    assert old.extractor.colour == "hue" and not old.extractor.texture and old.V == m.V


# -- invariances on real patches (the TagLab 2014 orthomosaic crop) ----------------------------

@pytest.fixture(scope="module")
def reef_patches(shared_data):
    from reefscout.io import load_image

    rgb = load_image(shared_data / "taglab" / "2014_RGB_cropped_2.png")
    return [rgb[r:r + 320, c:c + 320] for r, c in ((100, 100), (600, 300), (300, 700))]


def _block(words, ex, name):
    o = ex.offsets[name]
    return words.ids[(words.ids >= o) & (words.ids < o + ex.sizes[name])]


def test_range_does_not_change_the_words(reef_patches):
    """The same sea floor seen from twice the range (half the pixels) with its scale gives the
    same colour and texture words at the same places (measured: all of them)."""
    ex = WordExtractor(use_orb=False, patch_m=0.02)
    for p in reef_patches[:2]:
        near = ex(p, metres_per_px=0.0025)
        far = ex(cv2.resize(p, (160, 160), interpolation=cv2.INTER_AREA), metres_per_px=0.005)
        for name in ("chroma", "lightness", "texture"):
            a, b = _block(near, ex, name), _block(far, ex, name)
            assert len(a) == len(b) and np.mean(a == b) >= 0.95, name


def test_brightness_moves_lightness_but_not_texture_and_little_relative_chroma(reef_patches):
    """Dimmer light (x 0.6): texture words stay (measured 98-99 % at the same place), relative
    chroma mostly stays (82-87 %; absolute a*, b* 36-54 %), lightness moves (0-6 %)."""
    rel = WordExtractor(use_orb=False, patch_m=0.02, relative_chroma=True)
    ab = WordExtractor(use_orb=False, patch_m=0.02, relative_chroma=False)
    for p in reef_patches:
        same = {}
        for ex, tag in ((rel, "rel"), (ab, "abs")):
            a, b = ex(p, metres_per_px=0.0025), ex(0.6 * p, metres_per_px=0.0025)
            for name in ("chroma", "texture", "lightness"):
                same[tag, name] = np.mean(_block(a, ex, name) == _block(b, ex, name))
        assert same["rel", "texture"] >= 0.95
        assert same["rel", "chroma"] >= 0.75 and same["rel", "chroma"] > same["abs", "chroma"]
        assert same["rel", "lightness"] < 0.2


@settings(max_examples=1, deadline=None)  # one DeepSeeColor fit per water: ~5 s each
@given(st.sampled_from(["coastal", "hard"]))
def test_after_deepseecolor_the_texture_words_of_another_water_are_the_true_ones(water):
    """The same real patch seen through coastal or hard water (1-4 m), corrected by
    DeepSeeColor, gives the true image's texture words at >= 90 % of places (measured 96-97 %;
    the raw image 55-70 %) and more of its chroma words than the raw image (measured 31-42 %
    against <= 1 %).  The words are under test, so the colour model is the one that corrects
    this grey-blue patch best, :meth:`DSCConfig.grey_world`; under the defaults the texture
    words are the same (96-97 %) and the chroma words 5 % (coastal: red is left ~5 degrees
    low, docs/guide/color.md) and 39 % (hard)."""
    from reefscout.color import DeepSeeColor, DSCConfig
    from reefscout.color.scenes import make_scene
    from reefscout.data import shared_data_dir
    from reefscout.io import load_image

    d = shared_data_dir()
    if d is None:
        pytest.skip("real data not found: neither $REEFSCOUT_DATA nor ../shared/data exists")
    p = load_image(d / "taglab" / "2014_RGB_cropped_2.png")[100:420, 100:420]
    ex = WordExtractor(use_orb=False, patch_m=0.02, relative_chroma=True)
    sc = make_scene(p, water, np.random.default_rng(0), near_m=1.0, far_m=4.0, gray_levels=())
    J = DeepSeeColor(DSCConfig.grey_world(), rng=np.random.default_rng(0)) \
        .fit(sc.image, sc.range_m, iters=400).correct(sc.image, sc.range_m).J
    true, raw, cor = (ex(x, metres_per_px=0.0025) for x in (sc.J, sc.image, J))
    same = {(k, n): np.mean(_block(true, ex, n) == _block(x, ex, n))
            for k, x in (("raw", raw), ("cor", cor)) for n in ("texture", "chroma")}
    assert same["cor", "texture"] >= 0.9 and same["cor", "texture"] > same["raw", "texture"]
    assert same["cor", "chroma"] > 0.15 > same["raw", "chroma"]
