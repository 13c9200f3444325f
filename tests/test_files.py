"""Semantic maps, trajectories and frame folders: save/load round trips and corrupt files."""

import json

import numpy as np
import pytest

from reefscout.errors import CorruptFileError, MissingFileError, ShapeError, ValueRangeError
from reefscout.grid import GridSpec
from reefscout.io import (
    FrameFolder,
    FrameWriter,
    decode_jpeg,
    encode_jpeg,
    load_semantic_map,
    load_trajectory,
    save_semantic_map,
    save_trajectory,
)
from reefscout.semantic_map import SemanticMap
from reefscout.trajectory import Trajectory


def _map(rng, rows=6, cols=7, k=4):
    grid = GridSpec((rows, cols), 0.5, (10.0, -3.0))
    P = rng.dirichlet(np.ones(k), size=(rows, cols)).astype(np.float32)
    obs = rng.random((rows, cols)) < 0.7
    P[~obs] = 0
    truth = rng.integers(-1, 3, (rows, cols))
    return SemanticMap(grid, P, obs, truth, ("sand", "reef", "rock"))


def test_semantic_map_round_trip(tmp_path, rng):
    m = _map(rng)
    save_semantic_map(tmp_path / "m", m)
    back = load_semantic_map(tmp_path / "m.npz")
    assert back.grid == m.grid and back.class_names == m.class_names
    np.testing.assert_array_equal(back.topic_probs, m.topic_probs)
    np.testing.assert_array_equal(back.observed, m.observed)
    np.testing.assert_array_equal(back.truth, m.truth)
    lab = back.labels()
    assert np.all(lab[~m.observed] == -1)
    np.testing.assert_array_equal(lab[m.observed], m.topic_probs.argmax(-1)[m.observed])


def test_semantic_map_validation(rng):
    m = _map(rng)
    with pytest.raises(ShapeError, match="expected"):
        SemanticMap(GridSpec((5, 5)), m.topic_probs, m.observed)
    bad = m.topic_probs.copy()
    bad[m.observed] *= 2
    with pytest.raises(ValueRangeError):
        SemanticMap(m.grid, bad, m.observed)
    with pytest.raises(ValueRangeError, match="sum to 1"):
        SemanticMap(m.grid, m.topic_probs * 0.5, m.observed)


def test_corrupt_map_files(tmp_path, rng):
    save_semantic_map(tmp_path / "m", _map(rng))
    meta = json.loads((tmp_path / "m.json").read_text())
    meta["arrays"]["topic_probs"]["shape"] = [1, 2, 3]
    (tmp_path / "m.json").write_text(json.dumps(meta))
    with pytest.raises(CorruptFileError, match="sidecar says"):
        load_semantic_map(tmp_path / "m")
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(CorruptFileError, match="not valid JSON"):
        load_semantic_map(tmp_path / "m")
    save_semantic_map(tmp_path / "m2", _map(rng))
    (tmp_path / "m2.npz").write_bytes(b"PK\x03\x04 broken zip")
    with pytest.raises(CorruptFileError, match="NPZ"):
        load_semantic_map(tmp_path / "m2")
    with pytest.raises(MissingFileError):
        load_semantic_map(tmp_path / "nothing")
    save_trajectory(tmp_path / "t", Trajectory([0.0], [[0, 0, 0]], [0.0]))
    with pytest.raises(CorruptFileError, match="expected a 'semantic_map'"):
        load_semantic_map(tmp_path / "t")


def test_a_dot_in_a_name_is_part_of_it_and_a_foreign_file_is_named(tmp_path, rng):
    """Two maps saved as ``robot.1`` and ``robot.2`` are two files (``with_suffix`` once made
    both ``robot.npz``, the second overwriting the first); ``.npz`` / ``.json`` name the same
    pair as the bare name; an image given where a map is expected is named as such."""
    a, b = _map(rng), _map(rng)
    save_semantic_map(tmp_path / "robot.1", a)
    save_semantic_map(tmp_path / "robot.2", b)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "robot.1.json", "robot.1.npz", "robot.2.json", "robot.2.npz"]
    for name, m in (("robot.1", a), ("robot.1.npz", a), ("robot.2.json", b)):
        np.testing.assert_array_equal(load_semantic_map(tmp_path / name).topic_probs,
                                      m.topic_probs)
    (tmp_path / "photo.png").write_bytes(b"\x89PNG not a map")
    with pytest.raises(CorruptFileError, match=r"photo\.png is not a semantic_map file"):
        load_semantic_map(tmp_path / "photo.png")


@pytest.mark.parametrize("suffix", [".csv", ""])
def test_trajectory_round_trip(tmp_path, rng, suffix):
    n = 25
    t = np.sort(rng.random(n) * 100)
    traj = Trajectory(t, rng.normal(size=(n, 3)), rng.uniform(-np.pi, np.pi, n))
    p = save_trajectory(tmp_path / f"traj{suffix}", traj)
    back = load_trajectory(p)
    np.testing.assert_array_equal(back.t_s, traj.t_s)  # repr() of floats is exact
    np.testing.assert_array_equal(back.xyz_m, traj.xyz_m)
    np.testing.assert_array_equal(back.yaw_rad, traj.yaw_rad)


