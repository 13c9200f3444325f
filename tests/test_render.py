"""The renderer against physics and geometry: formation-model round trip, noise statistics,
ray casting vs brute-force marching and closed forms, labels and targets."""

import math

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from reefscout.camera import CameraIntrinsics, Pose
from reefscout.world import (
    WATER_TYPES,
    Renderer,
    SensorNoise,
    generate_world,
    preset,
)
from reefscout.world._kernels import form_and_sense, hash_normals

SMALL_CAM = CameraIntrinsics.from_fov(160, 120, 60.0)


def _pose_over(world, x, y, altitude=2.5, yaw=0.3, tilt_deg=0.0):
    z = float(world.seafloor_z(np.array([x, y]))) + altitude
    pose = Pose.look_down(x, y, z, yaw)
    if tilt_deg:
        a = math.radians(tilt_deg)
        Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
        pose = Pose(pose.rotation @ Rx, pose.translation)  # pitch about the camera x axis
    return pose


@pytest.mark.parametrize("water", sorted(WATER_TYPES))
@pytest.mark.parametrize("bits", [8, 16])
def test_inverting_the_formation_model_recovers_J(small_world, rng, water, bits):
    """J = (I - B) / A with the true parameters is exact up to quantisation: |dJ| <= q / 2A."""
    r = Renderer(small_world, water, noise=SensorNoise(0.0, 0.0, bits))
    f = r.render(_pose_over(small_world, 6.0, 5.0, tilt_deg=25), rng)
    w = r.water
    v = f.valid
    I = f.image[v]
    ok = np.all((I > 0) & (I < 1), axis=1)  # saturated pixels carry no information
    assert ok.mean() > 0.95
    z = f.range_m[v][ok]
    J_rec = w.invert(I[ok].astype(np.float64), z.astype(np.float64))
    A = w.attenuation(z.astype(np.float64))
    bound = 0.5 / (2**bits - 1) / A + 1e-5  # + the renderer's tabulated A, B (< 1e-6)
    assert np.all(np.abs(J_rec - f.truth.J[v][ok]) <= bound)


def test_sensor_noise_has_the_configured_distribution(small_world, rng):
    noise = SensorNoise(read_sigma=0.01, shot_gain=0.002, bits=0)
    r = Renderer(small_world, "coastal", SMALL_CAM.scaled(4), noise)
    clean = Renderer(small_world, "coastal", SMALL_CAM.scaled(4), SensorNoise.none())
    pose = _pose_over(small_world, 5.0, 5.0)
    I = r.render(pose, rng).image.astype(np.float64)
    I0 = clean.render(pose, rng).image.astype(np.float64)
    inside = (I > 0) & (I < 1)
    zres = ((I - I0) / np.sqrt(0.01**2 + 0.002 * I0))[inside]
    n = zres.size
    assert abs(zres.mean()) < 4 / math.sqrt(n)
    assert abs(zres.var() - 1) < 4 * math.sqrt(2 / n)
    assert abs(np.mean(zres**3)) < 4 * math.sqrt(15 / n)  # symmetric


def test_numba_formation_kernel_matches_numpy_reference(small_world, rng):
    r = Renderer(small_world, "hard", SMALL_CAM, SensorNoise(0.005, 0.001, 8))
    J, z, valid, _, _ = r.true_scene(_pose_over(small_world, 4.0, 6.0, tilt_deg=30))
    p = r._params
    seed = np.uint64(987654321)
    args = (J, z, valid, float(z[valid].min()), float(z[valid].max()), p["gamma_inf"],
            p["beta"], p["eta"], p["alpha"], p["w"], p["v"], p["y"], p["x"], seed)
    fast = form_and_sense(*args, np.float32(0.005**2), np.float32(0.001), np.float32(255))
    normals = hash_normals(seed, *z.shape)
    ref = r.sense(r.form(J, z, valid), normals)
    diff = np.abs(fast - ref)
    assert diff.max() <= 1 / 255 + 1e-6 and (diff > 1e-6).mean() < 1e-3  # rounding ties only
    fast0 = form_and_sense(*args, np.float32(0), np.float32(0), np.float32(0))
    np.testing.assert_allclose(fast0, np.clip(r.form(J, z, valid), 0, 1), atol=2e-6)
    n = hash_normals(np.uint64(3), 300, 400).ravel().astype(np.float64)
    assert abs(n.mean()) < 4 / math.sqrt(n.size) and abs(n.var() - 1) < 4 * math.sqrt(2 / n.size)


