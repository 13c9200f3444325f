"""StreamCalibration: a DeepSeeColor refitted along a stream on a uniform sample of the frames
seen (issue #26, item 5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reefscout.color import DeepSeeColor
from reefscout.color.scenes import make_scene
from reefscout.color.stream import StreamCalibration
from reefscout.errors import ConfigError, CorruptFileError, ShapeError
from reefscout.world.fields import smooth_colour_image


def _tagged(i: int) -> tuple[np.ndarray, np.ndarray]:
    """A 2 x 2 frame whose colour names it (frame i has red = i / 1000)."""
    img = np.full((2, 2, 3), 0.5, np.float32)
    img[..., 0] = i / 1000
    return img, np.full((2, 2), 2.0, np.float32)


def test_refits_at_geometric_frame_counts_and_freezes_without_growth():
    cal = StreamCalibration(first_frames=3, iters=1, growth=2.0, keep_frames=4)
    fitted = [n + 1 for n in range(25) if cal.add(*_tagged(n))]
    assert fitted == [3, 6, 12, 24] and cal.n_fits == 4
    frozen = StreamCalibration(first_frames=3, iters=1, growth=None, keep_frames=4)
    assert [n + 1 for n in range(25) if frozen.add(*_tagged(n))] == [3]
    odd = StreamCalibration(first_frames=1, iters=1, growth=1.1, keep_frames=2)
    # ceil(n * 1.1) is n + 1 for small n: a fit at every frame, never twice at one count
    assert [n + 1 for n in range(5) if odd.add(*_tagged(n))] == [1, 2, 3, 4, 5]


def _frame(i: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3 x 4 frame named by its red (i / 1000), some of its pixels invalid."""
    img = np.full((3, 4, 3), 0.5, np.float32)
    img[..., 0] = i / 1000
    return img, np.full((3, 4), 2.0, np.float32), rng.random((3, 4)) > 0.3


def _same_calibration(a: StreamCalibration, b: StreamCalibration) -> None:
    assert a.n_frames == b.n_frames and a.n_fits == b.n_fits
    assert a.rng.bit_generator.state == b.rng.bit_generator.state
    assert len(a.kept_frames) == len(b.kept_frames)
    for x, y in zip(a.kept_frames, b.kept_frames, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)


def test_offer_reads_only_what_the_reservoir_keeps_and_keeps_what_add_keeps():
    """``offer(load)`` against ``add`` on the same 60 frames (reservoir of 5, subsampled to
    4 pixels, so the generator draws both places and pixels): the same reservoir, counters
    and generator state after every frame, and ``load`` called exactly at the frames where
    ``add`` stored one (a slot's array replaced); then the same fit.  A frame that cannot be
    read (``load`` returns None) where the reservoir would have kept it leaves the state as
    ``add`` without that frame does (its draw taken back)."""
    kw = dict(first_frames=61, iters=3, growth=None, keep_frames=5, pixels_per_frame=4)
    frames = [_frame(i, np.random.default_rng([i, 5])) for i in range(60)]
    a = StreamCalibration(**kw, rng=np.random.default_rng(3))
    b = StreamCalibration(**kw, rng=np.random.default_rng(3))
    stored, loaded = [], []
    for f in frames:
        before = [id(k[0]) for k in a.kept_frames]
        a.add(*f)
        after = [id(k[0]) for k in a.kept_frames]
        stored.append(len(after) > len(before) or after != before)
        calls = []
        b.offer(lambda f=f, calls=calls: calls.append(1) or f)
        loaded.append(bool(calls))
        _same_calibration(a, b)
    assert loaded == stored and 5 < sum(loaded) < 60  # 5 (1 + ln 12) ~ 17 expected
    assert a.finish() and b.finish()
    assert a.model.water() == b.model.water() and a.model.exposure == b.model.exposure

    # unreadable where a place was drawn: frame 40 if kept, else the first late one kept
    late = next(i for i in range(40, 60) if stored[i])
    c = StreamCalibration(**kw, rng=np.random.default_rng(3))
    d = StreamCalibration(**kw, rng=np.random.default_rng(3))
    for i, f in enumerate(frames):
        if i != late:
            c.add(*f)
        d.offer(lambda f=f, i=i: None if i == late else f)
        if i >= late:
            _same_calibration(c, d)


