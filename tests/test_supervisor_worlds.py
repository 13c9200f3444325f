"""The supervisor with the user's own world folders: offered by name, flown as saved, resumed
from the folder after a restart, and refused clearly when missing or broken."""

import shutil
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.errors import InputError
from reefscout.supervisor.app import NewMission, Supervisor, UnknownWorldError, create_app
from reefscout.world import save_world
from reefscout.world.reef import PRESETS, generate_world, preset

from .test_supervisor import TOKEN, get, needs_chromium, supervisor_page


@pytest.fixture(scope="module")
def lagoon(tmp_path_factory):
    """A 9 x 7 m world no preset has (18 x 14 cells), saved as `world generate` saves it."""
    world = generate_world(preset("small").replace(name="lagoon", width_m=9.0, height_m=7.0), 4)
    folder = tmp_path_factory.mktemp("worlds") / "lagoon"
    save_world(world, folder)
    return world, folder


def _wait(pred, timeout=30):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_a_world_folder_is_offered_by_name_and_flown_as_saved(tmp_path, lagoon):
    from fastapi.testclient import TestClient

    world, folder = lagoon
    sup = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=200, images=False)
    try:
        assert sup.add_world(folder) == "lagoon"
        c = TestClient(create_app(sup), headers={"Authorization": f"Bearer {TOKEN}"})
        assert c.get("/api/worlds").json() == [*PRESETS, "lagoon"]
        r = c.post("/api/missions", json={"world": "lagoon", "duration_s": 300},
                   headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 201
        mid = r.json()["id"]
        lm = sup.live[mid]
        assert lm.world.grid.shape == world.grid.shape == (14, 18)
        np.testing.assert_array_equal(lm.world.cell_labels, world.cell_labels)
        np.testing.assert_array_equal(lm.world.targets, world.targets)
        assert lm.mission is not None  # built: the state is no longer the "starting" one
        assert c.get(f"/api/missions/{mid}/state").json()["grid"] == [14, 18]
        assert _wait(lambda: lm.mission.t > 0)
        r = c.post("/api/missions", json={"world": "atlantis"},
                   headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 422 and "atlantis" in r.text and "lagoon" in r.text
        with pytest.raises(UnknownWorldError, match="atlantis"):
            sup.create(NewMission(world="atlantis"))
    finally:
        sup.shutdown()


def test_a_restart_resumes_from_the_folder_and_a_lost_folder_loses_no_mission(tmp_path, lagoon):
    world, src = lagoon
    folder = tmp_path / "mine"
    shutil.copytree(src, folder)
    db = tmp_path / "s.sqlite"
    a = Supervisor(db, token=TOKEN, speed=200, images=False)
    mid = a.create(NewMission(world=a.add_world(folder), duration_s=600))
    other = a.create(NewMission(world="small", duration_s=600))
    assert _wait(lambda: a.live[mid].mission.t > 30)
    a.shutdown()

    b = Supervisor(db, token=TOKEN, speed=200, images=False)  # no add_world this time
    try:
        assert sorted(b.resume()) == sorted([mid, other])
        np.testing.assert_array_equal(b.live[mid].world.cell_labels, world.cell_labels)
    finally:
        b.shutdown()

    shutil.rmtree(folder)
    c = Supervisor(db, token=TOKEN, speed=200, images=False)
    try:
        assert c.resume() == [other]  # the other mission still starts
        assert mid in c.not_resumed and str(folder) in c.not_resumed[mid]
        row = c.store.mission(mid)
        assert row["status"] == "running" and row["sim_t"] > 30  # kept, to resume later
    finally:
        c.shutdown()


def test_broken_or_clashing_world_folders_are_refused(tmp_path, lagoon):
    _, src = lagoon
    sup = Supervisor(tmp_path / "s.sqlite", token=TOKEN, images=False)
    try:
        with pytest.raises(InputError, match="does not exist"):
            sup.add_world(tmp_path / "nowhere")
        broken = tmp_path / "broken"
        shutil.copytree(src, broken)
        (broken / "world.npz").write_bytes(b"not a zip")
        with pytest.raises(InputError):
            sup.add_world(broken)
        with pytest.raises(InputError, match="preset"):
            sup.add_world(src, "booby")
        assert sup.worlds == {}
    finally:
        sup.shutdown()


def test_serve_refuses_a_missing_world_before_creating_a_database(tmp_path):
    from reefscout.cli import app

    db = tmp_path / "s.sqlite"
    r = CliRunner().invoke(app, ["serve", "--db", str(db), "--world", str(tmp_path / "atlantis")])
    assert isinstance(r.exception, InputError) and "neither a preset" in str(r.exception)
    assert not db.exists()


@needs_chromium
def test_the_page_starts_a_fleet_on_a_world_folder(tmp_path, lagoon):
    """The page's new-mission form offers the server's worlds; starting a fleet of two on the
    world folder shows it, and the server flies it on that folder."""

    _, folder = lagoon
    with supervisor_page(tmp_path / "s.sqlite", "--world", str(folder),
                         "--no-new-mission") as (srv, page):
        page.wait_for_function("document.querySelectorAll('#nm-world option').length >= 4",
                               timeout=30_000)
        assert page.eval_on_selector_all("#nm-world option", "os => os.map(o => o.value)") \
            == [*PRESETS, "lagoon"]
        page.click("#new-mission summary")
        page.select_option("#nm-world", "lagoon")
        page.fill("#nm-robots", "2")
        page.click("#nm-start")
        page.wait_for_function("document.getElementById('robots').textContent.includes("
                               "'2 robots')", timeout=60_000)
        (m,) = get(f"{srv.url}/api/missions").json()
        assert (m["world"], m["robots"]) == ("lagoon", 2)
        st = get(f"{srv.url}/api/missions/{m['id']}/state").json()
        assert st["grid"] == [14, 18] and len(st["robots"]) == 2


def _survey_map(world, path, k=3, seed=0):
    """A semantic map of ``k`` topics on the world's grid, as `survey map` saves one: the
    first topic where the world has its targets' class, a third of the cells never seen."""
    from reefscout.io.maps import save_semantic_map
    from reefscout.semantic_map import SemanticMap

    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(k), world.grid.shape).astype(np.float32)
    obs = rng.random(world.grid.shape) > 1 / 3
    P[~obs] = 0
    save_semantic_map(path, SemanticMap(world.grid, P, obs))
    return path


def test_missions_fly_on_a_surveyed_map_and_resume_on_it(tmp_path, lagoon):
    """`serve --semantic-map`: the server checks the map against the world's grid once, its
    missions believe in its topics (one Beta per topic, not per class), a restart reads it
    again, and a lost map loses no mission."""
    from reefscout.errors import ShapeError

    world, src = lagoon
    folder = tmp_path / "lagoon"
    shutil.copytree(src, folder)
    path = _survey_map(world, tmp_path / "map")
    db = tmp_path / "s.sqlite"
    a = Supervisor(db, token=TOKEN, speed=200, images=False)
    try:
        name = a.add_world(folder)
        with pytest.raises(UnknownWorldError, match="no semantic map"):
            a.create(NewMission(world=name, semantics="map"))
        with pytest.raises(ShapeError, match="grid"):  # a map of another world
            a.add_semantic_map("small", path)
        a.add_semantic_map(name, path)
        mid = a.create(NewMission(world=name, semantics="map", duration_s=600))
        lm = a.live[mid]
        assert _wait(lambda: lm.ready and lm.mission.t > 30)
        assert len(lm.mission.model.alpha) == 3 != world.n_classes
        assert lm.state()["semantics"] == "map"
    finally:
        a.shutdown()
    b = Supervisor(db, token=TOKEN, speed=200, images=False)
    try:
        assert b.resume() == [mid]
        assert _wait(lambda: b.live[mid].ready)
        assert len(b.live[mid].mission.model.alpha) == 3
    finally:
        b.shutdown()
    for f in tmp_path.glob("map.*"):
        f.unlink()
    c = Supervisor(db, token=TOKEN, speed=200, images=False)
    try:
        assert c.resume() == [] and mid in c.not_resumed
    finally:
        c.shutdown()


def test_serve_semantic_map_options_are_checked_before_any_work(tmp_path):
    from reefscout.cli import app

    db = tmp_path / "s.sqlite"
    for args, why in ((["--semantic-map", str(tmp_path / "m"), "--semantics", "learned"],
                       "choose one"), (["--semantics", "map"], "needs --semantic-map")):
        r = CliRunner().invoke(app, ["serve", "--db", str(db), *args])
        assert isinstance(r.exception, InputError) and why in str(r.exception), r.output
    assert not db.exists()
