"""``map segment``: the protocol's pixel maps and scores, against recomputation and a photo
whose classes are two flat colours (k-means on cell colour must find them)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.errors import ConfigError, DTypeError, InputError, ShapeError, ValueRangeError
from reefscout.experiments.segment import segment_image
from reefscout.semantics import TopicModelConfig
from reefscout.semantics.metrics import ami


def _two_colour_photo(rng, h=240, w=320):
    """Left: sand-coloured noise; right: purple noise; the mask says which."""
    img = np.empty((h, w, 3), np.float32)
    img[:, : w // 2] = (0.75, 0.65, 0.45)
    img[:, w // 2:] = (0.45, 0.25, 0.55)
    img += rng.normal(0, 0.03, img.shape).astype(np.float32)
    mask = np.zeros((h, w), np.int32)
    mask[:, w // 2:] = 1
    return np.clip(img, 0, 1), mask


def test_scores_are_the_ami_of_the_maps_returned_and_colour_finds_two_colours(rng):
    img, mask = _two_colour_photo(rng)
    res = segment_image(img, mask, seed=0, width=160)
    assert res.topics.shape == res.kmeans.shape == res.lda.shape == res.mask.shape
    assert res.image.shape[1] == 160
    for name, pred in (("topic model", res.topics), ("k-means (CIELAB)", res.kmeans),
                       ("LDA", res.lda)):
        ok = pred >= 0
        assert ok.mean() > 0.95  # every pixel of the flat-floor view lands in a cell
        assert res.ami[name] == pytest.approx(ami(res.mask[ok], pred[ok]))
    # cells straddling the boundary mix the two colours: k-means is near-perfect, not exact
    assert res.ami["k-means (CIELAB)"] > 0.8
    assert segment_image(img, None, width=160, cell_m=0.24, lda=False).ami["topic model"] is None


def test_the_topic_model_config_given_is_the_one_that_maps(rng):
    """``gamma = 0`` never opens a second topic (Eq. of TopicModelConfig): one topic in the
    map, so the baselines get the protocol's floor of two clusters."""
    img, mask = _two_colour_photo(rng)
    one = segment_image(img, mask, seed=0, width=160, config=TopicModelConfig(gamma=0.0),
                        lda=False)
    assert one.n_topics == 1 and set(np.unique(one.topics)) <= {-1, 0}
    assert one.ami["topic model"] == pytest.approx(0.0, abs=1e-9)
    assert len(np.unique(one.kmeans[one.kmeans >= 0])) == 2


def test_an_8_bit_photo_is_the_same_photo_and_bad_inputs_are_refused_by_name(rng):
    img, mask = _two_colour_photo(rng)
    q = np.round(img * 255).astype(np.uint8)
    a = segment_image(q, mask, seed=0, width=160, lda=False)  # LDA: 90 % of the time
    b = segment_image(q.astype(np.float32) / 255, mask, seed=0, width=160, lda=False)
    assert np.array_equal(a.topics, b.topics) and a.ami == b.ami
    assert a.lda is None and a.ami["LDA"] is None and a.ami["k-means (CIELAB)"] > 0.8
    # a mask at half the photo's size is the same labels, resized
    half = segment_image(img, mask[::2, ::2], seed=0, width=160, lda=False)
    assert half.ami["k-means (CIELAB)"] > 0.8
    bad = [((np.where(rng.random(img.shape) < 0.01, np.nan, img), mask), {}, ValueRangeError,
            "NaN"),
           ((img, mask.T), {}, ShapeError, "aspect"),
           ((img, mask[:, :100]), {}, ShapeError, "aspect"),
           ((img, mask.astype(float)), {}, DTypeError, "integer class"),
           ((img, np.dstack([mask] * 3)), {}, ShapeError, "(H, W) class"),
           ((img, mask[:0]), {}, ShapeError, "non-empty"),
           ((img, mask), {"width": 0}, ConfigError, "width"),
           ((img, mask), {"hfov_deg": 180}, ConfigError, "hfov_deg"),
           ((img, mask), {"cell_m": float("nan")}, ConfigError, "cell_m"),
           ((img, mask), {"sweeps": -1}, ConfigError, "sweeps")]
    for args, kw, err, text in bad:
        with pytest.raises(err, match=re.escape(text)):
            segment_image(*args, **({"width": 160} | kw))