def test_a_reservoir_smaller_than_the_first_frames_samples_them_for_one_fit():
    """``first_frames`` = a whole sequence, ``growth=None``: one fit, on ``keep_frames``
    subsampled frames drawn uniformly from all of it (``color stream --pooled``)."""
    cal = StreamCalibration(first_frames=10, iters=2, growth=None, keep_frames=3,
                            pixels_per_frame=2)
    fitted = [n + 1 for n in range(12) if cal.add(*_tagged(n))]
    assert fitted == [10] and len(cal.kept_frames) == 3
    assert all(c.shape == (1, 2, 3) for c, _, _ in cal.kept_frames)  # subsampled throughout


def test_reservoir_is_a_uniform_sample_of_the_stream():
    """Algorithm R: after n frames each was kept with probability K / n.  Over R streams the
    count of each frame is Binomial(R, K / n); the tolerance is 4.5 standard deviations.
    (No fit within the stream: the sampling is the same before and after one, and 1500 fits
    would be most of the test's time.)"""
    n, K, R = 12, 3, 1500
    counts = np.zeros(n)
    rng = np.random.default_rng(7)
    for _ in range(R):
        cal = StreamCalibration(first_frames=n + 1, iters=1, growth=1e9, keep_frames=K,
                                rng=rng)
        for i in range(n):
            cal.add(*_tagged(i))
        kept = [round(float(c[0, 0, 0]) * 1000) for c, _, _ in cal.kept_frames]
        assert len(kept) == K == len(set(kept))
        counts[kept] += 1
    p = K / n
    assert np.abs(counts / R - p).max() < 4.5 * np.sqrt(p * (1 - p) / R)


def test_refit_removes_the_bias_of_first_frames_without_dark_pixels():
    """The first frames hold no dark pixel, so the backscatter loss (Eq. 4.2.4) takes the
    envelope ``B + J_min A`` (J_min = 0.45) for the backscatter; a frozen model keeps that
    bias.  Later frames have black columns at every range: the refit on the reservoir, which
    holds both, finds the true ``B(z)`` (the k -> inf optimum with black pixels, as in
    test_color's noise-free check, to the subsample's tolerance)."""
    rng = np.random.default_rng(3)
    zz = np.linspace(1, 8, 50)
    cal = StreamCalibration(first_frames=3, iters=800, growth=2.0, keep_frames=6,
                            rng=np.random.default_rng(0))
    errors = []
    for i in range(6):
        J = smooth_colour_image((120, 160), rng)
        if i < 3:
            J = 0.45 + 0.45 * J
        else:
            J[:, ::11] = 0.0
        sc = make_scene(J, "hard", rng, read_sigma=0.0, bits=0)
        if cal.add(sc.image, sc.range_m):
            errors.append(np.abs(cal.model.water().backscatter(zz)
                                 - sc.water.backscatter(zz)).max())
    frozen_bound = (0.45 * sc.water.attenuation(zz)).max(0).min()  # the bias at its smallest
    assert cal.n_fits == 2
    assert errors[0] > 0.5 * frozen_bound > 0.05
    assert errors[1] < 0.02


def test_start_is_copied_with_its_grey_reference_and_left_unchanged():
    start = DeepSeeColor()
    start.white_balance = np.array([1.2, 1.0, 0.8])
    before = start.water()
    cal = StreamCalibration(start=start, first_frames=2, iters=5)
    for i in range(2):
        cal.add(*_tagged(100 + i))
    assert cal.model is not start and start.water() == before and start.n_updates == 0
    assert cal.model.n_updates == 5
    np.testing.assert_array_equal(cal.model.white_balance, [1.2, 1.0, 0.8])


