"""Class texture banks quilted from real labelled imagery (issue #26, `--textures real`)."""

import re

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.errors import InputError
from reefscout.world import Renderer, generate_world
from reefscout.world.texture_bank import quilt_tile, real_texture_tiles, taglab_texture_tiles


def test_a_quilt_of_one_colour_is_that_colour_and_wraps():
    """Cross-fading is a weighted mean: patches of one colour give exactly that colour; a
    tile of distinct patches repeats with its own period (rolled by a whole tile, unchanged)
    and its overlaps hold no seam darker or brighter than the patches."""
    img = np.full((40, 40, 3), (0.2, 0.5, 0.7), np.float32)
    corners = np.array([[0, 0], [5, 7], [16, 16]])
    t = quilt_tile(img, corners, np.random.default_rng(0), tile_px=64, patch_px=24,
                   overlap_px=8)
    np.testing.assert_allclose(t, np.broadcast_to([0.2, 0.5, 0.7], t.shape), atol=1e-6)
    rng = np.random.default_rng(1)
    noise = rng.random((60, 60, 3)).astype(np.float32)
    t = quilt_tile(noise, np.argwhere(np.ones((37, 37))), rng, tile_px=64, patch_px=24,
                   overlap_px=8)
    assert t.min() >= noise.min() - 1e-6 and t.max() <= noise.max() + 1e-6
    with pytest.raises(InputError, match="multiple"):
        quilt_tile(noise, corners, rng, tile_px=60, patch_px=24, overlap_px=8)


def test_classes_take_real_classes_by_area_and_targets_the_rarest():
    """A mosaic 3/4 red (class 0) and 1/4 blue (class 1): a world whose class 2 is the
    commonest gets red for it, its next class blue, the next red again (cycling), and the
    targets' tile the rarer real class, blue; windows of pure class only (purity 1)."""
    rgb = np.zeros((100, 100, 3), np.float32)
    rgb[:, :75] = (1, 0, 0)
    rgb[:, 75:] = (0, 0, 1)
    lab = np.zeros((100, 100), int)
    lab[:, 75:] = 1
    tiles = real_texture_tiles(rgb, lab, 0.005, np.array([10.0, 50.0, 90.0]),
                               np.random.default_rng(0), texture_m=0.005, tile_px=32,
                               patch_px=12, overlap_px=4, purity=1.0)
    assert tiles.shape == (4, 32, 32, 3)
    red, blue = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    for k, colour in ((2, red), (1, blue), (0, red), (3, blue)):
        np.testing.assert_allclose(tiles[k], np.broadcast_to(colour, tiles[k].shape), atol=1e-5)
    with pytest.raises(InputError, match="window"):
        real_texture_tiles(rgb, lab, 0.005, np.ones(2), np.random.default_rng(0),
                           texture_m=0.005, patch_px=80, purity=1.0)
    with pytest.raises(InputError, match="expected"):
        real_texture_tiles(rgb, lab[:50], 0.005, np.ones(2), np.random.default_rng(0))
    nan = rgb.copy()
    nan[0, 0, 0] = np.nan
    for args, text in [((nan, lab, 0.005, np.ones(2)), "NaN"),
                       ((rgb, lab.astype(float), 0.005, np.ones(2)), "integer class"),
                       ((rgb, lab - 1, 0.005, np.ones(2)), "-1"),
                       ((rgb, lab, 0.005, np.array([1.0, np.nan])), "class_area"),
                       # 10 m per pixel: a 1 km mosaic, 200000 texture pixels a side
                       ((rgb, lab, 10.0, np.ones(2)), "mosaic_px_m=10")]:
        with pytest.raises(InputError, match=re.escape(text)):
            real_texture_tiles(*args, np.random.default_rng(0))


def test_the_renderer_takes_tiles_and_checks_them():
    w = generate_world("small", 3)
    k = w.n_classes + 1
    tiles = np.random.default_rng(0).random((k, 16, 16, 3)).astype(np.float32)
    r = Renderer(w, "clear", textures=tiles)
    np.testing.assert_array_equal(r._tiles, tiles)
    for bad, why in ((tiles[:-1], "one square tile per class"), (tiles * 2, r"\[0, 1\]")):
        with pytest.raises(InputError, match=why):
            Renderer(w, "clear", textures=bad)


def test_the_taglab_bank_gives_the_booby_classes_distinct_real_textures(shared_data):
    """On the TagLab 2014 crop (three classes usable at 12 cm windows) the five classes of a
    world get three real textures by area rank (rank r the r % 3-th commonest real class):
    tiles of one real class have nearly the same mean colour (measured within 0.02), tiles of
    different real classes do not (measured >= 0.07 apart); the pipeline renders with them."""
    from reefscout.explore.pipeline import PerceptionPipeline

    w = generate_world("small", 3)
    tiles = taglab_texture_tiles(shared_data, w, tile_px=128)
    assert tiles.shape == (w.n_classes + 1, 128, 128, 3)
    means = tiles.reshape(len(tiles), -1, 3).mean(1)
    area = np.bincount(w.cell_labels.ravel(), minlength=w.n_classes)
    real = {int(k): r % 3 for r, k in enumerate(np.argsort(-area, kind="stable"))}
    real[w.n_classes] = 2  # the targets: the rarest real class
    for a in real:
        for b in real:
            d = np.abs(means[a] - means[b]).max()
            assert (d < 0.03) if real[a] == real[b] else (d > 0.05), (a, b, d)
    pipe = PerceptionPipeline(w, textures="real", keep_images=False)
    assert pipe.renderer._tiles.shape[0] == w.n_classes + 1
    from reefscout.cli import app

    res = CliRunner().invoke(app, ["mission", "reproduce", "pipeline", "--textures", "marble",
                                   "--out", "unused"])
    assert isinstance(res.exception, InputError) and "marble" in str(res.exception)