def test_map_segment_refuses_a_mask_of_another_shape_before_segmenting(tmp_path, rng,
                                                                       monkeypatch):
    import reefscout.experiments.segment as seg

    img, mask = _two_colour_photo(rng)
    for name in ("a", "b"):
        cv2.imwrite(str(tmp_path / f"{name}.png"), (img[..., ::-1] * 255).astype(np.uint8))
    (tmp_path / "m").mkdir()
    cv2.imwrite(str(tmp_path / "m" / "a_label.png"), mask.astype(np.uint8))
    cv2.imwrite(str(tmp_path / "m" / "b_label.png"), mask.T.astype(np.uint8))  # rotated
    calls = []
    monkeypatch.setattr(seg, "segment_image", lambda *a, **k: calls.append(a))
    res = CliRunner().invoke(app, ["map", "segment", str(tmp_path / "a.png"),
                                   str(tmp_path / "b.png"), "--labels", str(tmp_path / "m"),
                                   "-o", str(tmp_path / "out")])
    assert isinstance(res.exception, ShapeError)
    assert "b_label.png of b.png" in str(res.exception) and "240 x 320" in str(res.exception)
    assert calls == [] and not (tmp_path / "out").exists()


def test_map_segment_command_pairs_masks_by_name(tmp_path, rng):
    img, mask = _two_colour_photo(rng)
    cv2.imwrite(str(tmp_path / "a.png"), (img[..., ::-1] * 255).astype(np.uint8))
    cv2.imwrite(str(tmp_path / "b.png"), (img[:, ::-1, ::-1] * 255).astype(np.uint8))
    (tmp_path / "m").mkdir()
    cv2.imwrite(str(tmp_path / "m" / "a_label.png"), mask.astype(np.uint8))
    runner = CliRunner()
    res = runner.invoke(app, ["map", "segment", str(tmp_path / "a.png"), str(tmp_path / "b.png"),
                              "--labels", str(tmp_path / "m"), "--width", "120",
                              "--cell-m", "0.24", "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    table = (tmp_path / "out" / "table.md").read_text()
    assert "a.png" in table and "b.png" in table and "Mean AMI over 1 labelled" in table
    assert (tmp_path / "out" / "figures" / "a_overlay.png").stat().st_size > 1000
    cv2.imwrite(str(tmp_path / "m" / "c_label.png"), mask.astype(np.uint8))
    res = runner.invoke(app, ["map", "segment", str(tmp_path / "a.png"), "--labels",
                              str(tmp_path / "m"), "-o", str(tmp_path / "o2")])
    assert isinstance(res.exception, InputError) and "c_label.png" in str(res.exception)


def test_map_segment_takes_photos_and_masks_from_one_folder(tmp_path, rng):
    """Photos and their masks side by side (``map segment ph/ --labels ph/``, or a photo
    given with its own folder as --labels): each file is a photo or a mask by the label word
    in its name.  Before, the photo matched itself as a mask ("plot.png and plot_label.png
    both match the name 'plot'")."""
    from reefscout.io.pairing import split_masks

    img, mask = _two_colour_photo(rng)
    ph = tmp_path / "ph"
    ph.mkdir()
    cv2.imwrite(str(ph / "a.png"), (img[..., ::-1] * 255).astype(np.uint8))
    cv2.imwrite(str(ph / "a_label.png"), mask.astype(np.uint8))
    cv2.imwrite(str(ph / "mask_b.png"), mask.astype(np.uint8))
    files = sorted(ph.iterdir())
    assert split_masks(files, files) == ([ph / "a.png"], [ph / "a_label.png", ph / "mask_b.png"])
    # a file given in one list only stays there, whatever its name
    assert split_masks([ph / "a_label.png"], [ph / "a.png"]) == ([ph / "a_label.png"],
                                                                 [ph / "a.png"])
    (ph / "mask_b.png").unlink()  # a mask without its photo is refused (the test above)
    runner = CliRunner()
    for photos in ([str(ph / "a.png")], [str(ph)]):
        out = tmp_path / f"out{len(photos[0])}"
        res = runner.invoke(app, ["map", "segment", *photos, "--labels", str(ph), "--width",
                                  "120", "--cell-m", "0.24", "--no-lda", "-o", str(out)])
        assert res.exit_code == 0, res.output
        table = (out / "table.md").read_text()
        assert "Mean AMI over 1 labelled" in table and "a_label.png" not in table
        assert "| - |" in table  # LDA not run: a dash, not "None"
    res = runner.invoke(app, ["map", "segment", str(ph / "a_label.png"), "--labels", str(ph),
                              "-o", str(tmp_path / "o3")])
    assert isinstance(res.exception, InputError) and "label mask" in str(res.exception)


def test_scene_masks_paint_their_polygons_in_order_over_the_fill():
    """The hand annotation's masks: the frame's size, the fill where no polygon is, each
    polygon's class inside it (later polygons over earlier), and the two splits disjoint
    and fixed (five held-out frames, three for development)."""
    from matplotlib.path import Path

    from reefscout.experiments.scene_labels import scene_annotations, scene_classes, scene_mask

    names = scene_classes()
    ann = scene_annotations()
    assert sorted(scene_annotations("heldout")) == ["fl0000", "fl0006", "fl0010", "st3374",
                                                    "st4856"]
    assert sorted(scene_annotations("dev")) == ["fl0002", "fl0008", "st3390"]
    with pytest.raises(InputError, match="split"):
        scene_annotations("test")
    for fid, a in ann.items():
        m = scene_mask(a)
        assert m.shape == (a["size"][1], a["size"][0]), fid
        # an independent rasteriser: matplotlib's point-in-polygon at each pixel centre
        yy, xx = np.mgrid[: m.shape[0], : m.shape[1]]
        centres = np.column_stack([xx.ravel(), yy.ravel()])
        painted = np.full(m.size, names.index(a["fill"]))
        for name, pts in a["polygons"]:
            painted[Path(pts).contains_points(centres)] = names.index(name)
        # the two rasterisers differ only along edges
        assert (painted.reshape(m.shape) == m).mean() > 0.99, fid
        assert len(np.unique(m)) >= 2, fid


def test_map_segment_takes_folders_of_photos(tmp_path, rng):
    img, _ = _two_colour_photo(rng, 120, 160)
    (tmp_path / "photos").mkdir()
    (tmp_path / "none").mkdir()
    for name in ("b", "a"):
        cv2.imwrite(str(tmp_path / "photos" / f"{name}.png"),
                    (img[..., ::-1] * 255).astype(np.uint8))
    (tmp_path / "photos" / "notes.txt").write_text("not a photo")
    runner = CliRunner()
    res = runner.invoke(app, ["map", "segment", str(tmp_path / "photos"), "--width", "80",
                              "--cell-m", "0.24", "--no-lda", "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["a.png", "b.png"]  # name order, no .txt
    assert '"lda": false' in (tmp_path / "out" / "meta.json").read_text()
    res = runner.invoke(app, ["map", "segment", str(tmp_path / "none"), "-o",
                              str(tmp_path / "o2")])
    assert isinstance(res.exception, InputError) and "no photos" in str(res.exception)


def test_a_mask_of_one_class_is_not_scored(tmp_path, rng):
    """AMI against a constant labelling is 0 / 0 (sklearn calls it 1 for a one-topic map and
    0 for k-means' two clusters): no score, and the command says why."""
    img, mask = _two_colour_photo(rng, 120, 160)
    res = segment_image(img, np.zeros_like(mask), seed=0, width=80, cell_m=0.24)
    assert res.mask is not None and set(res.ami.values()) == {None} and res.lda is not None
    cv2.imwrite(str(tmp_path / "a.png"), (img[..., ::-1] * 255).astype(np.uint8))
    cv2.imwrite(str(tmp_path / "a_label.png"), np.zeros_like(mask, np.uint8))
    out = CliRunner().invoke(app, ["map", "segment", str(tmp_path / "a.png"), "--labels",
                                   str(tmp_path / "a_label.png"), "--width", "80",
                                   "--cell-m", "0.24", "--no-lda", "-o", str(tmp_path / "out")])
    assert out.exit_code == 0, out.output
    assert "has one class" in out.output
    assert "Mean AMI" not in (tmp_path / "out" / "table.md").read_text()