def test_short_stream_finishes_and_bad_settings_are_refused():
    cal = StreamCalibration(first_frames=5, iters=2)
    assert not cal.finish()  # nothing seen
    cal.add(*_tagged(1))
    assert cal.model is None and cal.finish() and cal.model is not None and not cal.finish()
    for kw, word in [({"growth": 1.0}, "growth"), ({"growth": float("inf")}, "growth"),
                     ({"iters": 0}, "iters"), ({"pixels_per_frame": -1}, "pixels_per_frame")]:
        with pytest.raises(ConfigError, match=word):
            StreamCalibration(**kw)
    with pytest.raises(ShapeError, match="range map"):
        cal.add(np.zeros((2, 2, 3)), np.ones((3, 2)))
    assert cal.n_frames == 1  # a refused frame is not counted


def test_saved_and_loaded_calibration_goes_on_as_an_uninterrupted_one(tmp_path):
    rng = np.random.default_rng(5)
    frames = [make_scene(smooth_colour_image((40, 50), rng), "hard", rng) for _ in range(9)]
    kw = dict(first_frames=2, iters=20, growth=2.0, keep_frames=3, pixels_per_frame=300)
    whole = StreamCalibration(**kw, rng=np.random.default_rng(1))
    for sc in frames:
        whole.add(sc.image, sc.range_m)
    part = StreamCalibration(**kw, rng=np.random.default_rng(1))
    for sc in frames[:5]:
        part.add(sc.image, sc.range_m)
    part = StreamCalibration.load(part.save(tmp_path / "cal"))
    for sc in frames[5:]:
        part.add(sc.image, sc.range_m)
    assert (part.n_frames, part.n_fits, part.next_fit_at) == (9, 3, 16) == (  # fits at 2, 4 and 8
        whole.n_frames, whole.n_fits, whole.next_fit_at)
    assert part.model.water() == whole.model.water()  # fitted at 8, after the load
    assert part.first_model.water() == whole.first_model.water() != whole.model.water()
    (tmp_path / "cal" / "calibration.json").write_text("{")
    with pytest.raises(CorruptFileError, match="stream calibration"):
        StreamCalibration.load(tmp_path / "cal")


def test_survey_map_refuses_a_bad_calibration_growth_before_any_work(tmp_path):
    from reefscout.experiments.survey_map import map_survey

    with pytest.raises(ConfigError, match="growth"):
        map_survey(object(), tmp_path / "out", calibration_growth=0.5)
    assert not (tmp_path / "out").exists()


def test_first_model_is_kept_through_refits_and_a_save():
    cal = StreamCalibration(first_frames=2, iters=3, growth=2.0, keep_frames=4)
    for i in range(2):
        cal.add(*_tagged(10 + i))
    first = cal.first_model
    # the model shown is the first fit with its highlight exposure; the first keeps the
    # losses' own (what the map is built on)
    assert first is not cal.model and first.exposure == 1.0
    assert first.water() == cal.model.water()
    for i in range(2, 5):
        cal.add(*_tagged(10 + i))
    assert cal.n_fits == 2 and cal.first_model is first and cal.model is not first
    assert (first.dark_quantile, first.bright_quantile) == (None, None)
    assert (cal.model.dark_quantile, cal.model.bright_quantile) == (0.995, 0.995)
    bare = StreamCalibration(first_frames=2, iters=3, growth=2.0, keep_frames=4,
                             highlights=None, shadows=None)
    for i in range(2):
        bare.add(*_tagged(10 + i))
    assert bare.first_model is bare.model


