"""The real frames and label maps in ../shared/data load (skipped, with a reason, if absent)."""

import numpy as np
import pytest

from reefscout.errors import ShapeError
from reefscout.io import load_frame, load_image, load_label_raster, load_range

SEATHRU = [("3374_bluegreen", "3374"), ("3374_red", "3374"), ("3390", "3390"),
           ("4856_bluegreen", "4856"), ("4856_neutral", "4856"), ("3047", "3047")]


@pytest.mark.parametrize("image,depth", SEATHRU)
def test_seathru_frames_load(shared_data, image, depth):
    img_path = shared_data / "seathru" / "images" / f"{image}.png"
    rng_path = shared_data / "seathru" / "depth" / f"depth_{depth}.tif"
    img = load_image(img_path)
    r, valid = load_range(rng_path)
    assert img.shape[2] == 3 and img.dtype == np.float32
    assert 0 < valid.mean() <= 1 and np.all(r[~valid] == 0)
    assert 0.1 < np.median(r[valid]) < 30  # metres
    # sizes differ by ~2 px (3047 is half resolution): refuse, unless asked to resample
    assert r.shape != img.shape[:2]
    with pytest.raises(ShapeError, match="resample"):
        load_frame(img_path, rng_path)
    f = load_frame(img_path, rng_path, resample="nearest")
    assert f.shape == img.shape[:2]
    assert abs(f.valid.mean() - valid.mean()) < 0.02


@pytest.mark.parametrize("n", ["0000", "0002", "0004", "0006", "0008", "0010"])
def test_flsea_frames_load(shared_data, n):
    f = load_frame(shared_data / "flsea" / "rgb" / f"{n}.tiff",
                   shared_data / "flsea" / "depth" / f"{n}_depth.tif")
    assert f.shape == (608, 968)
    assert f.valid.any() and not f.valid.all()  # 0 = invalid in these files
    assert np.all(f.range_m[f.valid] > 0)


@pytest.mark.parametrize("name", ["VOS_label.png", "2013_label.png", "2014_label.png"])
def test_taglab_label_maps_load(shared_data, name):
    lab = load_label_raster(shared_data / "taglab" / name)
    assert lab.labels.ndim == 2 and lab.labels.shape[0] >= 3000
    assert 3 <= lab.n_classes <= 6  # background + a few coral classes, edge pixels merged
    counts = np.bincount(lab.labels.ravel())
    assert counts.argmax() == 0  # the darkest colour is the background, and the largest
    assert counts.min() >= 1e-4 * lab.labels.size


def test_world_from_a_real_taglab_layout(shared_data):
    """A real coral-plot layout, rescaled from ~1 mm to 1 cm per pixel, becomes a 30 m site."""
    from reefscout.world import HabitatClass, Renderer, world_from_labels
    from reefscout.world.paths import survey_trajectory

    lab = load_label_raster(shared_data / "taglab" / "VOS_label.png")
    names = ["background"] + [f"coral{i}" for i in range(1, lab.n_classes)]
    textures = ["sand", "reef", "rock", "seagrass", "anomaly"]
    classes = [HabitatClass(n, 0, 1, 0.3 * (i > 0), 0.2 * (i == 1), textures[i % 5])
               for i, n in enumerate(names)]
    w = world_from_labels(lab.labels[::-1], 0.01, classes, 0)
    # 3175 x 3176 px at 1 cm = 31.75 x 31.76 m, rounded up to 64 x 64 cells of 0.5 m
    assert w.grid.shape == (64, 64) and w.config.width_m == 32.0
    src = np.bincount(lab.labels.ravel(), minlength=lab.n_classes) / lab.labels.size
    got = w.fractions.reshape(-1, lab.n_classes).mean(0)
    # nearest resampling keeps the areas; the repeated edge strip is < 2 * 0.25 / 32 of the area
    np.testing.assert_allclose(got, src, atol=2 * 0.25 / 32 + 0.002)
    f = Renderer(w, "coastal").render(survey_trajectory(w, 5).pose(2), np.random.default_rng(0))
    assert f.valid.all()


