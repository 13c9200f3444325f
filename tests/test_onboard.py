"""The onboard explorer against the simulated mission it must equal: a vehicle that flies its
waypoints, hands it rendered frames and answers from the ground truth makes exactly the
simulated mission's decisions; and bad input from the vehicle is refused by name."""

import numpy as np
import pytest

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.errors import ConfigError, InputError
from reefscout.explore.config import step_time as _step_time
from reefscout.explore.mission import Mission, MissionConfig, StaticSemantics, mission_targets
from reefscout.explore.onboard import Explorer
from reefscout.explore.pipeline import FramePipeline, PerceptionPipeline
from reefscout.explore.survey import random_start
from reefscout.io.jpeg import encode_jpeg
from reefscout.world.reef import generate_world
from reefscout.world.render import Renderer


@pytest.fixture(scope="module")
def world():
    return generate_world("small", 2023)


def _fly(world, ex: Explorer, cfg: MissionConfig, camera=None) -> None:
    """A vehicle that steps to the first waypoint at the mission's speed, taking a frame of
    each cell it reaches before reporting it, and stops where the simulator stops."""
    grid = world.grid
    t = ex.t
    if not ex.update(t, grid.cell_to_world(np.array(ex.pos))):
        return
    while True:
        wp = ex.waypoints()
        if not len(wp):
            return
        nxt = tuple(int(v) for v in grid.world_to_cell(wp[0]))
        dt = _step_time(ex.pos, nxt, cfg, grid.cell_m)
        if t + dt > cfg.duration_s:
            return
        t += dt
        if camera is not None:
            ex.add_frame(camera(nxt, t))
        if not ex.update(t, wp[0]):
            return


def _labels_from(world, box):
    """An observer answering each delivered query from the truth at once (as the simulator's
    ground-truth supervisor does)."""

    def observer(ev):
        if ev["type"] == "delivered":
            q = box[0].queries[ev["id"]]
            box[0].label(ev["id"], int(mission_targets(world, box[0].cfg)[tuple(q["cell"])]))

    return observer


def _same(sim: Mission, ex: Explorer) -> None:
    assert ex.path_cells == sim.path_cells
    assert [(tuple(q["cell"]), q["sent_s"], q["label"]) for q in ex.queries] == \
        [(tuple(q["cell"]), q["sent_s"], q["label"]) for q in sim.queries]
    assert ex.plans == sim.plans and len(sim.plans) > 0
    np.testing.assert_array_equal(ex.model.alpha, sim.model.alpha)


@pytest.mark.parametrize("selector", ["ebrm", "recent"])
def test_flying_the_waypoints_on_a_fixed_map_is_the_simulated_mission(world, selector):
    cfg = MissionConfig(duration_s=800.0, bandwidth_bps=6600.0, selector=selector,
                        shuffle_classes=False, image_features=False)  # the map the explorer gets
    sim = Mission(world, cfg, np.random.default_rng(4))
    while sim.step():
        pass
    rng = np.random.default_rng(4)
    start = random_start(world, rng)  # the simulator's first draw
    box = []
    ex = Explorer(world.grid, cfg, rng=rng, start_xy=world.grid.cell_to_world(np.array(start)),
                  semantics=StaticSemantics(world.fractions), observer=_labels_from(world, box))
    box.append(ex)
    _fly(world, ex, cfg)
    _same(sim, ex)
    assert sim.queries and all(q["label"] is not None for q in ex.queries[:-1])


