"""GridSpec conversions and camera geometry against closed forms and invariants."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.errors import ConfigError, InputError, ShapeError
from reefscout.grid import GridSpec

grids = st.builds(
    GridSpec,
    shape=st.tuples(st.integers(1, 200), st.integers(1, 200)),
    cell_m=st.floats(0.01, 10.0),
    origin_xy=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
)


@given(grids, st.data())
def test_cell_centre_round_trip(grid, data):
    r = data.draw(st.integers(0, grid.rows - 1))
    c = data.draw(st.integers(0, grid.cols - 1))
    xy = grid.cell_to_world([r, c])
    assert tuple(grid.world_to_cell(xy)) == (r, c)
    assert grid.contains([r, c])
    x0, y0 = grid.origin_xy
    assert xy[0] == pytest.approx(x0 + (c + 0.5) * grid.cell_m)
    assert xy[1] == pytest.approx(y0 + (r + 0.5) * grid.cell_m)


@given(grids, st.floats(0, 1, exclude_max=True), st.floats(0, 1, exclude_max=True))
def test_points_fall_in_their_cell(grid, fx, fy):
    xmin, xmax, ymin, ymax = grid.extent_xy
    xy = np.array([xmin + fx * (xmax - xmin), ymin + fy * (ymax - ymin)])
    assume(xy[0] < xmax and xy[1] < ymax)  # rounding can land exactly on the far edge
    rc = grid.world_to_cell(xy)
    assert grid.contains(rc)
    centre = grid.cell_to_world(rc)
    assert np.all(np.abs(centre - xy) <= grid.cell_m / 2 + 1e-9 * max(1, abs(xy).max()))


def test_grid_basics_and_errors():
    g = GridSpec.from_extent(60, 45, 0.5)
    assert g.shape == (90, 120) and g.n_cells == 10800
    assert g.extent_xy == (0, 60, 0, 45)
    assert not g.contains_xy([60.0, 1.0]) and not g.contains_xy([-0.01, 1.0])
    flat = g.ravel([[3, 4]])
    assert flat[0] == 3 * 120 + 4 and tuple(g.unravel(flat)[0]) == (3, 4)
    assert GridSpec.from_dict(g.to_dict()) == g
    assert g.refined(10).shape == (900, 1200)
    for bad in [dict(shape=(0, 3)), dict(shape=(3, 3), cell_m=-1), dict(shape=(2,)),
                dict(shape=(3, 3), origin_xy=(np.nan, 0))]:
        with pytest.raises(ConfigError):
            GridSpec(**bad)
    with pytest.raises(ShapeError, match=r"expected \(\.\.\., 2\)"):
        g.world_to_cell([1.0, 2.0, 3.0])


def test_intrinsics_from_fov_closed_form():
    K = CameraIntrinsics.from_fov(640, 480, 60.0)
    assert K.fx == pytest.approx(320 / math.tan(math.radians(30)))
    rays = K.rays()
    assert rays.shape == (480, 640, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1, atol=1e-6)
    # the edge-pixel centres are half a pixel inside the field of view
    half = math.atan((K.width - 1 - K.cx) / K.fx)
    assert math.degrees(2 * half) == pytest.approx(60.0, abs=0.2)
    with pytest.raises(ConfigError):
        CameraIntrinsics.from_fov(640, 480, 190)
    with pytest.raises(ConfigError):
        CameraIntrinsics(640, 480, -1, 1, 0, 0)


@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.1, 50))
def test_backproject_project_round_trip(u, v, r):
    K = CameraIntrinsics.from_fov(640, 480, 70.0)
    p = K.backproject([u, v], r)
    assert np.linalg.norm(p) == pytest.approx(r)
    np.testing.assert_allclose(K.project(p), [u, v], atol=1e-6)


def test_scaled_intrinsics_keep_rays():
    K = CameraIntrinsics.from_fov(640, 480, 60.0)
    K2 = K.scaled(0.5)
    # pixel (u, v) at full size is pixel ((u + 0.5) / 2 - 0.5) at half size: same ray
    p = K.backproject([100.0, 200.0], 1.0)
    np.testing.assert_allclose(K2.project(p), [(100.5) / 2 - 0.5, (200.5) / 2 - 0.5], atol=1e-9)


rotations = st.integers(0, 2**31 - 1).map(
    lambda s: Rotation.random(random_state=s).as_matrix())
vectors = st.lists(st.floats(-100, 100), min_size=3, max_size=3).map(np.array)


@settings(max_examples=50)
@given(rotations, vectors, rotations, vectors, vectors)
def test_pose_group_laws(R1, t1, R2, t2, p):
    a, b = Pose(R1, t1), Pose(R2, t2)
    np.testing.assert_allclose((a @ b).apply(p), a.apply(b.apply(p)), atol=1e-8)
    np.testing.assert_allclose(a.inverse().apply(a.apply(p)), p, atol=1e-8)
    np.testing.assert_allclose(Pose.from_matrix(a.as_matrix()).apply(p), a.apply(p))
    assert Pose.from_dict(a.to_dict()) == a


def test_look_down_axes():
    pose = Pose.look_down(3.0, 4.0, -8.0, yaw_rad=math.pi / 2)
    # optical axis (camera z) points straight down, image x axis along the heading (north)
    np.testing.assert_allclose(pose.rotation @ [0, 0, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(pose.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    assert pose.yaw_rad == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(pose.apply([0, 0, 2.0]), [3, 4, -10])


def test_pose_rejects_bad_matrices():
    with pytest.raises(ConfigError, match="rotation"):
        Pose(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ShapeError):
        Pose(np.eye(2))
    with pytest.raises(InputError):
        Pose(np.eye(3), [np.nan, 0, 0])


def test_point_just_below_far_edge_is_in_last_cell():
    # 0.9999999999999999 * 55.25 / 0.85 rounds to exactly 65.0 (found by hypothesis in CI)
    g = GridSpec(shape=(65, 1), cell_m=0.85)
    y = 0.9999999999999999 * g.extent_xy[3]
    assert y < g.extent_xy[3]
    assert tuple(g.world_to_cell([0.0, y])) == (64, 0)
    assert not g.contains_xy([0.0, g.extent_xy[3]])


def test_a_grid_too_large_to_hold_is_refused_by_name():
    """A label map given 10^12 m per pixel asked numpy for an array 'too big' (the world's
    grid came from its extent); a grid beyond 10^8 cells is refused where it is made."""
    from reefscout.errors import ConfigError
    from reefscout.grid import MAX_CELLS, GridSpec

    with pytest.raises(ConfigError, match="another unit"):
        GridSpec.from_extent(1e12, 1e12, 0.5)
    with pytest.raises(ConfigError, match="cells"):
        GridSpec((MAX_CELLS // 1000 + 1, 1000), 0.5)
    assert GridSpec((MAX_CELLS // 1000, 1000), 0.5).shape == (MAX_CELLS // 1000, 1000)
