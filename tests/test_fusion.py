"""Topic similarity, automatic thresholds, CLEAR and map fusion."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reefscout.errors import ShapeError
from reefscout.fusion import (
    RobotMap,
    association_graph,
    auto_threshold,
    clear,
    cosine_similarity,
    fuse,
    hungarian_matching,
    shared_bytes,
    topic_overlap,
)


def _true_topics(k, v, rng):
    return rng.dirichlet(np.full(v, 0.05), k)


def _robots(rng, k=8, v=200, n_robots=6, noise=0.0):
    """Robots that each saw a random subset of the true topics (some unique to one robot), in
    a random local order."""
    truth = _true_topics(k, v, rng)
    descs, ids = [], []
    for _ in range(n_robots):
        sub = rng.choice(k, size=rng.integers(2, k + 1), replace=False)
        d = truth[sub] + noise * rng.dirichlet(np.ones(v), len(sub))
        descs.append(d / d.sum(1, keepdims=True))
        ids.append(sub)
    return descs, np.concatenate(ids)


def _pairwise(labels):
    return labels[:, None] == labels[None, :]


def _f1(pred, true):
    iu = np.triu_indices(len(true), 1)
    p, t = _pairwise(pred)[iu], _pairwise(true)[iu]
    tp = (p & t).sum()
    return 2 * tp / max(p.sum() + t.sum(), 1)


def test_similarities_match_their_definitions():
    a = np.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0]])
    b = np.array([[0.0, 0.5, 0.5]])
    assert np.allclose(topic_overlap(a, b), [[0.5], [0.0]])
    assert np.allclose(cosine_similarity(a, b), [[0.5], [0.0]])
    assert np.allclose(np.diag(cosine_similarity(a, a)), 1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31))
def test_clear_recovers_noiseless_clusters_exactly(seed):
    rng = np.random.default_rng(seed)
    descs, true = _robots(rng)
    A, owner, _ = association_graph(descs, "cosine", 0.75)
    lab = clear(A, owner)
    assert np.array_equal(_pairwise(lab), _pairwise(true))
    for r in np.unique(owner):  # never two topics of one robot under one label
        assert len(np.unique(lab[owner == r])) == (owner == r).sum()


def test_clear_is_robust_to_flipped_edges():
    """10 % noise on the association graph: a tenth of the true edges removed and as many
    false between-robot edges added."""
    rng = np.random.default_rng(4)
    f1s = []
    for _ in range(10):
        descs, true = _robots(rng, k=10, n_robots=8)
        A, owner, _ = association_graph(descs, "cosine", 0.75)
        iu = np.triu_indices(len(owner), 1)
        between = owner[iu[0]] != owner[iu[1]]
        edges = np.flatnonzero(A[iu] & between)
        non = np.flatnonzero(~A[iu] & between)
        n_flip = round(0.10 * len(edges))
        flip = np.concatenate([rng.choice(edges, n_flip, replace=False),
                               rng.choice(non, n_flip, replace=False)])
        A = A.astype(int)
        A[iu[0][flip], iu[1][flip]] ^= 1
        A[iu[1][flip], iu[0][flip]] = A[iu[0][flip], iu[1][flip]]
        lab = clear(A, owner)
        for r in np.unique(owner):
            assert len(np.unique(lab[owner == r])) == (owner == r).sum()
        f1s.append(_f1(lab, true))
    assert np.mean(f1s) >= 0.95


def test_clear_edge_cases():
    assert len(clear(np.zeros((0, 0)), np.zeros(0, int))) == 0
    lab = clear(np.zeros((3, 3)), np.array([0, 0, 0]))  # one robot: all distinct
    assert sorted(lab) == [0, 1, 2]
    A = np.zeros((4, 4))
    A[0, 2] = A[2, 0] = 1
    lab = clear(A, np.array([0, 0, 1, 1]))  # an isolated topic per robot
    assert lab[0] == lab[2] and len({lab[1], lab[3], lab[0]}) == 3
    with pytest.raises(Exception, match="owners"):
        clear(np.zeros((2, 2)), np.zeros(3, int))


def test_auto_threshold_lands_between_the_modes():
    rng = np.random.default_rng(0)
    scores = np.concatenate([rng.beta(2, 12, 2000), rng.beta(30, 3, 300)])
    s = auto_threshold(scores)
    assert 0.35 < s < 0.85
    # the two densities cross there: fewer than 5 % of either sample on the wrong side
    assert (scores[:2000] > s).mean() < 0.05 and (scores[2000:] < s).mean() < 0.05


def test_hungarian_baseline_and_fusion():
    rng = np.random.default_rng(1)
    descs, true = _robots(rng, n_robots=3, noise=0.01)
    lab = hungarian_matching(descs, "l1")
    assert len(lab) == len(true)
    R, C = 10, 16
    maps = []
    for i, d in enumerate(descs):
        labels = np.full((R, C), -1)
        labels[:, 4 * i:4 * i + 6] = rng.integers(len(d), size=(R, 6))  # overlapping strips
        seen = np.where(labels >= 0, float(i), -np.inf)
        maps.append(RobotMap(d, labels, seen))
    res = fuse(maps, method="clear")
    # the most recent robot wins where strips overlap
    c2 = res.correspondences[2]
    assert np.array_equal(res.labels[:, 8:14], c2[maps[2].labels[:, 8:14]])
    assert (res.labels[:, :4] == res.correspondences[0][maps[0].labels[:, :4]]).all()
    assert np.allclose(res.descriptors.sum(1), 1)
    assert 0 < shared_bytes(maps[0]) < 100_000


def test_fuse_cli_on_saved_topic_models(tmp_path):
    """Two robots map overlapping parts of one world; the CLI fuses their saved models."""
    import json

    from typer.testing import CliRunner

    from reefscout.cli import app
    from reefscout.semantics import TopicModel
    from reefscout.world import Renderer, generate_world, survey_trajectory

    world = generate_world("small", 2)
    ren = Renderer(world, "coastal")
    traj = survey_trajectory(world, 16)
    paths = []
    for r, frames in enumerate((range(0, 10), range(6, 16))):
        m = TopicModel(world.grid, rng=np.random.default_rng(r))
        for i in frames:
            m.observe(ren.render(traj.pose(i), np.random.default_rng(i), float(i)))
            m.refine(max_sweeps=4)
        paths.append(m.save(tmp_path / f"r{r}.npz"))
    res = CliRunner().invoke(app, ["fuse", "maps", *map(str, paths), "--threshold", "auto",
                                   "-o", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    info = json.loads((tmp_path / "f" / "fusion.json").read_text())
    assert 0 < info["threshold"] < 1 and len(info["correspondences"]) == 2
    assert all(0 < b < 100_000 for b in info["shared_bytes"])
    fused = np.load(tmp_path / "f" / "fused.npz")["labels"]
    assert (fused >= 0).sum() > 0
    assert info["ordinal_sigma"] == 2.0
    bad = subprocess.run([sys.executable, "-m", "reefscout.cli", "fuse", "maps",
                          *map(str, paths), "--ordinal-sigma", "-1", "-o", str(tmp_path / "g")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "sigma -1.0" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow  # over 10 s: make test-all
def test_fusion_experiment_quick(tmp_path):
    import csv

    from reefscout.experiments.fusion import run_fusion

    out = run_fusion(tmp_path / "x", quick=True, frames=6, subsets=1)
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    methods = {r["method"] for r in rows}
    assert {"CLEAR-cosine", "Hungarian-L1", "ID-based", "single robot"} <= methods
    for env in ("1", "2"):  # the single robot is scored after each of the 12 areas
        assert sorted(int(r["robots"]) for r in rows if r["environment"] == env
                      and r["method"] == "single robot") == list(range(1, 13))
    # Fig. 3.7: all 12 robots fused after each tenth of their 6 frames (rounded: 1, ..., 6);
    # after the last frame that is the 12-robot row of Table 3.1, the same maps fused
    with (out / "over_time.csv").open() as fh:
        over = list(csv.DictReader(fh))
    assert sorted({int(r["frames"]) for r in over}) == [1, 2, 3, 4, 5, 6]
    final = {(r["environment"], r["method"]): r["ami"] for r in over if r["frames"] == "6"}
    table = {(r["environment"], r["method"]): r["ami"] for r in rows if r["robots"] == "12"
             and r["method"] != "single robot"}
    assert final.keys() == table.keys() and len(final) == 2 * 6
    assert all(float(final[k]) == pytest.approx(float(table[k]), abs=1e-12) for k in final)
    assert (out / "figures" / "ami_over_time.png").stat().st_size > 10_000
    assert all(-0.2 <= float(r["ami"]) <= 1 for r in rows if r["ami"] != "nan")


def test_team_robot_keeps_its_map_at_each_mark():
    from reefscout.experiments.fusion import _robot_job

    out = _robot_job(dict(env=2, world_seed=2000, robot=3, areas=[(0, 3)], frames=5, width=160,
                          k_max=8, marks=[2, 5]), np.random.default_rng(0))
    assert len(out["over_time"]) == 2 and "labels_after_area" not in out
    last = out["over_time"][-1]
    for k in ("descriptors", "labels", "last_seen", "weights"):
        assert np.array_equal(last[k], out[k])
    seen = [m["labels"] >= 0 for m in out["over_time"]]
    assert seen[0].sum() < seen[1].sum() and np.all(seen[0] <= seen[1])


def test_single_robot_map_after_each_area():
    """The single robot's map after area n: it only grows, the last one is its final map, and
    what area n adds lies within a camera footprint of that area (2.5 m altitude, at most
    0.8 m of relief below, 60 x 45 deg field of view: half-diagonal 3.3 tan(30 deg) x 1.25 =
    2.4 m, plus a 0.5 m cell)."""
    from reefscout.experiments.fusion import AREA_M, GRID, _robot_job

    areas = [(r, c) for r in range(GRID[0]) for c in range(GRID[1])]
    out = _robot_job(dict(env=1, world_seed=1000, robot=-1, areas=areas, frames=3, width=160,
                          k_max=8), np.random.default_rng(0))
    after = out["labels_after_area"]
    assert after.shape == (len(areas), *out["labels"].shape)
    assert np.array_equal(after[-1], out["labels"])
    seen = after >= 0
    assert np.all(seen[:-1] <= seen[1:])  # a cell once seen stays seen
    cell = 0.5
    rows, cols = np.indices(seen.shape[1:])
    y, x = (rows + 0.5) * cell, (cols + 0.5) * cell
    reach = 2.4 + cell
    for n, (r, c) in enumerate(areas):
        new = seen[n] & ~seen[n - 1] if n else seen[0]
        assert new.any()
        inside = ((x >= c * AREA_M - reach) & (x <= (c + 1) * AREA_M + reach)
                  & (y >= r * AREA_M - reach) & (y <= (r + 1) * AREA_M + reach))
        assert np.all(inside[new]), f"area {n} adds cells beyond its footprint"


@pytest.mark.parametrize("seed", [2000, 2001])
def test_environment_2_robots_share_little(seed):
    """Environment #2 (Sec. 3.5: "very little in common between what any pair of robots
    observed"): every area holds two habitats, two areas share at most one, each of the 12
    habitats lies in exactly two areas, and every area is a different pair."""
    from reefscout.experiments.fusion import AREA_M, ENV2_HABITATS, GRID, make_environment

    world = make_environment(2, seed)
    assert world.config.class_names == tuple(h[0] for h in ENV2_HABITATS)
    n = round(AREA_M / world.config.cell_m)
    lab = world.cell_labels
    areas = [frozenset(np.unique(lab[r * n:(r + 1) * n, c * n:(c + 1) * n]).tolist())
             for r in range(GRID[0]) for c in range(GRID[1])]
    assert all(len(a) == 2 for a in areas)
    assert len(set(areas)) == len(areas)
    assert max(len(a & b) for i, a in enumerate(areas) for b in areas[i + 1:]) == 1
    counts = np.bincount([k for a in areas for k in a], minlength=len(ENV2_HABITATS))
    assert np.all(counts == 2)
    assert not np.array_equal(lab, make_environment(2, seed + 10).cell_labels)


@pytest.mark.parametrize("seed", [1000, 1001])
def test_environment_1_is_half_in_shade(seed):
    """Environment #1 (Fig. 3.5a: "sand in both shaded and well lit conditions"): the same
    habitats as the unshaded world of its seed, with the texture gain scaled by a light field
    between SHADE_LEVEL and 1 that puts half the cells in shade; lit and shaded parts both
    hold sand."""
    from reefscout.experiments.fusion import AREA_M, GRID, SHADE_LEVEL, make_environment
    from reefscout.world.reef import WorldConfig, _classes, generate_world

    world = make_environment(1, seed)
    plain = generate_world(WorldConfig("fusion-env1", AREA_M * GRID[1], AREA_M * GRID[0],
                                       _classes(0.04, 0.08, 0.04, 0.02), depth_m=9.0), seed)
    assert np.array_equal(world.fine_labels, plain.fine_labels)
    assert np.array_equal(world.targets, plain.targets)
    light = world.tint / plain.tint
    assert np.allclose(light, light[..., :1], rtol=1e-5)  # one gain for all three channels
    light = light[..., 0]
    assert SHADE_LEVEL - 1e-6 <= light.min() and light.max() <= 1 + 1e-6
    shaded = light < (1 + SHADE_LEVEL) / 2
    assert abs(shaded.mean() - 0.5) <= 1 / shaded.size
    sand = world.cell_labels == 0
    assert (sand & shaded).mean() > 0.3 and (sand & ~shaded).mean() > 0.3


def test_fusion_experiment_one_environment(tmp_path):
    import csv

    from reefscout.errors import ConfigError
    from reefscout.experiments.fusion import run_fusion

    out = run_fusion(tmp_path / "x", quick=True, frames=4, subsets=1, environments=(2,))
    with (out / "results.csv").open() as fh:
        assert {r["environment"] for r in csv.DictReader(fh)} == {"2"}
    first = (out / "results.csv").read_text()
    said = []  # the same call again maps nothing: all 13 robot maps are in the checkpoint
    run_fusion(tmp_path / "x", quick=True, frames=4, subsets=1, environments=(2,),
               progress=said.append)
    assert said == ["robot maps: 13/13"]
    assert (out / "results.csv").read_text() == first
    with pytest.raises(ConfigError, match="environments"):
        run_fusion(tmp_path / "y", quick=True, environments=(3,))
    with pytest.raises(ConfigError, match="width=8; expected 16 to"):
        run_fusion(tmp_path / "y", quick=True, width=8)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 12))
def test_used_topics_keeps_every_cell_descriptor(seed, k):
    rng = np.random.default_rng(seed)
    desc = rng.dirichlet(np.ones(20), size=k)
    labels = np.where(rng.random((6, 7)) < 0.3, -1, rng.integers(0, k, (6, 7)))
    seen = np.where(labels >= 0, rng.random((6, 7)), -np.inf)
    m = RobotMap(desc, labels, seen, weights=np.arange(1.0, k + 1))
    u = m.used_topics()
    used = np.unique(labels[labels >= 0])
    assert len(u.descriptors) == len(used)
    obs = labels >= 0
    assert np.array_equal(u.labels >= 0, obs)
    assert np.array_equal(u.descriptors[u.labels[obs]], desc[labels[obs]])
    assert np.array_equal(u.weights[u.labels[obs]], m.weights[labels[obs]])
    assert np.array_equal(u.last_seen, seen)


def test_smooth_ordinal_tolerates_small_bin_shifts():
    """Two one-bin peaks one bin apart: cosine 0 bin by bin, exp(-1 / (4 sigma^2)) after a
    Gaussian blur of sigma bins (the autocorrelation of two Gaussians); hue wraps around,
    other words are untouched."""
    from reefscout.errors import ShapeError, ValueRangeError
    from reefscout.fusion import smooth_ordinal

    V = 60
    a = np.zeros((2, V))
    a[0, 25], a[1, 26] = 1.0, 1.0
    a[:, 0] = 1.0  # a non-ordinal word, shared
    blocks = [(10, 40, False), (40, 60, True)]
    np.testing.assert_allclose(smooth_ordinal(a, blocks, 0.0), a / a.sum(1, keepdims=True))
    s = smooth_ordinal(a, blocks, 2.0)
    np.testing.assert_allclose(s.sum(1), 1.0)
    assert s[0, 0] == pytest.approx(0.5) and s[0, 1:10].max() == 0  # outside: unchanged
    ordinal = s[:, 10:40]
    cos = ordinal[0] @ ordinal[1] / np.linalg.norm(ordinal, axis=1).prod()
    assert cos == pytest.approx(np.exp(-1 / 16), abs=1e-3)
    assert cosine_similarity(a[:, 10:40][:1], a[:, 10:40][1:])[0, 0] == 0
    w = np.zeros((1, V))
    w[0, 59] = 1.0  # last hue bin: its blur wraps to the first hue bins, not to intensity
    sw = smooth_ordinal(w, blocks, 2.0)
    assert sw[0, 40] > 0.1 and sw[0, :40].sum() == 0
    with pytest.raises(ValueRangeError):
        smooth_ordinal(a, blocks, -1.0)
    with pytest.raises(ShapeError):
        smooth_ordinal(a, [(50, 70, False)], 1.0)


def test_fuse_matches_topics_seen_under_shifted_light_only_with_the_blur():
    """Each robot sees the same 3 habitats, but robot 2's hue and intensity words are one bin
    off (different light): bin by bin the cosine match fails, blurred it recovers the truth."""
    rng = np.random.default_rng(3)
    V, blocks = 100, ((20, 60, True), (60, 100, False))
    topics = np.zeros((3, V))
    for k in range(3):  # sparse ordinal peaks, no ORB words in common
        topics[k, 20 + rng.choice(40, 3, replace=False)] = 1.0
        topics[k, 60 + rng.choice(40, 3, replace=False)] = 1.0
    shifted = np.roll(topics[:, 20:60], 1, axis=1), np.roll(topics[:, 60:100], 1, axis=1)
    topics2 = np.hstack([topics[:, :20], *shifted])
    labels = np.array([[0, 1, 2, -1], [-1, -1, -1, -1]])
    labels2 = np.array([[-1, -1, -1, -1], [0, 1, 2, -1]])
    seen = np.where(labels >= 0, 1.0, -np.inf)
    seen2 = np.where(labels2 >= 0, 1.0, -np.inf)
    maps = [RobotMap(topics, labels, seen, ordinal_blocks=blocks),
            RobotMap(topics2, labels2, seen2, ordinal_blocks=blocks)]
    raw = fuse(maps, method="clear", ordinal_sigma=0.0)
    blurred = fuse(maps, method="clear", ordinal_sigma=2.0)
    assert len(np.unique(raw.labels[raw.labels >= 0])) == 6  # nothing matched
    assert list(blurred.correspondences[0]) == list(blurred.correspondences[1])
    assert blurred.descriptors.shape == (3, V)
    with pytest.raises(ShapeError, match="ordinal"):
        fuse([maps[0], RobotMap(topics2, labels2, seen2)])


def test_bad_descriptors_and_graphs_are_named_not_failed_in_numpy(rng):
    """Descriptors of different vocabularies, NaN descriptors or adjacencies and a threshold
    that is not a number failed inside numpy (a concatenation, an eigensolver) or float()."""
    from reefscout.errors import ValueRangeError
    from reefscout.fusion import association_graph, clear, fuse
    from reefscout.fusion.fuse import RobotMap

    D = [rng.random((4, 8)), rng.random((3, 7))]
    with pytest.raises(ShapeError, match=r"\[7, 8\] words"):
        association_graph(D)
    with pytest.raises(ValueRangeError, match="NaN"):
        association_graph([np.full((4, 8), np.nan), rng.random((3, 8))])
    with pytest.raises(ValueRangeError, match="'auto'"):
        association_graph([rng.random((4, 8)), rng.random((3, 8))], threshold="zzz")
    with pytest.raises(ValueRangeError, match="NaN"):
        clear(np.full((3, 3), np.nan), np.array([0, 1, 1]))
    with pytest.raises(ValueRangeError, match="descriptors hold NaN"):
        RobotMap(np.full((3, 8), np.nan), np.zeros((5, 5), int), np.zeros((5, 5)))

    def robot(words):
        return RobotMap(rng.random((3, words)), rng.integers(0, 3, (5, 5)), rng.random((5, 5)))

    with pytest.raises(ShapeError, match="one vocabulary"):
        fuse([robot(8), robot(9)])
    A, owner, _ = association_graph([rng.random((4, 8)), rng.random((3, 8))])
    assert A.shape == (7, 7) and list(owner) == [0] * 4 + [1] * 3