@pytest.mark.slow  # over 30 s: make test-all
def test_frames_from_the_vehicle_give_the_pipeline_mission(world):
    """Frames rendered by the vehicle (the same camera, noise and seeds) through add_frame:
    the same topic map, queries and path as the simulated pipeline mission, and every query
    leaves in the outbox with the JPEG of its cell."""
    cfg = MissionConfig(duration_s=700.0, bandwidth_bps=6600.0)  # stage 2 from ~600 s
    sim = Mission(world, cfg, np.random.default_rng(6),
                  semantic_map=PerceptionPipeline(world, rng=np.random.default_rng([6, 1])))
    while sim.step():
        pass
    # the vehicle's camera: PerceptionPipeline's renderer, noise drawn as it draws it
    renderer = Renderer(world, "coastal", CameraIntrinsics.from_fov(320, 240, 60.0))
    noise = np.random.default_rng([6, 1]).spawn(2)[0]

    def camera(cell, t):
        xy = world.grid.cell_to_world(np.array([cell]))[0]
        z = float(world.seafloor_z(xy[None])[0]) + 2.5
        return renderer.render(Pose.look_down(float(xy[0]), float(xy[1]), z), noise,
                               timestamp_s=t)

    rng = np.random.default_rng(6)
    start = random_start(world, rng)
    box = []
    ex = Explorer(world.grid, cfg, rng=rng, start_xy=world.grid.cell_to_world(np.array(start)),
                  semantics=FramePipeline(world.grid, rng=np.random.default_rng([6, 1])),
                  observer=_labels_from(world, box))
    box.append(ex)
    last = {}  # cell -> the latest frame the vehicle took of it
    sent = []

    def collect():
        for q in ex.outbox():  # the image sent is the latest of the query's cell
            assert q["image"] == encode_jpeg(last[q["cell"]].image, 50_000).data
            sent.append(q)

    def vehicle_camera(cell, t):
        collect()
        last[cell] = camera(cell, t)
        return last[cell]

    ex.add_frame(vehicle_camera(start, 0.0))
    _fly(world, ex, cfg, camera=vehicle_camera)
    collect()
    _same(sim, ex)
    np.testing.assert_array_equal(ex.source.current(), sim.source.current())
    assert [q["id"] for q in sent] == list(range(len(ex.queries))) and sent
    assert all(q["image"][:2] == b"\xff\xd8" and len(q["image"]) <= 50_000 for q in sent)


def test_bad_input_from_the_vehicle_is_refused_by_name(world):
    grid = world.grid
    cfg = MissionConfig(duration_s=300.0)
    g = np.random.default_rng(0)
    far = (grid.origin_xy[0] - 50.0, grid.origin_xy[1])
    with pytest.raises(InputError, match="start_xy"):
        Explorer(grid, cfg, rng=g, start_xy=far)
    with pytest.raises(InputError, match="start_xy"):
        Explorer(grid, cfg, rng=g, start_xy=(np.nan, 1.0))
    with pytest.raises(ConfigError, match="search"):
        Explorer(grid, MissionConfig(mission="sample"), rng=g, start_xy=(1.0, 1.0))
    ex = Explorer(grid, cfg, rng=g, start_xy=grid.cell_to_world(np.array((3, 3))),
                  semantics=StaticSemantics(world.fractions))
    assert ex.update(10.0, grid.cell_to_world(np.array((3, 4))))
    with pytest.raises(InputError, match="t_s"):
        ex.update(5.0, grid.cell_to_world(np.array((3, 4))))
    with pytest.raises(InputError, match="xy"):
        ex.update(11.0, far)
    with pytest.raises(InputError, match="query_id"):
        ex.label(99, 1)
    with pytest.raises(ConfigError, match="takes no frames"):
        ex.add_frame(None)
    with pytest.raises(InputError, match=r"label=0\.5"):
        ex.label(0, 0.5)
    assert not ex.update(cfg.duration_s, grid.cell_to_world(np.array((3, 4))))  # time is up


def test_frame_pipeline_takes_its_colour_model_as_a_config_or_its_fields():
    """``color``: a :class:`DSCConfig`, or a dict of its fields (what experiment parameters
    carry as JSON); anything else is refused when the pipeline is made, not at the first
    calibration."""
    from reefscout.color import DSCConfig
    from reefscout.world import generate_world

    grid = generate_world("small", 11).grid
    assert FramePipeline(grid).dsc.config == DSCConfig()
    assert FramePipeline(grid, color=DSCConfig.grey_world()).dsc.config == DSCConfig.grey_world()
    got = FramePipeline(grid, color={"attenuation": "range", "intensity": "channel"}).dsc.config
    assert (got.attenuation, got.intensity, got.residual) == ("range", "channel", "envelope")
    with pytest.raises(ConfigError, match="color="):
        FramePipeline(grid, color="grey")
    with pytest.raises(ConfigError, match="attenuation="):
        FramePipeline(grid, color={"attenuation": "linear"})
    with pytest.raises(ConfigError, match="DSCConfig fields"):
        FramePipeline(grid, color={"attenuaton": "range"})
