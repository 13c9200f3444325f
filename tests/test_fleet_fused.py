"""Fleets of robots that learn their own topics: fused into one numbering (CLEAR), kept stable
from one fusion to the next, and read by the shared reward model."""

import numpy as np
import pytest

from reefscout.errors import ConfigError
from reefscout.explore.mission import MissionConfig
from reefscout.fleet import Fleet, FleetConfig, FusedSemantics, run_fleet
from reefscout.world.reef import generate_world

V = 40  # vocabulary of the stand-in topic models


@pytest.fixture(scope="module")
def world():
    return generate_world("small", 4)


def _class_words(k_true, seed=0):
    """One well-separated word distribution per true class."""
    g = np.random.default_rng(seed)
    phi = g.dirichlet(np.full(V, 0.1), size=k_true)
    return phi


class Learned:
    """A stand-in learned source: robot-specific topic numbers ``perm[class]`` (with unused
    topic slots), descriptors the class's word distribution plus robot noise, one-hot cells."""

    def __init__(self, world, perm, noise_seed, k=8, words=None):
        self.labels, self.perm, self.k = world.cell_labels, np.asarray(perm), k
        k_true = int(self.labels.max()) + 1
        words = _class_words(k_true) if words is None else words
        g = np.random.default_rng(noise_seed)
        self.phi = np.zeros((k, V))
        for c in range(k_true):
            p = words[c] + 0.02 * g.random(V)
            self.phi[self.perm[c]] = p / p.sum()
        self.Z = np.zeros((*world.grid.shape, k))

    def visit(self, cell, t):
        self.Z[cell] = 0.0
        self.Z[cell][self.perm[self.labels[cell]]] = 1.0

    def current(self):
        return self.Z

    def topic_descriptors(self):
        return self.phi, np.where(self.phi.sum(1) > 0, 100.0, 0.0)


def _perms():
    return [[0, 1, 2, 3, 4], [4, 6, 0, 2, 7], [3, 5, 1, 7, 0]]


def _slot_of_class(world, fused, cells):
    """{true class: set of slots} over ``cells`` in the fused map."""
    Z = fused.current()
    out: dict = {}
    for c in cells:
        assert Z[c].sum() == 1.0  # every seen cell: one global topic
        out.setdefault(int(world.cell_labels[c]), set()).add(int(Z[c].argmax()))
    return out