def _hit_points(renderer, pose):
    _J, t, valid, labels, fan = renderer.true_scene(pose)
    d = renderer._rays.astype(np.float64) @ pose.rotation.T
    p = pose.translation + t[..., None] * d
    return t, valid, labels, fan, d, p


@pytest.mark.parametrize("tilt", [0.0, 35.0])
def test_ray_casting_matches_brute_force_marching(small_world, rng, tilt):
    """First crossing of each ray with the (exactly bilinear) height field, found by 1 mm steps."""
    r = Renderer(small_world, "clear", SMALL_CAM)
    pose = _pose_over(small_world, 7.0, 4.0, tilt_deg=tilt)
    t, valid, _, _, d, _ = _hit_points(r, pose)
    g = small_world.fine_grid
    idx = rng.choice(t.size, 250, replace=False)
    steps = np.arange(0, 12.0, 0.001)
    c = pose.translation
    for k in idx:
        i, j = divmod(int(k), t.shape[1])
        ray = c + steps[:, None] * d[i, j]
        fx = (ray[:, 0] - g.origin_xy[0]) / g.cell_m - 0.5
        fy = (ray[:, 1] - g.origin_xy[1]) / g.cell_m - 0.5
        h = map_coordinates(small_world.elevation_m.astype(np.float64), [fy, fx], order=1,
                            mode="nearest")
        below = np.flatnonzero(ray[:, 2] <= h)
        assert valid[i, j] == (below.size > 0)
        if below.size:
            assert abs(t[i, j] - steps[below[0]]) <= 0.001 + 2 * r.tolerance_m / -d[i, j, 2]


def test_flat_floor_range_is_altitude_over_cosine():
    cfg = preset("small").replace(bathy_amplitude_m=0.0, classes=tuple(
        c.__class__(c.name, c.proportion, c.length_m, 0.0, c.target_concentration)
        for c in preset("small").classes))
    w = generate_world(cfg, 1)
    r = Renderer(w, "clear", SMALL_CAM)
    pose = Pose.look_down(6.0, 5.0, -cfg.depth_m + 3.0, 1.0)
    t, valid, _, _, d, p = _hit_points(r, pose)
    assert valid.all()
    np.testing.assert_allclose(t, 3.0 / -d[..., 2], rtol=1e-4)
    np.testing.assert_allclose(p[..., 2], -cfg.depth_m, atol=3e-4)


def test_pixel_labels_are_the_world_class_at_the_hit_point(small_world):
    """Labels are looked up with a small domain warp (smooth boundaries): each pixel's label
    must occur in the world raster within the warp's reach of its hit point."""
    r = Renderer(small_world, "coastal", SMALL_CAM.scaled(2))
    pose = _pose_over(small_world, 6.0, 5.0, altitude=4.0, tilt_deg=10)
    _, valid, labels, _, _, p = _hit_points(r, pose)
    g = small_world.fine_grid
    reach = math.ceil(float(np.abs(r._warp).max())) + 1
    rc = g.world_to_cell(p[..., :2])
    inside = valid & g.contains(rc)
    assert np.all(labels[valid & ~g.contains(rc)] == -1)
    lab = small_world.fine_labels
    rows, cols = lab.shape
    exact = lab[np.clip(rc[..., 0], 0, rows - 1), np.clip(rc[..., 1], 0, cols - 1)]
    for i, j in np.argwhere(inside & (labels != exact)):
        r0, c0 = rc[i, j]
        win = lab[max(0, r0 - reach):r0 + reach + 1, max(0, c0 - reach):c0 + reach + 1]
        assert labels[i, j] in win
    assert (labels[inside] == exact[inside]).mean() > 0.9  # boundaries are a small minority
    assert len(np.unique(labels[inside])) >= 2