def test_highlight_exposure_keeps_every_kept_frame_below_its_clipping_budget(tmp_path):
    """After each fit at most ``1 - highlights`` of every kept frame's pixels correct above 1
    (unclipped), the exposure only ever lowers the gain, and it travels with a save."""
    rng = np.random.default_rng(4)
    cal = StreamCalibration(first_frames=3, iters=20, growth=2.0, keep_frames=4,
                            pixels_per_frame=500, highlights=0.99, rng=rng)
    for _ in range(7):  # dark frames with bright patches: the exposure target (a mean
        # brightness of 0.5) over-exposes their highlights
        J = smooth_colour_image((40, 50), rng) * 0.2 + 0.05
        J[rng.random((40, 50)) < 0.1] = 0.9
        sc = make_scene(J, "coastal", rng, near_m=1.5, far_m=4.0, gray_levels=())
        cal.add(sc.image, sc.range_m)
        if cal.model is None:
            continue
        assert 0 < cal.model.exposure <= 1
        for c, z, v in cal.kept_frames:
            res = cal.model.correct(c, z, valid=v, intermediates=True)
            above = ((res.direct * res.gain)[v].max(1) > 1 + 1e-5).mean()
            assert above <= 0.01 + 1e-9
    assert cal.model.exposure < 1  # these frames needed it
    back = StreamCalibration.load(cal.save(tmp_path / "cal"))
    assert back.highlights == 0.99 and back.model.exposure == pytest.approx(cal.model.exposure)
    assert back.first_model.exposure == 1.0


def test_highlights_is_validated():
    for bad in (0.0, 1.5, "0.9"):
        with pytest.raises(ConfigError, match="highlights"):
            StreamCalibration(highlights=bad)
    for bad in (0.0, 1.5, "0.9", True):
        with pytest.raises(ConfigError, match="shadows"):
            StreamCalibration(shadows=bad)


def test_shadows_bound_the_backscatter_of_a_frame_darker_than_the_kept_ones(tmp_path):
    """Fitted on bright frames, the backscatter takes their darkest pixels; a later, darker
    frame would correct below 0 in more than the budget without ``shadows``, and is held to
    it with; the setting travels with a save (the first model stays without it)."""
    rng = np.random.default_rng(5)
    cal = StreamCalibration(first_frames=3, iters=40, growth=None, keep_frames=4,
                            pixels_per_frame=800, shadows=0.99, rng=rng)
    for _ in range(3):  # bright sand
        J = smooth_colour_image((40, 50), rng) * 0.3 + 0.6
        sc = make_scene(J, "coastal", rng, near_m=1.5, far_m=5.0, gray_levels=())
        cal.add(sc.image, sc.range_m)
    J = smooth_colour_image((40, 50), rng) * 0.1 + 0.02  # dark reef
    dark = make_scene(J, "coastal", rng, near_m=1.5, far_m=5.0, gray_levels=())
    res = cal.model.correct(dark.image, dark.range_m)
    assert min(res.backscatter_scale) < 1
    assert (res.J <= 0).any(-1).mean() <= 0.01
    cal.model.dark_quantile = None
    assert (cal.model.correct(dark.image, dark.range_m).J <= 0).any(-1).mean() > 0.01
    cal.model.dark_quantile = 0.99
    back = StreamCalibration.load(cal.save(tmp_path / "cal"))
    assert back.shadows == 0.99 and back.model.dark_quantile == 0.99
    assert back.first_model.dark_quantile is None


