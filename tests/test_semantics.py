"""The topic model: numba sampler == numpy reference, count invariants, separation of textures,
word extraction, vocabularies, bad frames."""

import json

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from sklearn.metrics import adjusted_mutual_info_score as ami

from reefscout.camera import CameraIntrinsics
from reefscout.errors import ConfigError, InputError, ShapeError, ValueRangeError
from reefscout.frame import Frame, range_validity
from reefscout.semantics import (
    BinaryVocabulary,
    TopicModel,
    TopicModelConfig,
    WordExtractor,
    _gibbs,
    build_vocabulary,
    default_vocabulary,
)
from reefscout.semantics._gibbs_reference import (
    add_words_ref,
    reassign_words_ref,
    resample_cells_ref,
)
from reefscout.semantics.vocabulary import hamming
from reefscout.world import HabitatClass, Renderer, WorldConfig, generate_world
from reefscout.world.paths import survey_trajectory

CAM = CameraIntrinsics.from_fov(320, 240, 60.0)


def _state(rng, n_words=400, n_cells=12, K=6, V=20):
    word = rng.integers(0, V, n_words).astype(np.int32)
    cell = np.sort(rng.integers(0, n_cells, n_words)).astype(np.int32)
    nbr = np.full((n_cells, 3), -1, np.int32)
    for c in range(n_cells):  # a chain of cells: itself, left, right
        nbr[c, 0] = c
        nb = [x for x in (c - 1, c + 1) if 0 <= x < n_cells]
        nbr[c, 1:1 + len(nb)] = nb
    z = np.zeros(n_words, np.int32)
    nxt = np.full(n_words, -1, np.int32)
    head = np.full(n_cells, -1, np.int32)
    return dict(word=word, cell=cell, z=z, nxt=nxt, head=head,
                nkw=np.zeros((K, V), np.int32), nk=np.zeros(K, np.int32),
                nck=np.zeros((n_cells, K), np.int32), nbr=nbr)


def _copy(s):
    return {k: v.copy() for k, v in s.items()}


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.05, 3), st.floats(0.01, 2), st.floats(0, 5),
       st.booleans())