def test_targets_are_seen_where_the_fans_are(small_world):
    assert len(small_world.fan_xy) > 0
    fx, fy = small_world.fan_xy[0]
    r = Renderer(small_world, "clear", SMALL_CAM)
    _, _valid, _, fan, _, p = _hit_points(r, _pose_over(small_world, fx, fy, altitude=1.5))
    h, w = fan.shape
    assert fan[h // 2 - 3:h // 2 + 4, w // 2 - 3:w // 2 + 4].any()
    # every target pixel lies within the fan radius of some fan centre
    pts = p[fan][:, :2]
    dist = np.min(np.linalg.norm(pts[:, None, :] - small_world.fan_xy[None], axis=-1), axis=1)
    assert np.all(dist <= small_world.config.fan_radius_m + 1e-4)


def test_open_water_and_reproducibility(small_world):
    r = Renderer(small_world, "coastal", SMALL_CAM, SensorNoise.none())
    up = _pose_over(small_world, 6.0, 5.0, tilt_deg=100)  # looking above the horizon
    f = r.render(up, np.random.default_rng(0))
    assert (~f.valid).any() and f.valid.any()
    np.testing.assert_allclose(f.image[~f.valid], np.broadcast_to(
        np.asarray(r.water.gamma_inf, np.float32), f.image[~f.valid].shape), atol=1e-6)
    assert np.all(f.truth.labels[~f.valid] == -1) and np.all(f.range_m[~f.valid] == 0)
    noisy = Renderer(small_world, "coastal", SMALL_CAM)
    pose = _pose_over(small_world, 3.0, 3.0)
    a = noisy.render(pose, np.random.default_rng(5)).image
    b = noisy.render(pose, np.random.default_rng(5)).image
    c = noisy.render(pose, np.random.default_rng(6)).image
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_remembered_texture_tiles_are_the_ones_make_tile_draws(small_world):
    """Renderers of one world share their tiles by seed: each is, bit for bit, what
    ``make_tile`` draws from the same spawned generator, read-only, and a renderer of another
    seed gets other tiles."""
    from reefscout.world.render import _cached_tile
    from reefscout.world.textures import make_tile, texture_spec

    spec = texture_spec("fan")
    for parent in (np.random.default_rng([3, 7]), np.random.default_rng(11)):
        g1, g2 = parent.spawn(2)
        again = np.random.default_rng(parent.bit_generator.seed_seq.entropy).spawn(2)[1]
        want = make_tile(spec, again, tile_px=64, pixel_m=0.005)
        got = _cached_tile(spec, g2, 64, 0.005)
        np.testing.assert_array_equal(got, want)
        assert got is _cached_tile(spec, g2, 64, 0.005) and not got.flags.writeable
        assert not np.array_equal(_cached_tile(spec, g1, 64, 0.005), want)
    a, b = Renderer(small_world), Renderer(small_world)
    assert all(x is y for x, y in zip(a.tiles, b.tiles, strict=True))
    c = Renderer(small_world, rng=np.random.default_rng(99))
    assert not np.array_equal(a._tiles, c._tiles)


def test_renderers_built_at_once_in_threads_draw_each_tile_once(small_world, monkeypatch):
    """Served missions build their query renderers in their own threads, often at once (a
    page starting several missions): a tile is drawn once and shared, not once per thread.
    Each draw is slowed so that, without the cache's lock, the threads would overlap."""
    import threading
    import time

    from reefscout.world import render
    from reefscout.world.textures import make_tile

    calls = []

    def slow_make_tile(*a, **kw):
        calls.append(1)
        time.sleep(0.02)
        return make_tile(*a, **kw)

    monkeypatch.setattr(render, "make_tile", slow_make_tile)
    render._tile_by_seed.cache_clear()
    rng = [3, 21]  # a seed no other test's renderer uses, so nothing is cached already
    start = threading.Barrier(4)
    built = []

    def build():
        start.wait()
        built.append(Renderer(small_world, rng=np.random.default_rng(rng), tile_px=64))

    threads = [threading.Thread(target=build) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    render._tile_by_seed.cache_clear()  # the other tests' tiles are 512 px: draw them anew
    assert len(built) == 4
    assert len(calls) == len(built[0].tiles)
    assert all(x is y for r in built[1:] for x, y in zip(r.tiles, built[0].tiles, strict=True))
