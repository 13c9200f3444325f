"""``reefscout survey`` / ``world from-map`` / ``mission run`` exports end to end: from a bag
to a map in QGIS and a mission replay in Foxglove, in the three commands the README gives."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reefscout.cli import app
from reefscout.errors import InputError

runner = CliRunner()


@pytest.fixture(scope="module")
def bag(tmp_path_factory, small_world):
    from reefscout.camera import CameraIntrinsics
    from reefscout.field import write_bag
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "coastal", CameraIntrinsics.from_fov(96, 72, 60))
    tr = survey_trajectory(small_world, 12)
    g = np.random.default_rng(2)
    frames = [r.render(tr.pose(i), g, float(tr.t_s[i])) for i in range(len(tr))]
    return write_bag(frames, tmp_path_factory.mktemp("bag") / "dive.bag", format="ros1",
                     image="jpeg")


def test_survey_info_lists_topics_and_choices(bag):
    res = runner.invoke(app, ["survey", "info", str(bag), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["chosen"] == {"image": "/camera/image", "depth": "/camera/depth",
                              "camera_info": "/camera/camera_info", "pose": "/odom",
                              "altitude": None, "fix": None}
    assert info["topics"]["/camera/image"]["messages"] == 12
    res = runner.invoke(app, ["survey", "info", str(bag), "--image-topic", "/nope"])
    # an InputError: `reefscout` prints it as one line and exits 2 (test_cli_surprises)
    assert isinstance(res.exception, InputError)
    assert "/camera/image" in str(res.exception)  # it lists what the bag holds


def test_bag_to_qgis_and_foxglove_in_three_commands(tmp_path, bag):
    import rasterio
    from mcap.reader import make_reader
    from pymavlink import mavwp

    res = runner.invoke(app, ["survey", "map", str(bag), "-o", str(tmp_path / "map"),
                              "--origin", "17.75,-64.7", "--sweeps", "2",
                              "--calibration-frames", "4"])
    assert res.exit_code == 0, res.output
    assert "12 frames from 12 images" in res.output
    with rasterio.open(tmp_path / "map" / "map_topics.tif") as src:
        assert src.crs.to_epsg() == 32620
    lab = np.load(tmp_path / "map" / "map.npz")["topic_probs"].argmax(-1)
    topic = int(np.bincount(lab.ravel()).argmax())
    res = runner.invoke(app, ["world", "from-map", str(tmp_path / "map" / "map"),
                              "--concentrations", f"topic{topic}=0.4",
                              "-o", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["mission", "run", "--world", str(tmp_path / "w"),
                              "--semantic-map", str(tmp_path / "map" / "map"),
                              "--duration-s", "400", "-o", str(tmp_path / "m")])
    assert res.exit_code == 0, res.output
    m = tmp_path / "m"
    doc = json.loads((m / "mission.geojson").read_text())
    lon, lat = doc["features"][0]["geometry"]["coordinates"][0]
    assert abs(lat - 17.75) < 0.01 and abs(lon + 64.7) < 0.01  # the survey's reference
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(m / "path.waypoints")) >= 2
    with (m / "mission.mcap").open("rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert {"/mission/path", "/mission/queries"} <= topics


def test_survey_bad_input(tmp_path, bag):
    def error(*args):
        res = runner.invoke(app, list(args))
        assert isinstance(res.exception, InputError), res.output
        return str(res.exception)

    assert "does not exist" in error("survey", "map", str(tmp_path / "missing.bag"), "-o",
                                     str(tmp_path / "o"))
    (tmp_path / "imgs").mkdir()
    assert "--nav" in error("survey", "info", str(tmp_path / "imgs"))
    assert "image folders" in error("survey", "info", str(bag), "--ranges", str(tmp_path))
    assert "LAT,LON" in error("survey", "map", str(bag), "-o", str(tmp_path / "o"),
                              "--origin", "north")
    assert not (tmp_path / "o").exists()


def test_survey_info_on_an_image_folder_with_navigation(tmp_path, small_world):
    from reefscout.camera import CameraIntrinsics
    from reefscout.field import GeoFrame
    from reefscout.field.navcsv import write_nav_folder
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "coastal", CameraIntrinsics.from_fov(64, 48, 60))
    tr = survey_trajectory(small_world, 4)
    g = np.random.default_rng(4)
    d = write_nav_folder([r.render(tr.pose(i), g, float(tr.t_s[i])) for i in range(4)],
                         tmp_path / "dive", geo=GeoFrame.at_origin(17.75, -64.7))
    res = runner.invoke(app, ["survey", "info", str(d / "images"), "--nav", str(d / "nav.csv"),
                              "--ranges", str(d / "ranges"), "--hfov", "60", "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["images"] == 4 and info["crs"] == "EPSG:32620"
    assert info["columns"]["lat"] == "lat" and info["columns"]["heading"] == "heading_deg"


def test_survey_map_refuses_bad_numbers_before_making_its_folder(tmp_path, bag):
    """A cell size, refinement count or topic cap that cannot work is refused before the
    output folder exists (the folder was made first, and the error came from deep inside)."""
    from reefscout.errors import ConfigError

    for args, match in ((["--cell-m", "-1"], "cell-m"), (["--cell-m", "nan"], "cell-m"),
                        (["--sweeps", "-2"], "sweeps"), (["--hfov", "200"], "--hfov=200"),
                        (["--hfov", "nan"], "--hfov"),
                        (["--calibration-growth", "0.5"], "--calibration-growth=0.5"),
                        (["--calibration-frames", "0"], "--calibration-frames"),
                        (["--max-frames", "0"], "max_frames=0"),  # it mapped one frame
                        (["--stride", "0"], "stride=0")):
        res = runner.invoke(app, ["survey", "map", str(bag), "-o", str(tmp_path / "m"), *args])
        assert isinstance(res.exception, ConfigError), (args, res.output)
        assert match in str(res.exception) and not (tmp_path / "m").exists()
        assert "mapping" not in res.output  # before the progress bars