@example(0, 1.0, 1.0, 5e-324, True).via("subnormal gamma: u * total rounds up to total")
@example(0, 1.0, 1.0, 5e-324, False)
@example(0, 1.0, 1.0, 0.0, True)
def test_numba_sampler_matches_reference(seed, alpha, beta, gamma, hdp):
    rng = np.random.default_rng(seed)
    a = _state(rng)
    b = _copy(a)
    n, V = len(a["word"]), a["nkw"].shape[1]
    u = rng.random(n)
    args = (alpha, beta, gamma, V)
    _gibbs.add_words(0, n, a["word"], a["cell"], a["z"], a["nxt"], a["head"], a["nkw"], a["nk"],
                     a["nck"], a["nbr"], *args, u, hdp)
    add_words_ref(0, n, b["word"], b["cell"], b["z"], b["nxt"], b["head"], b["nkw"], b["nk"],
                  b["nck"], b["nbr"], *args, u, hdp)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    cells = rng.integers(0, len(a["head"]), 30).astype(np.int32)
    u2 = rng.random(n * 3)
    ja = _gibbs.resample_cells(cells, a["word"], a["z"], a["nxt"], a["head"], a["nkw"], a["nk"],
                               a["nck"], a["nbr"], *args, u2, hdp)
    jb = resample_cells_ref(cells, b["word"], b["z"], b["nxt"], b["head"], b["nkw"], b["nk"],
                            b["nck"], b["nbr"], *args, u2, hdp)
    assert ja == jb
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # invariants: every word counted once in each table
    assert a["nk"].sum() == n and a["nkw"].sum() == n and a["nck"].sum() == n
    np.testing.assert_array_equal(a["nk"], a["nkw"].sum(1))
    # dissolving topics (prune): the words of the disallowed topics move to allowed ones
    used = np.flatnonzero(a["nk"])
    allowed = np.zeros(len(a["nk"]), bool)
    allowed[rng.choice(used, max(1, len(used) // 2), replace=False)] = True
    idx = np.flatnonzero(~allowed[a["z"]]).astype(np.int32)
    u3 = rng.random(len(idx))
    kept = a["nk"][allowed].sum()
    _gibbs.reassign_words(idx, a["word"], a["cell"], a["z"], a["nkw"], a["nk"], a["nck"],
                          a["nbr"], allowed, *args, u3, hdp)
    reassign_words_ref(idx, b["word"], b["cell"], b["z"], b["nkw"], b["nk"], b["nck"], b["nbr"],
                       allowed, *args, u3, hdp)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert np.all(a["nk"][~allowed] == 0) and a["nk"].sum() == n
    assert a["nk"][allowed].sum() == kept + len(idx)
    np.testing.assert_array_equal(a["nk"], a["nkw"].sum(1))
    np.testing.assert_array_equal(a["nk"], a["nck"].sum(0))


def _two_texture_world(seed=0):
    classes = (HabitatClass("sand", 0, 6.0, 0, 0, "sand"),
               HabitatClass("seagrass", 0.45, 3.0, 0.0, 0, "seagrass"))
    return generate_world(WorldConfig("two", 16.0, 12.0, classes, bathy_amplitude_m=0.3,
                                      tint_amplitude=0.0), seed)


@pytest.fixture(scope="module")
def two_texture_run():
    w = _two_texture_world(1)
    r = Renderer(w, "clear", CAM)
    traj = survey_trajectory(w, 70, altitude_m=3.0, spacing_m=2.0)
    rng = np.random.default_rng(1)
    # the sampler's check, on the first version's words (hue, intensity; AMI 0.909): the
    # default chroma + texture words split these two rendered textures into 6 topics (AMI
    # 0.877, docs/guide/semantics.md); tests/test_words.py checks those words
    m = TopicModel(w.grid, rng=np.random.default_rng(1),
                   extractor=WordExtractor(colour="hue", texture=False))
    reports = []
    for i in range(len(traj)):
        reports.append(m.observe(r.render(traj.pose(i), rng, float(traj.t_s[i]))))
        m.refine(max_sweeps=6)
    return w, m, reports


def test_two_textures_are_separated(two_texture_run):
    w, m, _ = two_texture_run
    m.check_counts()
    smap = m.semantic_map(w.cell_labels)
    obs = smap.observed
    assert obs.mean() > 0.8
    assert ami(w.cell_labels[obs], smap.labels()[obs], average_method="max") > 0.9


def test_counts_and_outputs_stay_consistent(two_texture_run, tmp_path):
    w, m, reports = two_texture_run
    assert m.n_words == sum(r.n_words for r in reports)
    assert m.nck[: m.n_cells].sum() == m.n_words == m.nk.sum()
    phi = m.descriptors()
    assert phi.shape == (m.n_topics, m.V)
    np.testing.assert_allclose(phi.sum(1), 1)
    assert len(m.topic_history) == len(reports) and max(m.topic_history) <= m.config.k_max
    cp = m.cell_perplexity()
    assert cp.shape == w.grid.shape and np.all(cp[np.isfinite(cp)] >= 1)
    # against the definition word by word: exp(-mean log p(w | cell)) over each cell's words
    ids, cells = m.word[: m.n_words], m.cell[: m.n_words]
    th = m._theta(cells)
    phi = (m.nkw[:, ids].T + m.config.beta) / (m.nk + m.V * m.config.beta)
    logp = np.log((th * phi).sum(1))
    flat = w.grid.ravel(m.cell_rc[cells])
    ref = np.full(w.grid.n_cells, np.nan)
    for c in np.unique(flat):
        ref[c] = np.exp(-logp[flat == c].mean())
    np.testing.assert_allclose(cp.reshape(-1), ref, rtol=1e-12)
    # surprise: the first frame is a pure guess (perplexity = V), later frames less surprising
    assert reports[0].perplexity == pytest.approx(m.V, rel=0.5)
    assert np.nanmedian([r.perplexity for r in reports[-10:]]) < reports[0].perplexity
    # save / load round trip, then keep going
    m.save(tmp_path / "model")
    m2 = TopicModel.load(tmp_path / "model", rng=np.random.default_rng(0))
    assert m2.extractor.settings() == m.extractor.settings() and m2.config == m.config
    custom = TopicModel(w.grid, extractor=WordExtractor(min_saturation=40, thumb_width=16,
                                                        colour="hue", texture=False))
    custom.save(tmp_path / "custom")
    assert TopicModel.load(tmp_path / "custom").extractor.settings() == \
        custom.extractor.settings()
    # a file from before the saturation gate and pruning loads with neither
    side = tmp_path / "custom.json"
    meta = json.loads(side.read_text())
    del meta["extractor"], meta["config"]["min_topic_words"]
    side.write_text(json.dumps(meta))
    old = TopicModel.load(tmp_path / "custom")
    assert old.extractor.min_saturation == 0 and old.config.min_topic_words == 0
    np.testing.assert_array_equal(m2.semantic_map().labels(), m.semantic_map().labels())
    m2.check_counts()
    m2.sweep(1)
    m2.check_counts()


def test_word_extraction_layout(small_world, rng):
    """The first version's words (``colour="hue"``): ORB, hue and intensity blocks."""
    ex = WordExtractor(colour="hue", texture=False)
    f = Renderer(small_world, "clear", CAM).render(survey_trajectory(small_world, 3).pose(1),
                                                   rng)
    words = ex(f.image)
    assert ex.V == 256 + 180 + 256
    assert words.ids.min() >= 0 and words.ids.max() < ex.V
    th = 32 * round(240 * 32 / 320) / 32  # thumbnail 32 x 24
    n_thumb = int(32 * th)
    assert np.sum(words.ids >= 256) == 2 * n_thumb
    hue = words.ids[(words.ids >= 256) & (words.ids < 436)] - 256
    assert hue.max() < 180
    assert np.all((words.uv[:, 0] >= -0.5) & (words.uv[:, 0] < 320))


def test_grey_pixels_give_no_hue_words():
    """Left half grey (saturation 0), right half pure red (hue 0, saturation 255): with a
    saturation gate only the red half has hue words, all of hue 0; intensity words stay."""
    img = np.zeros((48, 64, 3), np.float32)
    img[:, :32] = 0.5
    img[:, 32:, 0] = 0.8
    n_thumb = 32 * 24
    for gate, n_hue in ((0, n_thumb), (1, n_thumb // 2), (255, n_thumb // 2)):
        ex = WordExtractor(use_orb=False, min_saturation=gate, colour="hue", texture=False)
        w = ex(img)
        hue = (w.ids >= ex.offsets["hue"]) & (w.ids < ex.offsets["intensity"])
        assert hue.sum() == n_hue and (~hue).sum() == n_thumb  # intensity words unchanged
        if gate:
            assert np.all(w.uv[hue, 0] > 31) and np.all(w.ids[hue] == ex.offsets["hue"])
    for bad in (-1, 256):
        with pytest.raises(InputError):
            WordExtractor(min_saturation=bad)


def test_vocabulary_kmedians(rng):
    # three well separated binary clusters are recovered
    protos = rng.integers(0, 256, (3, 32), dtype=np.uint8)
    bits = np.unpackbits(np.repeat(protos, 100, axis=0), axis=1)
    flip = rng.random(bits.shape) < 0.03
    d = np.packbits(bits ^ flip, axis=1)
    v = build_vocabulary(d, 3, np.random.default_rng(0))
    dist = hamming(v.centres, protos)
    assert np.sort(dist.min(1)).tolist() == [0, 0, 0]
    q = v.quantise(d)
    assert len(np.unique(q)) == 3
    np.testing.assert_array_equal(q, np.argmin(hamming(d, v.centres), axis=1))
    assert default_vocabulary().size == 256
    with pytest.raises(ShapeError):
        BinaryVocabulary(np.zeros((3, 16), np.uint8))


def test_hdp_prior_bounds_topic_growth(small_world, rng):
    """With global topic weights, births get rarer as words accumulate: fewer topics than the
    flat prior's, which fills K_max."""
    r = Renderer(small_world, "coastal", CAM)
    traj = survey_trajectory(small_world, 40)
    frames = [r.render(traj.pose(i), rng, float(traj.t_s[i])) for i in range(len(traj))]
    counts = {}
    for prior in ("flat", "hdp"):
        m = TopicModel(small_world.grid, TopicModelConfig(prior=prior, alpha=5.0,
                                                          gamma=400.0 if prior == "hdp" else 5,
                                                          min_topic_words=0),
                       rng=np.random.default_rng(0))
        for f in frames:
            m.observe(f)
            m.refine(max_sweeps=4)
        m.check_counts()
        counts[prior] = m.n_topics
    assert counts["hdp"] < counts["flat"]
    with pytest.raises(InputError):
        TopicModelConfig(prior="pitman-yor")


def test_pruning_keeps_topics_with_evidence(small_world, rng):
    """prune(m) empties exactly the topics below m words (never the largest), moves their words
    to kept topics with consistent counts, and a model with ``min_topic_words`` never ends a
    refinement with a few-word topic."""
    r = Renderer(small_world, "coastal", CAM)
    traj = survey_trajectory(small_world, 30)
    frames = [r.render(traj.pose(i), rng, float(traj.t_s[i])) for i in range(len(traj))]
    m = TopicModel(small_world.grid, TopicModelConfig(min_topic_words=0),
                   rng=np.random.default_rng(0))
    for f in frames:
        m.observe(f)
        m.refine(max_sweeps=4)
    nk = m.nk.copy()
    small = (nk > 0) & (nk < 300)
    small[np.argmax(nk)] = False
    assert small.sum() >= 2, "the flat birth term should leave few-word topics here"
    labels_before = m.z[: m.n_words].copy()
    assert m.prune(300) == small.sum()
    m.check_counts()
    assert np.all(m.nk[small] == 0) and m.nk.sum() == nk.sum() == m.n_words
    moved = small[labels_before]
    np.testing.assert_array_equal(m.z[: m.n_words][~moved], labels_before[~moved])
    assert np.all(nk[m.z[: m.n_words][moved]] >= 300)
    assert m.topic_history[-1] == m.n_topics == np.count_nonzero(nk) - small.sum()
    n_before = m.n_topics
    assert m.prune(10**9) == n_before - 1 and m.n_topics == 1  # all into the largest
    m.check_counts()

    mp = TopicModel(small_world.grid, TopicModelConfig(min_topic_words=300),
                    rng=np.random.default_rng(0))
    for f in frames:
        mp.observe(f)
        mp.refine(max_sweeps=4)
        live = mp.nk[mp.nk > 0]
        assert np.all(live[live != live.max()] >= 300)
        assert mp.topic_history[-1] == mp.n_topics
    mp.check_counts()
    assert mp.n_topics < np.count_nonzero(nk)
    with pytest.raises(InputError):
        TopicModelConfig(min_topic_words=-1)
    with pytest.raises(InputError):
        mp.prune(-5)


def test_height_bins_split_cells_and_link_neighbours(small_world, rng, tmp_path):
    """With ``z_bin_m`` each (row, col) column of cells splits by the words' world height;
    neighbourhoods span z +- 1 and (row, col) +- radius, symmetrically; the 2-D map is the
    same footprint; files with the older 3-column cell keys load with z bin 0."""
    r = Renderer(small_world, "coastal", CAM)
    traj = survey_trajectory(small_world, 6)
    frames = [r.render(traj.pose(i), rng, float(traj.t_s[i])) for i in range(len(traj))]
    flat = TopicModel(small_world.grid, rng=np.random.default_rng(0))
    tall = TopicModel(small_world.grid, TopicModelConfig(z_bin_m=0.05),
                      rng=np.random.default_rng(0))
    for f in frames:
        flat.observe(f)
        tall.observe(f)
        tall.refine(max_sweeps=2)
    tall.check_counts()
    assert np.all(flat.cell_key[:, 1] == 0)
    assert tall.n_cells > flat.n_cells
    assert {tuple(k) for k in tall.cell_rc.tolist()} == {tuple(k) for k in flat.cell_rc.tolist()}
    np.testing.assert_array_equal(tall.semantic_map().observed, flat.semantic_map().observed)
    key = tall.cell_key[: tall.n_cells]
    for c in range(tall.n_cells):
        nb = tall.nbr[c][tall.nbr[c] >= 0]
        assert nb[0] == c
        d = np.abs(key[nb] - key[c])
        assert np.all(d[:, 0] == 0) and np.all(d[:, 1:] <= 1)
        for o in nb[1:]:
            assert c in tall.nbr[o]
    # every pair of existing cells within the offsets is linked (brute force)
    diff = np.abs(key[:, None] - key[None])
    close = (diff[..., 0] == 0) & np.all(diff[..., 1:] <= 1, axis=-1)
    linked = np.zeros_like(close)
    for c in range(tall.n_cells):
        linked[c, tall.nbr[c][tall.nbr[c] >= 0]] = True
    np.testing.assert_array_equal(linked, close)
    flat.save(tmp_path / "old")
    with np.load(tmp_path / "old.npz") as z:
        arrays = dict(z)
    arrays["cell_key"] = arrays["cell_key"][:, [0, 2, 3]]
    np.savez_compressed(tmp_path / "old.npz", **arrays)
    meta = json.loads((tmp_path / "old.json").read_text())
    meta["arrays"]["cell_key"]["shape"] = list(arrays["cell_key"].shape)
    (tmp_path / "old.json").write_text(json.dumps(meta))
    back = TopicModel.load(tmp_path / "old")
    np.testing.assert_array_equal(back.cell_key, flat.cell_key)
    with pytest.raises(InputError):
        TopicModelConfig(z_bin_m=-1.0)


def test_bad_frames_raise_clear_errors(small_world, rng):
    m = TopicModel(small_world.grid)
    img = np.zeros((50, 60, 3), np.float32)
    r, v = range_validity(np.full((50, 60), 3.0))
    with pytest.raises(ValueRangeError, match="pose"):
        m.observe(Frame(img, r, v))
    f = Renderer(small_world, "clear", CAM).render(survey_trajectory(small_world, 2).pose(0),
                                                   rng)
    rz, vz = range_validity(np.zeros(f.shape))
    with pytest.raises(ValueRangeError, match="no valid range"):
        m.observe(Frame(f.image, rz, vz, f.pose, f.intrinsics))
    with pytest.raises(InputError):
        m.observe("not a frame")
    with pytest.raises(ShapeError, match="8x8"):
        WordExtractor()(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ConfigError, match="n=-2"):
        m.sweep(-2)
    # a featureless (black) frame gives only thumbnail words, and no crash
    rep = m.observe(Frame(np.zeros_like(f.image), f.range_m, f.valid, f.pose, f.intrinsics))
    assert rep.n_words > 0
    m.check_counts()


def test_memory_grows_linearly_with_words(small_world, rng):
    r = Renderer(small_world, "clear", CAM)
    traj = survey_trajectory(small_world, 12)
    m = TopicModel(small_world.grid, rng=np.random.default_rng(0))
    assert m.bytes_per_word == 16  # four int32 arrays per word
    sizes = []
    for i in range(len(traj)):
        m.observe(r.render(traj.pose(i), rng, float(traj.t_s[i])))
        sizes.append((m.n_words, m.n_words * m.bytes_per_word + m.nkw.nbytes
                      + m.n_cells * (m.nck.itemsize * m.config.k_max)))
    n, b = np.array(sizes, float).T
    slope = np.polyfit(n, b, 1)[0]
    assert 16 <= slope < 16 + 10  # per-cell tables add a little per word (cells ~ area)


def test_frozen_words_keep_their_counts_and_memory_stays_bounded(two_texture_run, tmp_path):
    """With max_words the model keeps at most that many live words however long the survey;
    frozen words stay in every count table (the map, the neighbourhood mixtures and the
    topic-word counts), so the counts still add up; a cap never reached changes nothing; a
    save / load round trip keeps the frozen tallies."""
    w, ref, reports = two_texture_run
    cap = 3 * max(r.n_words for r in reports)
    big = TopicModel(w.grid, TopicModelConfig(max_words=ref.n_words),
                     rng=np.random.default_rng(1),
                     extractor=WordExtractor(colour="hue", texture=False))
    r = Renderer(w, "clear", CAM)
    traj = survey_trajectory(w, 70, altitude_m=3.0, spacing_m=2.0)
    rng = np.random.default_rng(1)
    for i in range(len(traj)):
        big.observe(r.render(traj.pose(i), rng, float(traj.t_s[i])))
        big.refine(max_sweeps=6)
    assert big.n_frozen == 0 and np.array_equal(big.z[: big.n_words], ref.z[: ref.n_words])
    r = Renderer(w, "clear", CAM)
    traj = survey_trajectory(w, 70, altitude_m=3.0, spacing_m=2.0)
    rng = np.random.default_rng(1)
    m = TopicModel(w.grid, TopicModelConfig(max_words=cap), rng=np.random.default_rng(1),
                   extractor=WordExtractor(colour="hue", texture=False))
    live_max, seen = 0, 0
    for i in range(len(traj)):
        rep = m.observe(r.render(traj.pose(i), rng, float(traj.t_s[i])))
        m.refine(max_sweeps=6)
        seen += rep.n_words
        live_max = max(live_max, m.n_words)
        assert m.n_words + m.n_frozen == seen == m.nk.sum()
    m.check_counts()
    assert m.n_frozen > seen / 2 and live_max <= cap
    assert seen > len(m.word) == 1 << 16  # the word arrays never grew past their first size
    # frozen cells are still on the map, with their counts
    smap = m.semantic_map(w.cell_labels)
    obs = smap.observed
    np.testing.assert_array_equal(obs, ref.semantic_map().observed)
    # only ~3 of 70 frames stay live: the map is worse than the unbounded one (measured AMI
    # 0.755 against 0.909) but far from chance
    assert ami(w.cell_labels[obs], smap.labels()[obs], average_method="max") > 0.5
    # freezing is exact bookkeeping: freezing everything but the last frame changes no count
    before = (m.nck[: m.n_cells].copy(), m.nkw.copy())
    m.freeze(0)
    m.check_counts()
    assert np.array_equal(before[0], m.nck[: m.n_cells]) and np.array_equal(before[1], m.nkw)
    assert np.all(m.head[m._recent] >= 0)  # the last frame's cells stay live
    # the frozen tallies grow with the cell tables (a survey reaching new ground after a
    # freeze): nothing lost, counts still add up, and a save holds every cell's tally
    tallies = m.frozen_nck[: m.n_cells].copy()
    m._alloc_cells(2 * len(m.head))
    assert len(m.frozen_nck) == len(m.head)
    np.testing.assert_array_equal(m.frozen_nck[: m.n_cells], tallies)
    m.check_counts()
    m.save(tmp_path / "frozen")
    back = TopicModel.load(tmp_path / "frozen")
    back.check_counts()
    assert back.n_frozen == m.n_frozen
    back.sweep(1)
    back.check_counts()


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.sampled_from([3, 1000, 2**40]))
def test_cell_keys_unique_as_numpy_does(seed, n, span):
    """The one-int64-per-row unique of cell keys gives numpy's ``unique(axis=0)`` rows and
    inverse exactly, with negative z bins and with ranges too wide to pack (the fallback)."""
    from reefscout.semantics.model import _unique_rows

    rng = np.random.default_rng(seed)
    keys = rng.integers(-span, span, (n, 4))
    keys[:, 0] = keys[0, 0]  # one time bin per frame, as observe() makes them
    keys = np.concatenate([keys, keys[rng.integers(0, n, n // 2)]])  # repeats
    got_u, got_inv = _unique_rows(keys)
    want_u, want_inv = np.unique(keys, axis=0, return_inverse=True)
    np.testing.assert_array_equal(got_u, want_u)
    np.testing.assert_array_equal(got_inv.reshape(-1), want_inv.reshape(-1))


def test_frame_perplexity_is_the_mean_surprise_of_its_words(two_texture_run):
    """The compiled frame perplexity against its definition in numpy: ``exp(-mean log p)``,
    ``p(w) = sum_k theta_ck phi_kw`` over each word's cell (also one with no words yet, past
    the model's cells: theta is then alpha-smoothed, uniform over the active topics)."""
    _, m, _ = two_texture_run
    ids = m.word[: m.n_words][::7]
    cells = m.cell[: m.n_words][::7].copy()
    order = np.argsort(cells, kind="stable")
    ids, cells = ids[order], cells[order]
    assert m.n_cells < len(m.head)  # a spare, empty cell
    cells[-5:] = m.n_cells
    th = m._theta(cells)
    phi = (m.nkw[:, ids].T + m.config.beta) / (m.nk + m.V * m.config.beta)
    p = np.where(th.sum(1) > 0, (th * phi).sum(1), 1.0 / m.V)
    assert m._perplexity(ids, cells) == pytest.approx(np.exp(-np.mean(np.log(p))), rel=1e-12)