def test_pipeline_maps_the_first_fit_and_shows_the_current_one():
    """``map_colour="first"``: the topic model's frames are corrected by the first fit all
    mission long (one colour per surface for the words), the thumbnails by the refitted
    model; ``"current"`` maps with the refitted one too."""
    from reefscout.explore.pipeline import PerceptionPipeline
    from reefscout.world import generate_world

    def thumb(dsc, f):
        J = dsc.correct(f.image[::2, ::2], f.range_m[::2, ::2], valid=f.valid[::2, ::2]).J
        return (np.clip(J, 0, 1) * 255).astype(np.uint8)

    world = generate_world("small", 3)
    cells = [(r, c) for r in range(2, 5) for c in range(2, 5)]
    for mode in ("first", "current"):
        p = PerceptionPipeline(world, width=80, height=60, calibration_frames=2,
                               calibration_iters=5, refine_sweeps=1, map_colour=mode,
                               rng=np.random.default_rng(2))
        frames = []
        add = p.add
        p.add = lambda f, c=None, add=add, frames=frames: (frames.append(f), add(f, c))
        for i, cell in enumerate(cells[:5]):
            p.visit(cell, float(i))
        assert p.calibration.n_fits == 2  # fitted at 2 and 4 frames
        assert p.dsc is p.calibration.model is not p.calibration.first_model
        assert p._map_dsc is (p.calibration.first_model if mode == "first" else p.dsc)
        shown = p.images[cells[4]][1]
        np.testing.assert_array_equal(shown, thumb(p.dsc, frames[4]))
        assert not np.array_equal(shown, thumb(p.calibration.first_model, frames[4]))
    with pytest.raises(ConfigError, match="map_colour"):
        PerceptionPipeline(world, map_colour="latest")


def test_thumbnail_is_the_kept_jpeg_corrected_by_the_model_of_now():
    from reefscout.errors import InputError
    from reefscout.explore.pipeline import PerceptionPipeline
    from reefscout.io.jpeg import decode_jpeg
    from reefscout.world import generate_world

    world = generate_world("small", 3)
    p = PerceptionPipeline(world, width=80, height=60, calibration_frames=2,
                           calibration_iters=5, refine_sweeps=1, rng=np.random.default_rng(2))
    frames = []
    add = p.add
    p.add = lambda f, c=None: (frames.append(f), add(f, c))
    cells = [(2, 2), (2, 3), (3, 3), (3, 4), (4, 4)]
    for i, cell in enumerate(cells):
        p.visit(cell, float(i))
    assert p.calibration.n_fits == 2
    jpeg, at_the_time = p.images[cells[0]]  # taken before the refit at 4 frames
    f = frames[0]
    raw = decode_jpeg(jpeg)[::2, ::2]
    now = p.dsc.correct(raw, f.range_m[::2, ::2].astype(np.float16).astype(np.float32),
                        valid=f.valid[::2, ::2]).J
    got = p.thumbnail(cells[0])
    np.testing.assert_array_equal(got, (np.clip(now, 0, 1) * 255).astype(np.uint8))
    assert got.shape == at_the_time.shape and not np.array_equal(got, at_the_time)
    with pytest.raises(InputError, match="no image kept"):
        p.thumbnail((0, 0))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.5, 4.0), st.floats(0.5, 1.0))
def test_protect_highlights_never_raises_and_meets_its_budget_in_every_frame(seed, gain, q):
    """Whatever the frames and the gain: the exposure is in (0, 1], every frame has at most
    ``1 - q`` of its pixels corrected above 1, and (when it lowered the exposure) some frame
    has a pixel at 1 or above without it (it lowers no more than needed)."""
    rng = np.random.default_rng(seed)
    dsc = DeepSeeColor()
    dsc.white_balance = np.full(3, gain)
    frames = [(rng.random((6, 7, 3)).astype(np.float32),
               rng.uniform(0.5, 5.0, (6, 7)).astype(np.float32)) for _ in range(3)]
    imgs, rngs = [f[0] for f in frames], [f[1] for f in frames]
    ex = dsc.protect_highlights(imgs, rngs, quantile=q)
    assert 0 < ex <= 1
    peaks = []
    for img, r in frames:
        res = dsc.correct(img, r, intermediates=True)
        raw = (res.direct * res.gain)[~res.lost.any(-1)].max(-1)
        assert (raw > 1 + 1e-5).mean() <= 1 - q + 1e-9
        peaks.append(raw.max() if raw.size else 0.0)
    if ex < 1:
        assert max(peaks) >= 1 - 1e-5