def test_bad_trajectories(tmp_path):
    with pytest.raises(ValueRangeError, match="decreases"):
        Trajectory([1.0, 0.0], np.zeros((2, 3)), [0, 0])
    with pytest.raises(ShapeError):
        Trajectory([0.0], np.zeros((2, 3)), [0, 0])
    (tmp_path / "a.csv").write_text("time,x\n1,2\n")
    with pytest.raises(CorruptFileError, match="header"):
        load_trajectory(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("t_s,x_m,y_m,z_m,yaw_rad\n1,2,3,four,5\n")
    with pytest.raises(CorruptFileError, match="numbers"):
        load_trajectory(tmp_path / "b.csv")


def test_jpeg_fits_budget_and_decodes(rng):
    # a textured 640x480 frame: smooth field plus noise, the size of a real query
    yy, xx = np.mgrid[0:480, 0:640]
    base = 0.5 + 0.3 * np.sin(xx / 17.0)[..., None] * np.cos(yy / 23.0)[..., None]
    img = np.clip(base + 0.05 * rng.standard_normal((480, 640, 3)), 0, 1).astype(np.float32)
    for budget in (50_000, 20_000, 4_000):
        enc = encode_jpeg(img, budget)
        assert enc.n_bytes <= budget
        dec = decode_jpeg(enc.data)
        assert dec.shape[:2] == enc.shape
    big = encode_jpeg(img, 50_000)
    small = encode_jpeg(img, 20_000)
    assert (small.quality, small.scale) <= (big.quality, big.scale)
    # the largest quality that fits: one step higher does not fit
    if big.quality < 95 and big.scale == 1.0:
        assert len(encode_jpeg(img, 10**9, min_quality=big.quality + 1,
                               max_quality=big.quality + 1).data) > 50_000
    with pytest.raises(CorruptFileError):
        decode_jpeg(b"")
    with pytest.raises(CorruptFileError):
        decode_jpeg(b"\xff\xd8 not really")


def test_jpeg_is_the_highest_quality_that_fits_by_brute_force(rng):
    """Against every quality tried: the encoder's choice is the highest that fits (a frame
    that fits at ``max_quality`` is encoded once, at it), and its bytes are OpenCV's."""
    import cv2

    img = np.clip(0.5 + 0.1 * rng.standard_normal((120, 160, 3)), 0, 1)
    u8 = np.round(img * 255).astype(np.uint8)[..., ::-1]
    sizes = {q: len(cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, q])[1])
             for q in range(10, 96)}
    # the premise under which a binary search finds the highest fitting quality
    assert all(sizes[q] <= sizes[q + 1] for q in range(10, 95))
    for budget in (10**6, sizes[95], sizes[95] - 1, sizes[60], sizes[30] + 1):
        enc = encode_jpeg(img, budget)
        fits = [q for q, n in sizes.items() if n <= budget]
        assert enc.scale == 1.0 and enc.quality == max(fits), budget
        assert enc.data == cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY,
                                                     enc.quality])[1].tobytes()


def test_frame_folder_round_trip(tmp_path, small_world, rng):
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "clear")
    traj = survey_trajectory(small_world, 3)
    frames = [r.render(traj.pose(i), rng, float(traj.t_s[i])) for i in range(3)]
    with FrameWriter(tmp_path / "f", meta={"note": "test"}) as w:
        for f in frames:
            w.write(f)
    folder = FrameFolder(tmp_path / "f")
    assert len(folder) == 3 and folder.intrinsics == r.intrinsics
    for f, g in zip(frames, folder, strict=True):
        np.testing.assert_array_equal(g.image, f.image)  # 8-bit frames are stored exactly
        np.testing.assert_array_equal(g.range_m, f.range_m)
        np.testing.assert_array_equal(g.valid, f.valid)
        np.testing.assert_array_equal(g.truth.labels, f.truth.labels)
        np.testing.assert_array_equal(g.truth.target_mask, f.truth.target_mask)
        np.testing.assert_allclose(g.truth.J, f.truth.J, atol=0.5 / 65535 + 1e-7)
        assert g.pose == f.pose and g.timestamp_s == f.timestamp_s
    back = load_trajectory(tmp_path / "f" / "trajectory.csv")
    np.testing.assert_allclose(back.xyz_m, traj.xyz_m[:3])
    (tmp_path / "f" / "index.jsonl").write_text('{"name": "000000"\n')
    with pytest.raises(CorruptFileError, match="line 1"):
        FrameFolder(tmp_path / "f")
    with pytest.raises(MissingFileError):
        FrameFolder(tmp_path / "none")
