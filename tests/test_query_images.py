"""The query images a served mission stores for the page: the corrected one is closer to the
true colour (the renderer's ``J``, Eq. 4.1.1) than the image as sent, from the mission's first
query on, with the server's DeepSeeColor budget (``supervisor.live.QUERY_DSC_*``)."""

from dataclasses import asdict

import numpy as np

from reefscout.explore.mission import MissionConfig
from reefscout.io.jpeg import decode_jpeg
from reefscout.supervisor.live import LiveMission
from reefscout.supervisor.store import Store


def _median_angle_deg(a, b, valid):
    a, b = a[valid].astype(np.float64), b[valid].astype(np.float64)
    c = (a * b).sum(1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-9)
    return float(np.median(np.degrees(np.arccos(np.clip(c, -1, 1)))))


def test_served_query_images_are_corrected_towards_the_true_colour(tmp_path):
    store = Store(tmp_path / "s.sqlite")
    mid = store.add_mission("q", "small", 31, 7, asdict(MissionConfig()))
    live = LiveMission(store, mid, images=True)
    live.load_world()
    rng = np.random.default_rng(4)
    raw_err, corr_err = [], []
    for _ in range(6):
        cell = tuple(int(rng.integers(0, s)) for s in live.world.grid.shape)
        raw, corrected = live._render(cell)
        f = live.query_frame(cell)  # the same frame again, for its truth
        a, b = decode_jpeg(raw), decode_jpeg(corrected)
        assert a.shape == b.shape == f.truth.J.shape
        assert np.abs(a - f.image).mean() < 0.03  # the frame sent (JPEG error: 0.012-0.016)
        raw_err.append(_median_angle_deg(a, f.truth.J, f.valid))
        corr_err.append(_median_angle_deg(b, f.truth.J, f.valid))
    store.close()
    # coastal water at 2.5 m casts every image blue-green; each corrected one is truer
    assert all(c < r for c, r in zip(corr_err, raw_err, strict=True)), (corr_err, raw_err)
    assert np.mean(corr_err) < 0.6 * np.mean(raw_err), (corr_err, raw_err)
