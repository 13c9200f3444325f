"""Exploration experiments, reports, the demo and the mission CLI on small inputs."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.checkpoint import JobStore
from reefscout.cli import app
from reefscout.errors import ConfigError
from reefscout.experiments.explore import (
    PUBLISHED,
    TableCell,
    layout_markdown,
    run_runtime,
    run_tables,
)
from reefscout.explore.config import CAMERA_FOOTPRINT_M, MissionConfig

runner = CliRunner()


def test_tables_quick_writes_paired_results(tmp_path):
    cells = [TableCell("small", "knn", "search", "recent", 13_200.0, image_targets=None,
                       reward="beta"),
             TableCell("small", "oracle", "sample", "diversity", 3_300.0, (0.5, 2.0), (2.9, 2.2),
                       reward="beta")]
    assert cells[1].config().prior == (0.5, 2.0) and cells[0].config().prior == (1.0, 1.0)
    assert cells[1].config().image_targets == (2.9, 2.2) and cells[0].config().image_targets is None
    assert TableCell("small", "knn", "search", "recent", 1.0).image_targets == \
        MissionConfig().image_targets  # the image rule by default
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
    # over several worlds the interval is over the worlds' mean increases
    with (out / "missions.csv").open() as fh:
        per = list(csv.DictReader(fh))
    assert len(per) == 6 and [int(m["world_seed"]) for m in per[:3]] == [5, 5, 6]
    for r, ms in zip(rows, (per[:3], per[3:]), strict=True):
        inc = np.array([float(m["increase_pct"]) for m in ms])
        assert inc.mean() == pytest.approx(float(r["increase_pct"]))
        worlds = [inc[:2].mean(), inc[2]]
        half = 1.959964 * np.std(worlds, ddof=1) / np.sqrt(2)
        assert float(r["hi"]) - float(r["increase_pct"]) == pytest.approx(half)
    assert json.loads((out / "meta.json").read_text())["seed"] == 1
    assert list((out / "figures").glob("*.png"))
    layout = (out / "layout.md").read_text()  # the thesis' layout: a row per selector
    assert "| Adaptive Search | Most Recent Obs. |" in layout and "| KNN 13.2 |" in layout


def test_tables_resume_from_their_checkpoint_and_extend(tmp_path):
    """A run with more missions flies only the chunks missing from ``jobs.sqlite``, and its
    missions are those of a run from scratch; results of other code are refused.  The
    chunks run in this process (the process backend is the same ``run_jobs`` call, tested in
    tests/test_parallel.py)."""
    cells = [TableCell("small", "knn", "search", "recent", 13_200.0),
             TableCell("small", "oracle", "search", "ebrm", 3_300.0)]
    kw = dict(seed=3, chunk=1, backend="serial")

    def missions(folder):
        with (folder / "missions.csv").open() as fh:
            return [(r["selector"], r["mission_index"], r["targets"], r["survey_targets"],
                     r["queries"]) for r in csv.DictReader(fh)]

    said = []
    first = missions(run_tables(tmp_path / "a", cells=cells, missions=2, **kw))
    out = run_tables(tmp_path / "a", cells=cells, missions=3, progress=said.append, **kw)
    assert said[0] == "missions: 4/6 chunks"  # the first two missions of each cell were kept
    assert said[-1] == "missions: 6/6 chunks"
    scratch = run_tables(tmp_path / "b", cells=cells, missions=3, **kw)
    assert missions(out) == missions(scratch)
    assert len(missions(out)) == 6
    with (out / "results.csv").open() as fh:
        assert [int(r["missions"]) for r in csv.DictReader(fh)] == [3, 3]
    JobStore(tmp_path / "c" / "jobs.sqlite", fingerprint="0" * 64).close()
    with pytest.raises(ConfigError, match="other reefscout code"):
        run_tables(tmp_path / "c", cells=cells[:1], missions=2, **kw)
    again = run_tables(tmp_path / "c", cells=cells[:1], missions=2, fresh=True, **kw)
    assert missions(again) == [m for m in first if m[0] == "recent"]
    assert [m for m in missions(scratch) if int(m[1]) < 2] == first


def test_published_tables_and_their_layout():
    """Every cell of Tables 6.1-6.2 (2 sites x 2 predictors x 3 missions x (3 selectors x 5
    bandwidths + Every Obs.)), with the numbers the issue quotes from Table 6.2."""
    assert len(PUBLISHED) == 2 * 2 * 3 * 16
    key = ("tektite", "knn", "search")
    assert PUBLISHED[(*key, "ebrm", 13_200.0)] == 52.6
    assert [PUBLISHED[(*key, s, bw)] for s in ("ebrm", "recent", "diversity")
            for bw in (1_650.0, 825.0)] == [43.2, 37.7, 35.3, 26.7, 24.1, 21.6]
    rows = [dict(world="w", predictor=p, mission="Adaptive Search", selector=s, kbps=k,
                 increase_pct=v, published=pub)
            for p, s, k, v, pub in (("KNN", "EBRM", 13.2, 10.04, 52.6),
                                    ("KNN", "Every Obs.", 396, 20.0, ""),
                                    ("Oracle", "EBRM", 0.825, -1.25, ""))]
    lines = layout_markdown(rows).splitlines()
    assert lines[2] == ("| mission | selector | Oracle 396 | Oracle 13.2 | Oracle 0.825 | "
                        "KNN 396 | KNN 13.2 | KNN 0.825 |")
    assert lines[4] == "| Adaptive Search | Every Obs. |  |  |  | 20.0 |  |  |"
    assert lines[5] == "| Adaptive Search | EBRM |  |  | -1.2 |  | 10.0 (52.6) |  |"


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
    # the log holds the mission over time: finds, path with times, for both robots
    for who in ("", "survey_"):
        t = np.array(log[f"{who}path"]["t_s"])
        cells = np.array(log[f"{who}path"]["cells"])
        assert cells.shape == (len(t), 2) and np.all(np.diff(t) > 0) and t[-1] <= 300
        assert np.all(np.abs(np.diff(cells, axis=0)) <= 1)  # 8-connected steps
        found = log[f"{who}found_t_s"]
        assert len(found) == log[f"{who}found"] and found == sorted(found)
    assert (tmp_path / "m" / "mission.png").stat().st_size > 10_000
    assert "Query log" in (tmp_path / "m" / "report.md").read_text()
    res = runner.invoke(app, ["mission", "run", "--world", "small", "--duration-s", "300",
                              "--image-targets", "2.9,2.2", "--reward", "beta", "--prior", "1,3",
                              "--out", str(tmp_path / "i")])
    assert res.exit_code == 0, res.output
    cfg = json.loads((tmp_path / "i" / "log.json").read_text())["config"]
    assert cfg["image_targets"] == [2.9, 2.2] and cfg["prior"] == [1.0, 3.0]
    bad = runner.invoke(app, ["mission", "run", "--world", "nowhere", "--out",
                              str(tmp_path / "x")])
    assert bad.exit_code != 0


def test_mission_run_flies_on_a_map_from_map_build(tmp_path):
    """`mission run --semantic-map` flies on the built map's topics (the reward model has one
    belief per topic, not per habitat class); cells the map never saw are filled in with
    mixtures of the cells it did; a map on another grid is refused by name."""
    from reefscout.errors import ShapeError
    from reefscout.explore.sources import load_mission_map
    from reefscout.grid import GridSpec
    from reefscout.io.maps import load_semantic_map, save_semantic_map
    from reefscout.semantic_map import SemanticMap
    from reefscout.world.files import load_world

    assert runner.invoke(app, ["world", "generate", "--preset", "small", "--seed", "5", "--out",
                               str(tmp_path / "w"), "--no-previews"]).exit_code == 0
    res = runner.invoke(app, ["map", "build", "--world", str(tmp_path / "w"), "--n-frames", "12",
                              "--out", str(tmp_path / "map")])
    assert res.exit_code == 0, res.output
    world, smap = load_world(tmp_path / "w"), load_semantic_map(tmp_path / "map")
    Z, filled = load_mission_map(tmp_path / "map", world)
    obs = smap.observed
    assert 0 < filled == pytest.approx(1 - obs.mean())
    np.testing.assert_array_equal(Z[obs], smap.topic_probs[obs])
    np.testing.assert_allclose(Z[~obs].sum(-1), 1, atol=1e-6)  # mixtures of seen cells
    k = smap.topic_probs.shape[-1]
    assert k != world.n_classes

    res = runner.invoke(app, ["mission", "run", "--world", str(tmp_path / "w"), "--duration-s",
                              "200", "--semantic-map", str(tmp_path / "map"), "--out",
                              str(tmp_path / "m")])
    assert res.exit_code == 0, res.output
    log = json.loads((tmp_path / "m" / "log.json").read_text())
    assert len(log["model"]["alpha"]) == k
    meta = json.loads((tmp_path / "m" / "meta.json").read_text())
    assert meta["parameters"]["semantic_map"] == str(tmp_path / "map")
    res = runner.invoke(app, ["fleet", "run", "--world", str(tmp_path / "w"), "--robots", "2",
                              "--duration-s", "200", "--semantic-map", str(tmp_path / "map"),
                              "--out", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "f" / "meta.json").read_text())
    assert meta["parameters"]["semantic_map"] == str(tmp_path / "map")

    other = GridSpec((world.grid.rows + 1, world.grid.cols), world.grid.cell_m)
    P = np.zeros((*other.shape, 3), np.float32)
    P[..., 0] = 1
    save_semantic_map(tmp_path / "other", SemanticMap(other, P, np.ones(other.shape, bool)))
    res = runner.invoke(app, ["mission", "run", "--world", str(tmp_path / "w"),
                              "--semantic-map", str(tmp_path / "other"), "--out",
                              str(tmp_path / "x")])
    assert isinstance(res.exception, ShapeError) and "map build --world" in str(res.exception)


def test_short_full_pipeline_demo(tmp_path):
    """The demo's pipeline end to end on a short mission: frames are rendered, corrected and
    mapped, queries carry real JPEGs, and the report is written."""
    from reefscout.experiments.demo import run_demo

    s = run_demo(tmp_path / "d", world="small", duration_s=90, bandwidth_kbps=13.2)
    assert s["frames"] > 50 and s["queries"] >= 2 and s["topics"] >= 1
    assert 0 <= s["found"] and np.isfinite(s["ami"])
    for f in ("report.md", "mission.png", "log.json", "meta.json"):
        assert (tmp_path / "d" / f).exists()


@pytest.mark.slow  # an end-to-end reproduction over 10 s: make test-all
def test_pipeline_missions_are_paired_by_seed_and_summarised_from_their_rows(tmp_path):
    """``mission reproduce pipeline``: every source flies each seed beside the same survey;
    the ground-truth source is the plain mission of that seed; the table's mean gain and
    interval are those of the per-mission rows."""
    from reefscout.experiments.pipeline_missions import run_pipeline_missions
    from reefscout.explore.mission import MissionConfig
    from reefscout.explore.simulate import run_mission, survey_baseline
    from reefscout.world.reef import generate_world

    out = run_pipeline_missions(tmp_path / "p", seeds=3, first_seed=4, world="small",
                                world_seed=3, duration_s=90, bandwidth_kbps=13.2,
                                sources=("pipeline-raw", "truth"))
    with (out / "missions.csv").open() as fh:
        per = list(csv.DictReader(fh))
    with (out / "results.csv").open() as fh:
        rows = {r["source"]: r for r in csv.DictReader(fh)}
    assert sorted({int(r["seed"]) for r in per}) == [4, 5, 6] and set(rows) == {"pipeline-raw",
                                                                                 "truth"}
    world = generate_world("small", 3)
    cfg = MissionConfig(duration_s=90, bandwidth_bps=13_200.0)
    for s in (4, 5, 6):
        mine = {r["source"]: r for r in per if int(r["seed"]) == s}
        assert mine["truth"]["survey_found"] == mine["pipeline-raw"]["survey_found"]
        assert int(mine["truth"]["survey_found"]) == survey_baseline(
            world, cfg, np.random.default_rng(s)).found
        assert int(mine["truth"]["found"]) == run_mission(world, cfg,
                                                          np.random.default_rng(s)).found
        assert 0 <= float(mine["pipeline-raw"]["map_ami"]) <= 1
    survey = np.array([float(r["survey_found"]) for r in per if r["source"] == "truth"])
    for src, r in rows.items():
        found = np.array([float(p["found"]) for p in per if p["source"] == src])
        gain = 100 * (found - survey) / survey.mean()
        half = 1.959964 * gain.std(ddof=1) / np.sqrt(3)
        assert float(r["increase_pct"]) == pytest.approx(gain.mean())
        assert float(r["lo"]) == pytest.approx(gain.mean() - half)
        assert int(r["better_than_survey"]) == int((gain > 0).sum())
    assert "pipeline-raw - truth" in (out / "table.md").read_text()
    assert (out / "figures" / "gains.png").exists()
    with pytest.raises(ConfigError, match="seeds"):
        run_pipeline_missions(tmp_path / "q", seeds=1)
    with pytest.raises(ConfigError, match="sources"):
        run_pipeline_missions(tmp_path / "q", seeds=2, sources=("lidar",))


def test_mission_reproduce_cli_checks_its_worlds_and_bandwidths(tmp_path):
    from reefscout.errors import InputError
    from reefscout.explore.mission import MissionConfig
    from reefscout.explore.simulate import run_mission
    from reefscout.world.reef import generate_world

    res = runner.invoke(app, ["mission", "reproduce", "pipeline", "--worlds", "small",
                              "--missions", "2", "--sources", "truth", "--bandwidths-kbps",
                              "6.6", "--soft", "--map-colour", "current", "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output
    params = json.loads((tmp_path / "pipeline" / "meta.json").read_text())["parameters"]
    assert params["world"] == "small" and params["bandwidth_kbps"] == 6.6
    assert params["sources"] == ["truth"] and params["seeds"] == 2
    assert params["pipeline"] == {"hard": False, "map_colour": "current"}
    assert params["mission"] == {"reward": "beta", "prior": [1, 1], "image_features": False,
                                 "image_targets": list(CAMERA_FOOTPRINT_M)}
    # the prior reaches the missions: the truth source flies exactly run_mission's mission
    res = runner.invoke(app, ["mission", "reproduce", "pipeline", "--worlds", "small",
                              "--missions", "2", "--sources", "truth", "--reward", "beta",
                              "--prior", "1,9",
                              "--bandwidths-kbps", "6.6", "-o", str(tmp_path / "p")])
    assert res.exit_code == 0, res.output
    folder = tmp_path / "p" / "pipeline"
    assert json.loads((folder / "meta.json").read_text())["parameters"]["mission"] == {
        "reward": "beta", "prior": [1, 9], "image_features": False,
        "image_targets": list(CAMERA_FOOTPRINT_M)}
    with (folder / "missions.csv").open() as fh:
        found = [int(r["found"]) for r in csv.DictReader(fh)]
    world = generate_world("small", 2023)
    assert found == [run_mission(world, MissionConfig.thesis(bandwidth_bps=6_600.0,
                                                             prior=(1.0, 9.0)),
                                 np.random.default_rng(s)).found for s in (0, 1)]
    for args, match in ((["--bandwidths-kbps", "3.3,1.65"], "exactly one"),
                        (["--worlds", "booby,tektite"], "exactly one"),
                        (["--sources", "sonar"], "sources"),
                        (["--n-worlds", "4"], "--n-worlds is not read by `mission "
                                                  "reproduce pipeline`"),
                        (["--map-colour", "latest"], "--map-colour")):
        bad = runner.invoke(app, ["mission", "reproduce", "pipeline", "--missions", "2",
                                  "-o", str(tmp_path / "x"), *args])
        assert isinstance(bad.exception, InputError) and match in str(bad.exception)
    # an option another target reads is refused, not ignored (--textures real was flown as
    # procedural tables); --missions 0 is refused, not read as the default 1500
    for what, args, match in (("tables", ["--textures", "real"], "--textures is not read"),
                              ("runtime", ["--missions", "2", "--fresh"],
                               "--fresh, --missions are not read"),
                              ("labels", ["--reward", "beta"], "--reward is not read")):
        bad = runner.invoke(app, ["mission", "reproduce", what, "-o", str(tmp_path / "t"),
                                  *args])
        assert isinstance(bad.exception, InputError), (what, bad.output)
        assert match in str(bad.exception)
    # every option belongs to some target, so none escapes the check
    import typer.main

    from reefscout.cli.mission import _ALL_REPRODUCE_OPTIONS

    cmd = typer.main.get_command(app).commands["mission"].commands["reproduce"]
    assert {p.name for p in cmd.params} - {"what"} == _ALL_REPRODUCE_OPTIONS
    bad = runner.invoke(app, ["mission", "reproduce", "tables", "--missions", "0",
                              "-o", str(tmp_path / "t")])
    assert bad.exit_code == 2 and "--missions" in bad.output
    for kbps in ("3.3,x", "0", "-1.65", "nan"):
        bad = runner.invoke(app, ["mission", "reproduce", "tables", "--missions", "2",
                                  "--bandwidths-kbps", kbps, "-o", str(tmp_path / "t")])
        assert isinstance(bad.exception, InputError) and "bandwidths" in str(bad.exception)
    assert not (tmp_path / "t").exists()


def test_mean_half_is_the_normal_95_interval_and_written_rows_round_trip(tmp_path):
    from scipy import stats

    from reefscout.experiments.output import ExperimentOutput, mean_half

    x = np.random.default_rng(0).normal(3.0, 2.0, 50)
    m, h = mean_half(x)
    assert m == pytest.approx(x.mean()) and h == pytest.approx(stats.norm.ppf(0.975)
                                                                * stats.sem(x))
    assert np.isnan(mean_half([1.0])[1])
    exp = ExperimentOutput(tmp_path / "o", "t", 0, {})
    path = exp.write_rows("r.csv", [{"a": 1, "b": 2.5}, {"a": 3, "b": 4.0}], ["a"])
    with path.open() as fh:
        assert list(csv.DictReader(fh)) == [{"a": "1"}, {"a": "3"}]


def test_results_are_stamped_with_the_code_that_started_them(tmp_path, monkeypatch):
    """meta.json keeps the revision and source hash of the run's start: a checkout committed
    to during a long run must not stamp the results with code that did not make them."""
    import reefscout.runinfo as runinfo
    from reefscout.experiments.output import ExperimentOutput

    monkeypatch.setattr(runinfo, "git_revision", lambda: "a" * 40)
    monkeypatch.setattr(runinfo, "source_fingerprint", lambda: "b" * 64)
    exp = ExperimentOutput(tmp_path / "e", "x", 1, {"p": 1})
    monkeypatch.setattr(runinfo, "git_revision", lambda: "c" * 40)
    monkeypatch.setattr(runinfo, "source_fingerprint", lambda: "d" * 64)
    exp.add(a=1)
    exp.save("t")
    meta = json.loads((tmp_path / "e" / "meta.json").read_text())
    assert (meta["git_revision"], meta["source_sha256"]) == ("a" * 40, "b" * 64)
    assert meta["status"] == "complete" and "finished_utc" in meta


def test_mission_report_names_the_classes_it_flew_on():
    """The report's legends and reward bars say what a class is: the world's habitat names
    where the mission flew on them, ``topic i`` on a learned map (they were bare indices)."""
    from reefscout.experiments.mission_report import _class_names
    from reefscout.world import generate_world

    w = generate_world("small", 1)
    k = len(w.class_names)
    assert _class_names(w, None, k) == list(w.class_names)
    learned = np.zeros((*w.grid.shape, k + 2))
    assert _class_names(w, learned, k + 2) == [f"topic {i}" for i in range(k + 2)]
