"""Issue #28's measurement: the robot without labels, and the labels experiment's pairing."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.explore import MissionConfig, run_mission
from reefscout.world import generate_world


class _Unsure:
    """A supervisor who never knows: every answer is None (no update)."""

    def __init__(self):
        self.q = []

    def deliver(self, query):
        self.q.append(query["id"])

    def answers(self, t):
        out, self.q = [(i, None) for i in self.q], []
        return out


def test_the_no_label_robot_flies_as_a_robot_whose_answers_never_come():
    """Queries alone change nothing a robot does: without labels (selector 'none') the path
    is that of an EBRM robot whose supervisor answers every query 'unsure'."""
    world = generate_world("small", 11)
    cfg = MissionConfig(duration_s=600.0, bandwidth_bps=6_600.0)
    none = run_mission(world, MissionConfig(**{**cfg.__dict__, "selector": "none"}),
                       np.random.default_rng(3))
    unsure = run_mission(world, cfg, np.random.default_rng(3), supervisor=_Unsure())
    assert none.queries == [] and len(unsure.queries) > 3
    assert all(q["status"] == "unsure" for q in unsure.queries if "label_s" in q)
    np.testing.assert_array_equal(none.path, unsure.path)
    assert none.found == unsure.found


def test_labels_experiment_pairs_every_arm_with_the_survey_and_the_no_label_robot(tmp_path):
    res = CliRunner().invoke(app, ["mission", "reproduce", "labels", "--worlds", "small",
                                   "--family-seeds", "5,3", "--missions", "2",
                                   "--bandwidths-kbps", "6.6", "--selectors", "ebrm,recent",
                                   "--rewards", "beta", "-o", str(tmp_path)])
    assert res.exit_code == 0, res.output
    folder = tmp_path / "labels-small"
    rows = {r["arm"]: r for r in csv.DictReader((folder / "results.csv").open())}
    assert set(rows) == {"no labels", "ebrm/beta@6.6", "recent/beta@6.6"}
    with (folder / "missions.csv").open() as fh:
        per = list(csv.DictReader(fh))
    assert len(per) == 6 and {int(r["world_seed"]) for r in per} == {5, 6, 7}
    survey = np.array([float(r["survey"]) for r in per])
    for arm, row in rows.items():  # the gain is the per-world mean of the paired gains
        found = np.array([float(r[arm]) for r in per]).reshape(3, 2)
        g = (100 * (found - survey.reshape(3, 2)) / survey.mean()).mean(1)
        assert abs(float(row["gain_pct"]) - g.mean()) < 1e-9
    e = np.array([float(r["ebrm/beta@6.6"]) for r in per]).reshape(3, 2)
    n = np.array([float(r["no labels"]) for r in per]).reshape(3, 2)
    d = (100 * (e - n) / survey.mean()).mean(1)
    assert abs(float(rows["ebrm/beta@6.6"]["vs_no_labels"]) - d.mean()) < 1e-9
    assert abs(float(rows["ebrm/beta@6.6"]["vs_recent"])
               - (float(rows["ebrm/beta@6.6"]["gain_pct"])
                  - float(rows["recent/beta@6.6"]["gain_pct"]))) < 1e-9
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["parameters"]["world_seeds"] == [5, 6, 7] and meta["seed"] == 0


def test_every_arm_flies_the_mission_it_would_fly_alone(tmp_path):
    """Pairing must not leak: an arm's missions in the experiment are exactly run_mission's
    with the mission's seed sequence, whatever arms ran before it on the same world (a
    Generator's spawn() advances a shared SeedSequence)."""
    from reefscout.experiments.labels import Arm, run_labels

    arms = [Arm("none", "beta", 6600.0), Arm("recent", "beta", 6600.0),
            Arm("ebrm", "beta", 6600.0)]
    folder = run_labels(tmp_path / "l", family="small", seeds=(5, 6), missions_per_world=2,
                        arms=arms, mission={"duration_s": 500.0})
    per = list(csv.DictReader((folder / "missions.csv").open()))
    for r in per:
        ws, i = int(r["world_seed"]), int(r["mission"])
        for selector in ("ebrm", "recent"):  # the arms' own model: beta, not the default
            cfg = MissionConfig(duration_s=500.0, bandwidth_bps=6600.0, selector=selector,
                                reward="beta")
            alone = run_mission(generate_world("small", ws), cfg, np.random.default_rng(
                np.random.SeedSequence(0, spawn_key=(ws, i))))
            assert int(r[f"{selector}/beta@6.6"]) == alone.found


def test_a_family_with_its_rich_class_changed(tmp_path):
    """``concentrations`` changes the named classes' target concentrations and keeps the
    others; the experiment flies exactly those worlds; unknown class names and bad values
    are refused before any mission, on the command line too."""
    from reefscout.errors import ConfigError, InputError
    from reefscout.experiments.labels import Arm, family_config, run_labels

    base = {c.name: c.target_concentration for c in family_config("small").classes}
    new = {c.name: c.target_concentration
           for c in family_config("small", concentrations={"reef": 0.05, "rock": 0.3}).classes}
    assert new == {**base, "reef": 0.05, "rock": 0.3}
    with pytest.raises(ConfigError, match="coral"):
        family_config("small", concentrations={"coral": 0.1})
    arms = [Arm("none", "beta", 6600.0), Arm("recent", "beta", 6600.0)]
    folder = run_labels(tmp_path / "l", family="small", seeds=(5, 6), missions_per_world=1,
                        arms=arms, mission={"duration_s": 300.0},
                        concentrations={"reef": 0.05, "rock": 0.3})
    world = generate_world(family_config("small", concentrations={"reef": 0.05, "rock": 0.3}),
                           5)
    r = next(csv.DictReader((folder / "missions.csv").open()))
    alone = run_mission(world, MissionConfig(duration_s=300.0, bandwidth_bps=6600.0,
                                             selector="recent", reward="beta"),
                        np.random.default_rng(np.random.SeedSequence(0, spawn_key=(5, 0))))
    assert int(r["recent/beta@6.6"]) == alone.found
    assert json.loads((folder / "meta.json").read_text())["parameters"]["concentrations"] == {
        "reef": 0.05, "rock": 0.3}
    with pytest.raises(ConfigError, match="coral"):
        run_labels(tmp_path / "x", family="small", seeds=(5, 6), arms=arms,
                   concentrations={"coral": 0.1})
    assert not (tmp_path / "x").exists()
    for bad in ("reef", "reef=2", "reef=x"):
        res = CliRunner().invoke(app, ["mission", "reproduce", "labels", "--worlds", "small",
                                       "--concentrations", bad, "-o", str(tmp_path / "c")])
        assert isinstance(res.exception, InputError), (bad, res.output)
