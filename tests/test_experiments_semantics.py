"""The mapping experiment and `reefscout map build` run end to end (quick mode)."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.experiments.semantics import _margin_notes, growth_fit, run_mapping
from reefscout.io import load_semantic_map


@pytest.mark.slow  # over 10 s: make test-all
def test_mapping_experiment_quick(tmp_path):
    out = run_mapping(tmp_path / "m", quick=True, seed=4)
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["frames"] for r in rows] == ["raw", "raw", "corrected", "corrected"]
    for r in rows:
        assert float(r["ami_topic_model"]) > 0.2  # far above chance (AMI ~ 0)
        assert int(r["n_topics"]) <= 32
    assert (out / "figures" / "ami_and_topics.png").exists()
    assert "more per doubling of the frames" in (out / "table.md").read_text()
    with (out / "curves.csv").open() as fh:
        curves = list(csv.DictReader(fh))
    assert {c["frames_kind"] for c in curves} == {"raw", "corrected"}
    assert all(int(c["topics"]) >= int(c["topics_1pct"]) for c in curves)
    assert json.loads((out / "meta.json").read_text())["seed"] == 4


def test_margin_notes_average_sampler_seeds_per_world():
    """Hand-computed: per-world means (0.5, 0.6, 0.7) vs LDA (0.3, 0.5, 0.4): margin 0.2 with
    paired sd 0.1; spreads 0.1 (both), so the margin is larger.  k-means (0.55, 0.65, 0.75):
    margin -0.05, not larger."""
    tm = {1: (0.6, 0.4), 2: (0.6, 0.6), 3: (0.9, 0.5)}
    lda, km = {1: 0.3, 2: 0.5, 3: 0.4}, {1: 0.55, 2: 0.65, 3: 0.75}
    rows = [{"frames": "raw", "world_seed": w, "ami_topic_model": v, "ami_lda": lda[w],
             "ami_kmeans": km[w]} for w, vs in tm.items() for v in vs]
    notes = _margin_notes(rows, [1, 2, 3])
    assert "raw ami_topic_model: 0.600 +- 0.100" in notes
    assert "margin over lda: 0.200 (paired sd 0.100); larger than the spread over worlds " \
           "(0.100)" in notes
    assert "margin over kmeans: -0.050 (paired sd 0.000); not larger" in notes
    assert "corrected" not in notes


def test_growth_fit_tells_log_from_linear_growth():
    f = np.array([10, 20, 40, 80, 160])
    g = growth_fit(f, 3 + 2 * np.log2(f))  # exactly logarithmic: 2 per doubling
    assert g["per_doubling"] == pytest.approx(2) and g["r2_log"] == pytest.approx(1)
    assert g["r2_linear"] < 0.95
    g = growth_fit(f, 0.1 * f)  # linear growth fits worse in log(frames)
    assert g["r2_linear"] == pytest.approx(1) and g["r2_log"] < g["r2_linear"]


def test_map_build_cli(tmp_path):
    runner = CliRunner()
    assert runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "5", "--out",
                               str(tmp_path / "w"), "--no-previews"]).exit_code == 0
    res = runner.invoke(app, ["map", "build", "--world", str(tmp_path / "w"), "--n-frames", "25",
                              "--out", str(tmp_path / "map")])
    assert res.exit_code == 0, res.output
    smap = load_semantic_map(tmp_path / "map")
    assert smap.truth is not None and smap.observed.mean() > 0.5
    assert (tmp_path / "map.png").exists()
    assert "map_model.npz" in res.output.replace("\n", "")  # the file `fuse maps` needs
    assert (tmp_path / "map_model.npz").exists()
    assert np.all(smap.labels()[~smap.observed] == -1)
    res = runner.invoke(app, ["map", "build", "--out", str(tmp_path / "x")])
    assert res.exit_code != 0
