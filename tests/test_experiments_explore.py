"""Exploration experiments, reports, the demo and the mission CLI on small inputs."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.errors import ConfigError
from reefscout.experiments.explore import TableCell, run_runtime, run_tables

runner = CliRunner()


def test_tables_quick_writes_paired_results(tmp_path):
    cells = [TableCell("small", "knn", "search", "recent", 13_200.0),
             TableCell("small", "oracle", "sample", "diversity", 3_300.0, (0.5, 2.0), (2.9, 2.2))]
    assert cells[1].config().prior == (0.5, 2.0) and cells[0].config().prior == (1.0, 1.0)
    assert cells[1].config().image_targets == (2.9, 2.2) and cells[0].config().image_targets is None
    out = run_tables(tmp_path / "t", cells=cells, missions=3, seed=1, chunk=2, world_seed=5,
                     n_worlds=2)
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and all(int(r["missions"]) == 3 for r in rows)
    assert [r["prior"] for r in rows] == ["Beta(1, 1)", "Beta(0.5, 2)"]
    assert [r["targets_rule"] for r in rows] == ["cell", "image 2.9 x 2.2 m"]
    params = json.loads((out / "meta.json").read_text())["parameters"]
    assert params["world_seed"] == 5 and params["n_worlds"] == 2
    with pytest.raises(ConfigError, match="n_worlds"):
        run_tables(tmp_path / "u", cells=cells, missions=3, n_worlds=4)
    for r in rows:
        inc = 100 * (float(r["targets"]) - float(r["survey_targets"])) / float(r["survey_targets"])
        assert abs(inc - float(r["increase_pct"])) < 1e-6  # mean increase = ratio of means
    assert json.loads((out / "meta.json").read_text())["seed"] == 1
    assert list((out / "figures").glob("*.png"))


def test_runtime_experiment(tmp_path):
    out = run_runtime(tmp_path / "r", repeats=3)
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    models = [r for r in rows if r["kind"] == "reward model"]
    assert all(float(r["ratio"]) > 1 for r in models)  # the beta update is the cheaper one
    assert {r["planner"] for r in rows if r["kind"] == "planner"} == {"hotspot", "greedy"}


def test_mission_run_cli_writes_a_report(tmp_path):
    res = runner.invoke(app, ["mission", "run", "--world", "small", "--duration-s", "300",
                              "--bandwidth-kbps", "6.6", "--out", str(tmp_path / "m")])
    assert res.exit_code == 0, res.output
    log = json.loads((tmp_path / "m" / "log.json").read_text())
    assert log["config"]["bandwidth_bps"] == 6600 and log["queries"]
    assert (tmp_path / "m" / "mission.png").stat().st_size > 10_000
    assert "Query log" in (tmp_path / "m" / "report.md").read_text()
    res = runner.invoke(app, ["mission", "run", "--world", "small", "--duration-s", "300",
                              "--image-targets", "2.9,2.2", "--prior", "1,3",
                              "--out", str(tmp_path / "i")])
    assert res.exit_code == 0, res.output
    cfg = json.loads((tmp_path / "i" / "log.json").read_text())["config"]
    assert cfg["image_targets"] == [2.9, 2.2] and cfg["prior"] == [1.0, 3.0]
    bad = runner.invoke(app, ["mission", "run", "--world", "nowhere", "--out",
                              str(tmp_path / "x")])
    assert bad.exit_code != 0


def test_short_full_pipeline_demo(tmp_path):
    """The demo's pipeline end to end on a short mission: frames are rendered, corrected and
    mapped, queries carry real JPEGs, and the report is written."""
    from reefscout.experiments.demo import run_demo

    s = run_demo(tmp_path / "d", world="small", duration_s=90, bandwidth_kbps=13.2)
    assert s["frames"] > 50 and s["queries"] >= 2 and s["topics"] >= 1
    assert 0 <= s["found"] and np.isfinite(s["ami"])
    for f in ("report.md", "mission.png", "log.json", "meta.json"):
        assert (tmp_path / "d" / f).exists()