def test_topic_model_runs_on_every_real_frame(shared_data, tmp_path):
    from reefscout.experiments.semantics import segment_real_frames

    out = segment_real_frames(tmp_path / "seg")
    rows = (out / "results.csv").read_text().strip().splitlines()[1:]
    assert len(rows) == 10  # 4 Sea-thru frames + 6 FLSea frames
    assert all(int(r.split(",")[1]) > 300 for r in rows)  # words placed in every frame
    # nearly every valid pixel lies in a mapped cell, so each frame is segmented densely
    # (the far, sparse water cells of a forward-looking frame may hold no word)
    import csv

    with (out / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert all(float(r["labelled_fraction"]) > 0.9 for r in table)
    assert all(int(r["topics_in_frame"]) >= 1 for r in table)
    assert (out / "figures" / "segmentation.png").stat().st_size > 10_000


def test_taglab_class_names_come_from_the_project(shared_data, tmp_path):
    """Each colour of the exported label map is named by the TagLab project that made it
    (the class colours of its annotations), and the CLI takes concentrations by name."""
    import json

    from typer.testing import CliRunner

    from reefscout.cli import app
    from reefscout.io import taglab_class_names
    from reefscout.world import load_world

    tag = shared_data / "taglab"
    raster = load_label_raster(tag / "VOS_label.png")
    names = taglab_class_names(tag / "small_annotated_area_project.json", raster)
    doc = json.loads((tag / "small_annotated_area_project.json").read_text())
    colours = {tuple(lab["fill"]): name for name, lab in doc["labels"].items()}
    for c, name in zip(raster.colours, names, strict=True):
        assert name == colours.get(tuple(int(v) for v in c), "background")
    annotated = {a["class name"] for a in doc["images"][0]["annotations"]["regions"]}
    assert set(names) - {"background"} <= annotated  # the classes drawn on this plot
    assert names[0] == "background" and "Pocillopora" in names
    res = CliRunner().invoke(app, ["world", "from-labels", str(tag / "VOS_label.png"),
                                   "--project", str(tag / "small_annotated_area_project.json"),
                                   "--pixel-m", "0.01", "--concentrations", "Pocillopora=0.3",
                                   "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    w = load_world(tmp_path / "w")
    by_name = {c.name: c.target_concentration for c in w.config.classes}
    assert by_name["Pocillopora"] == 0.3 and by_name["Porite_massive"] == 0.02
    res = CliRunner().invoke(app, ["world", "from-labels", str(tag / "VOS_label.png"),
                                   "--project", str(tag / "small_annotated_area_project.json"),
                                   "--pixel-m", "0.01", "--concentrations", "Acropora=0.3",
                                   "--out", str(tmp_path / "x")])
    assert res.exit_code != 0 and "Acropora" in str(res.exception)


def test_the_chart_annotation_hits_the_neutral_rows(shared_data):
    """Each annotated chart's six windows lie in the image and run light to dark (the
    chart's neutral row), in the dataset's colour-balanced look where it exists: lightness
    never rises by more than 0.02 from one patch to the next (measured: one rise of 0.006) and
    falls by > 0.2 overall (measured 0.25-0.50)."""
    from reefscout.experiments.charts import chart_annotations, neutral_rgb
    from reefscout.io import load_image

    for _fid, a in chart_annotations().items():
        im = load_image(shared_data / "seathru" / "images" / a["images"][-1])
        for c in a["charts"]:
            rgb = neutral_rgb(im, c)
            assert rgb.shape == (6, 3) and np.isfinite(rgb).all()
            L = rgb.mean(1)
            assert np.all(np.diff(L) < 0.02) and L[0] - L[-1] > 0.2, (a["images"], c["name"], L)


def test_the_scene_annotation_lines_up_with_its_frames(shared_data):
    """Each annotated frame has the annotation's size, and its classes describe the image:
    in every frame that shows water, the water is the bluest class (blue's share of the mean
    colour; measured 0.49-0.63 against <= 0.52 for any other) and the smoothest (mean 9 x 9
    standard deviation of the grey level; measured <= 0.015 against >= 0.0085)."""
    import cv2

    from reefscout.experiments.scene_labels import (
        scene_annotations,
        scene_classes,
        scene_image,
        scene_mask,
    )

    water = scene_classes().index("water")
    for fid, a in scene_annotations().items():
        img, mask = scene_image(shared_data, a), scene_mask(a)
        assert mask.shape == img.shape[:2], fid
        if not (mask == water).any():
            continue
        g = img.mean(-1)
        mu = cv2.blur(g, (9, 9))
        sd = np.sqrt(np.maximum(cv2.blur(g * g, (9, 9)) - mu * mu, 0))
        blue = {c: img[mask == c][:, 2].mean() / img[mask == c].mean()
                for c in np.unique(mask)}
        smooth = {c: sd[mask == c].mean() for c in np.unique(mask)}
        assert max(blue, key=blue.get) == water, (fid, blue)
        assert min(smooth, key=smooth.get) == water, (fid, smooth)


@pytest.mark.slow
def test_the_topic_model_beats_colour_kmeans_and_lda_on_the_held_out_real_scenes(shared_data):
    """Issue #26's target on our held-out hand-labelled real scenes (five frames, sampler
    seeds 0-2, ``map segment``'s protocol): the topic model's mean AMI above both baselines'
    (measured 0.429 against 0.345 and 0.351; the paired 95 % interval over frames
    +0.030..+0.138 against k-means).  A change of the default words that loses to a colour
    clustering on real photos fails here."""
    from reefscout.experiments.scene_labels import scene_annotations, scene_image, scene_mask
    from reefscout.experiments.segment import segment_image

    scores = {"topic model": [], "k-means (CIELAB)": [], "LDA": []}
    for a in scene_annotations("heldout").values():
        img, mask = scene_image(shared_data, a), scene_mask(a)
        rows = [segment_image(img, mask, seed=s).ami for s in range(3)]
        for m in scores:
            scores[m].append(np.mean([r[m] for r in rows]))
    mean = {m: float(np.mean(v)) for m, v in scores.items()}
    assert mean["topic model"] > mean["k-means (CIELAB)"], mean
    assert mean["topic model"] > mean["LDA"], mean
