"""Photo-textured worlds (``world from-mosaic``): the renderer's true colour is the mosaic's
(shaded by the relief), targets are a labelled class, and the world survives a save/load."""

from __future__ import annotations

import cv2
import numpy as np
from typer.testing import CliRunner

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.cli import app
from reefscout.explore.config import CAMERA_FOOTPRINT_M
from reefscout.explore.truth import footprint_cells, footprint_mean, image_scale_targets
from reefscout.world import Renderer, load_world

RED, BLUE = (200, 60, 40), (40, 80, 190)


def _mosaic(tmp_path):
    """A 12 m x 8 m site at 2 cm/px: west half red (class 0), east half blue (class 1)."""
    h, w = 400, 600
    rgb = np.zeros((h, w, 3), np.uint8)
    rgb[:, : w // 2] = RED
    rgb[:, w // 2:] = BLUE
    lab = np.zeros((h, w), np.uint8)
    lab[:, w // 2:] = 1
    cv2.imwrite(str(tmp_path / "m.png"), rgb[..., ::-1])
    cv2.imwrite(str(tmp_path / "l.png"), lab)
    return rgb, lab


def test_from_mosaic_renders_the_mosaic_and_targets_the_labelled_class(tmp_path):
    _mosaic(tmp_path)
    res = CliRunner().invoke(app, ["world", "from-mosaic", str(tmp_path / "m.png"),
                                   str(tmp_path / "l.png"), "--pixel-m", "0.02",
                                   "--target-class", "1", "-o", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    w = load_world(tmp_path / "w")
    assert w.albedo.shape == (400, 600, 3) and w.albedo_m == 0.02
    assert w.grid.shape == (16, 24)
    assert w.targets[:, 12:].all() and not w.targets[:, :12].any()  # the east half
    r = Renderer(w, "clear", CameraIntrinsics.from_fov(64, 48, 60))
    for x, colour in ((2.5, RED), (9.5, BLUE)):
        z = float(w.seafloor_z(np.array([[x, 4.0]]))[0]) + 2.0
        f = r.render(Pose.look_down(x, 4.0, z), np.random.default_rng(0))
        J = f.truth.J[f.valid]
        # J = mosaic colour x relief shade (a scalar per pixel): the channel ratios are the
        # mosaic's
        c = np.array(colour, float)
        np.testing.assert_allclose(np.median(J[:, 0] / J[:, 2]), c[0] / c[2], rtol=0.02)
        np.testing.assert_allclose(np.median(J[:, 1] / J[:, 2]), c[1] / c[2], rtol=0.02)
        assert f.truth.target_mask[f.valid].all() == (colour == BLUE)
    # the thesis' image-scale rule counts the class's area under each footprint
    size = footprint_cells(CAMERA_FOOTPRINT_M, w.grid.cell_m)
    expect = footprint_mean(w.fractions[..., 1], size) >= 0.05 - 1e-12
    np.testing.assert_array_equal(image_scale_targets(w, CAMERA_FOOTPRINT_M), expect)


def test_from_mosaic_refuses_mismatched_extents_and_unknown_classes(tmp_path):
    from reefscout.errors import InputError

    _mosaic(tmp_path)
    cv2.imwrite(str(tmp_path / "l2.png"), np.zeros((100, 100), np.uint8))
    runner = CliRunner()
    res = runner.invoke(app, ["world", "from-mosaic", str(tmp_path / "m.png"),
                              str(tmp_path / "l2.png"), "--pixel-m", "0.02", "--target-class",
                              "0", "-o", str(tmp_path / "w")])
    assert isinstance(res.exception, InputError) and "same extent" in str(res.exception)
    res = runner.invoke(app, ["world", "from-mosaic", str(tmp_path / "m.png"),
                              str(tmp_path / "l.png"), "--pixel-m", "0.02", "--target-class",
                              "seafan", "-o", str(tmp_path / "w")])
    assert isinstance(res.exception, InputError) and "class0" in str(res.exception)
    res = runner.invoke(app, ["world", "from-mosaic", str(tmp_path / "m.png"),
                              str(tmp_path / "l.png"), "--target-class", "1", "-o",
                              str(tmp_path / "w")])
    assert isinstance(res.exception, InputError) and "--pixel-m" in str(res.exception)


def _geotiff(path, arr, x0, y0, px, crs="EPSG:32617"):
    """``arr`` (H, W) or (H, W, 3) as a GeoTIFF whose top-left corner is (x0, y0) m."""
    import rasterio
    from affine import Affine

    bands = arr[None] if arr.ndim == 2 else np.moveaxis(arr, -1, 0)
    with rasterio.open(path, "w", driver="GTiff", height=arr.shape[0], width=arr.shape[1],
                       count=len(bands), dtype=arr.dtype, crs=crs,
                       transform=Affine(px, 0.0, x0, 0.0, -px, y0)) as dst:
        dst.write(bands)


def test_labels_of_a_larger_extent_are_cut_to_the_mosaic(tmp_path):
    """Labels that cover more than the mosaic (a whole plot's map beside a crop of its
    orthomosaic, as in ../shared/data): two GeoTIFFs in one CRS are aligned by their
    transforms, other files by --labels-window; the world's habitats are the labels under the
    mosaic, pixel for pixel.  Labels that do not cover it, another CRS and bad windows are
    refused.  (Before, labels of the same aspect ratio were stretched over the mosaic.)"""
    from reefscout.errors import InputError

    rgb, lab = _mosaic(tmp_path)  # 600 x 400 px at 2 cm, class 1 the east half
    big = np.full((800, 1000), 2, np.uint8)  # class 2 around the mosaic's place
    big[100:500, 150:750] = lab  # the mosaic shows x 150-750, y 100-500 of the big map
    cv2.imwrite(str(tmp_path / "big.png"), big)
    _geotiff(tmp_path / "m.tif", rgb, 500_000.0, 4_000_000.0, 0.02)
    _geotiff(tmp_path / "big.tif", big, 500_000.0 - 150 * 0.02, 4_000_000.0 + 100 * 0.02, 0.02)
    runner = CliRunner()
    for args in ([str(tmp_path / "m.tif"), str(tmp_path / "big.tif")],
                 [str(tmp_path / "m.png"), str(tmp_path / "big.png"), "--pixel-m", "0.02",
                  "--labels-window", "150,100,750,500"]):
        out = tmp_path / f"w{len(args)}"
        res = runner.invoke(app, ["world", "from-mosaic", *args, "--target-class", "1", "-o",
                                  str(out)])
        assert res.exit_code == 0, res.output
        w = load_world(out)
        assert w.albedo_m == 0.02 and w.grid.shape == (16, 24)
        assert w.targets[:, 12:].all() and not w.targets[:, :12].any()
        assert w.fractions.shape[-1] == 2  # class 2, the map around the mosaic, is not in it
    _geotiff(tmp_path / "utm18.tif", big, 500_000.0, 4_000_000.0, 0.02, crs="EPSG:32618")
    _geotiff(tmp_path / "off.tif", big, 500_010.0, 4_000_000.0, 0.02)  # 10 m east: no cover
    for labels, extra, match in (("utm18.tif", [], "one CRS"),
                                 ("off.tif", [], "do not cover the mosaic"),
                                 ("big.png", ["--labels-window", "150,100,1750,500"],
                                  "do not cover the mosaic"),
                                 ("big.png", ["--labels-window", "750,100,150,500"], "X0 < X1"),
                                 ("big.png", ["--labels-window", "1,2,3"], "X0,Y0,X1,Y1")):
        res = runner.invoke(app, ["world", "from-mosaic", str(tmp_path / "m.tif"),
                                  str(tmp_path / labels), *extra, "--target-class", "1", "-o",
                                  str(tmp_path / "bad")])
        assert isinstance(res.exception, InputError), (labels, extra, res.output)
        assert match in str(res.exception) and not (tmp_path / "bad").exists()


def test_the_taglab_photo_world_of_the_shared_data(shared_data):
    from reefscout.experiments.demo import demo_world

    w = demo_world("photo")
    assert w.albedo.shape == (1000, 1000, 3) and w.albedo_m == 0.03
    assert w.grid.shape == (60, 60) and w.meta["target_class"] == 1
    # the label map's class 1 covers 5.3 % of the crop (counted from the PNG)
    assert abs(w.fractions[..., 1].mean() - 0.0526) < 0.002


def test_world_from_mosaic_takes_8_bit_mosaics_and_refuses_bad_arrays_by_name(tmp_path):
    """In Python: a uint8 mosaic is the same floor as its float [0, 1] copy (it was read as
    0-255 floats and every albedo pixel clipped white); NaN, float or negative labels, a
    label/mosaic swap and too few class names are refused, naming the problem."""
    import pytest

    from reefscout.errors import DTypeError, InputError, ValueRangeError
    from reefscout.world.mosaic import world_from_mosaic

    rgb, lab = _mosaic(tmp_path)
    a = world_from_mosaic(rgb, lab, 0.02, 1)
    b = world_from_mosaic(rgb.astype(np.float32) / 255, lab, 0.02, 1)
    assert np.array_equal(a.albedo, b.albedo)
    assert tuple(a.albedo[0, 0]) == RED and tuple(a.albedo[0, -1]) == BLUE
    nan = rgb.astype(np.float32) / 255
    nan[5, 5] = np.nan
    for args, kw, err, text in [((nan, lab), {}, ValueRangeError, "NaN"),
                                ((rgb, lab.astype(float)), {}, DTypeError, "integer class"),
                                ((rgb, lab.astype(int) - 1), {}, ValueRangeError, "-1"),
                                ((lab.astype(np.int32), rgb), {}, DTypeError, "mosaic"),
                                ((rgb, lab), {"names": ["sand"]}, InputError, "a name for each")]:
        with pytest.raises(err, match=text):
            world_from_mosaic(*args, 0.02, 1, **kw)