def test_fusion_gives_every_class_one_global_topic_whoever_saw_it(world):
    """Three robots number the five classes three ways and see disjoint thirds of the site:
    in the fused map each class has one global topic and no two classes share one."""
    fused = FusedSemantics([Learned(world, p, i) for i, p in enumerate(_perms())], every=1)
    views = [fused.view(i) for i in range(3)]
    R, C = world.grid.shape
    cells = [(r, c) for r in range(R) for c in range(C)]
    for cell in cells:
        views[cell[1] * 3 // C].visit(cell, 0.0)
    m = _slot_of_class(world, fused, cells)
    assert all(len(s) == 1 for s in m.values()) and len(m) == 5
    assert len({next(iter(s)) for s in m.values()}) == 5
    assert fused.k == 24 and fused.n_fusions == 1


def test_global_topics_keep_their_slots_from_one_fusion_to_the_next(world):
    """Fused every 10 cells while the robots roam: a class's slot, once given, never changes
    (the reward model's beliefs stay attached), between fusions new cells take their robot's
    topic's slot, and a class first seen late takes a slot never used before."""
    g = np.random.default_rng(1)
    fused = FusedSemantics([Learned(world, p, i) for i, p in enumerate(_perms())], every=10)
    views = [fused.view(i) for i in range(3)]
    rare = int(np.argmin(np.bincount(world.cell_labels.ravel())))
    order = [tuple(c) for c in np.argwhere(world.cell_labels != rare)]
    order = [order[i] for i in g.permutation(len(order))]
    order += [tuple(c) for c in np.argwhere(world.cell_labels == rare)]  # seen last
    first: dict = {}
    seen = []
    for n, cell in enumerate(order):
        views[n % 3].visit(cell, float(n))
        seen.append(cell)
        if n % 7 == 0 or n == len(order) - 1:
            m = _slot_of_class(world, fused, seen)
            for cls, slots in m.items():
                assert len(slots) == 1
                first.setdefault(cls, next(iter(slots)))
                assert slots == {first[cls]}, (n, cls, slots, first[cls])
    assert fused.n_fusions >= len(order) // 14  # read every 7 cells: fused every 14
    assert first[rare] not in {s for c, s in first.items() if c != rare}


def test_a_fleet_of_learned_robots_updates_one_belief_per_class(world):
    """The labels robots send about one class, whatever their own topic numbers, land on one
    belief: per global topic, the model's alpha + beta grew by exactly the answers given on
    cells of that topic, and every answered cell's topic is its class's."""
    cfg = MissionConfig(duration_s=500.0, bandwidth_bps=13_200.0, selector="ebrm",
                        reward="beta", image_features=False)  # the thesis' per-class update
    # of one-hot cells, checked below (image features would mix a footprint's topics)
    fused = FusedSemantics([Learned(world, p, i) for i, p in enumerate(_perms())], every=5)
    f = Fleet(world, cfg, FleetConfig(3, "all"), np.random.default_rng(2), semantic_map=fused)
    while f.step():
        pass
    res = f.result()
    answered = [q for q in res.queries if q["status"] == "answered"]
    assert len(answered) >= 5 and len({q["robot"] for q in answered}) >= 2
    m = _slot_of_class(world, fused, list({tuple(c) for r in res.robots for c in r.path}))
    assert all(len(s) == 1 for s in m.values())
    slot = {cls: next(iter(s)) for cls, s in m.items()}
    for q in answered:  # the topic the label was applied to is the cell's class's
        assert int(np.argmax(q["z"])) == slot[int(world.cell_labels[tuple(q["cell"])])]
    model = f.robots[0].model
    assert all(r.model is model for r in f.robots)
    counts = np.zeros(model.k)
    for q in answered:
        counts[int(np.argmax(q["z"]))] += 1
    np.testing.assert_allclose(model.alpha + model.beta - 2.0, counts)


def test_fused_fleets_refuse_what_they_cannot_fly(world):
    srcs = [Learned(world, p, i) for i, p in enumerate(_perms())]
    cfg = MissionConfig(duration_s=100.0)
    with pytest.raises(ConfigError, match="one per robot"):
        Fleet(world, cfg, FleetConfig(2), np.random.default_rng(0),
              semantic_map=FusedSemantics(srcs))
    with pytest.raises(ConfigError, match="relabel"):
        Fleet(world, MissionConfig(duration_s=100.0, relabel=True), FleetConfig(3),
              np.random.default_rng(0), semantic_map=FusedSemantics(srcs))
    with pytest.raises(ConfigError, match="FusedSemantics"):
        Fleet(world, cfg, FleetConfig(3), np.random.default_rng(0), semantic_map=srcs[0])

    class NoWords:
        k = 3

        def visit(self, cell, t): ...

        def current(self):
            return np.zeros((20, 24, 3))

    with pytest.raises(ConfigError, match="topic descriptors"):
        FusedSemantics([NoWords()])
    with pytest.raises(ConfigError, match="every"):
        FusedSemantics(srcs, every=0)
    with pytest.raises(ConfigError, match="at least one"):
        FusedSemantics([])


def test_a_fleet_of_two_full_perception_pipelines_flies_on_one_fused_map(world):
    """Rendered frames -> DeepSeeColor -> each robot's topic model -> CLEAR -> one map: every
    cell a robot flew and mapped has one global topic (cells only imaged on the way get
    theirs at the next fusion)."""
    from reefscout.explore.pipeline import PerceptionPipeline

    pipes = [PerceptionPipeline(world, width=64, height=48, calibration_frames=4,
                                calibration_iters=30, rng=np.random.default_rng(10 + i),
                                keep_images=False) for i in range(2)]
    fused = FusedSemantics(pipes, every=10)
    cfg = MissionConfig(duration_s=120.0, bandwidth_bps=13_200.0, selector="recent")
    res = run_fleet(world, cfg, FleetConfig(2, "all"), np.random.default_rng(3),
                    semantic_map=fused)
    Z = fused.current()
    mapped = [p.current().sum(-1) > 0 for p in pipes]
    for p, m in zip(pipes, mapped, strict=True):
        assert m.sum() >= p.n_frames - 4 > 20  # all but the calibration frames
    flown = np.zeros(world.grid.shape, bool)
    for r, m in zip(res.robots, mapped, strict=True):
        flown[tuple(r.path.T)] |= m[tuple(r.path.T)]
    assert flown.sum() > 40 and np.all(Z[flown].sum(-1) == 1.0)
    assert fused.n_fusions >= 2 and res.found > 0


@pytest.mark.slow  # over 30 s: make test-all
def test_the_fleet_experiment_flies_learned_fused_and_unfused_robots_paired(tmp_path):
    """`reefscout fleet reproduce --sources truth,pipeline,pipeline-unfused`: a robot alone
    is flown once with its pipeline (nothing to fuse); every source flies the same starts and
    survey; a pipeline cell's missions are the fleets its own semantic maps fly."""
    import csv

    from reefscout.experiments.fleet import fleet_cells, run_fleet_experiment

    cells = fleet_cells(("small",), (1, 2), ("all",), ("recent",), (13_200.0,),
                        duration_s=80.0, sources=("truth", "pipeline", "pipeline-unfused"))
    assert [(c.n_robots, c.source) for c in cells] == [
        (1, "truth"), (1, "pipeline"), (2, "truth"), (2, "pipeline"), (2, "pipeline-unfused")]
    out = run_fleet_experiment(tmp_path / "f", cells=cells, missions=2, seed=3, chunk=2,
                               world_seed=4)
    with (out / "missions.csv").open() as fh:
        per = list(csv.DictReader(fh))
    by = {}
    for m in per:
        by.setdefault((int(m["robots"]), m["source"]), []).append(
            (int(m["targets"]), int(m["survey_targets"])))
    for n in (1, 2):
        surveys = {tuple(s for _, s in v) for (k, _src), v in by.items() if k == n}
        assert len(surveys) == 1  # one survey per fleet size: the same starts
    world = generate_world("small", 4)
    cell = cells[3]
    again = [run_fleet(world, *cell.configs(), np.random.default_rng(
        np.random.SeedSequence(3, spawn_key=(i,))), semantic_map=cell.semantic_map(world, 3, i)
    ).found for i in range(1)]
    assert again == [a for a, _ in by[2, "pipeline"]][:1]
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["source"] for r in rows} == {c.source for c in cells}
    for r in rows:  # a gain over a survey that found nothing is undefined, not infinite
        assert np.isnan(float(r["increase_pct"])) == (float(r["survey_targets"]) == 0)
    with pytest.raises(ConfigError, match="source"):
        fleet_cells(sources=("sonar",))
