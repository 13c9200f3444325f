"""Field exports read back by the real libraries: GeoTIFF by rasterio (a known world point in
the expected pixel, the CRS kept), GeoJSON positions back to the local frame within 1 cm,
waypoints by pymavlink's mavwp, MCAP by the mcap reader, the live Foxglove WebSocket by a
client; and ``survey map`` resumed after an interruption gives the uninterrupted map."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reefscout.field.foxglove_out import TOPICS, FoxgloveLog
from reefscout.field.geo import GeoFrame
from reefscout.field.geojson import mission_features, write_geojson
from reefscout.field.geotiff import write_map_geotiffs
from reefscout.field.vehicle import (
    plan_waypoints,
    turning_points,
    write_qgc_plan,
    write_waypoints,
)
from reefscout.grid import GridSpec
from reefscout.semantic_map import SemanticMap

GRID = GridSpec((12, 20), 0.5, (3.0, -2.0))
GEO = GeoFrame.at_origin(17.7510, -64.7080)


def _map(seed=0, k=3):
    g = np.random.default_rng(seed)
    P = g.dirichlet(np.ones(k), size=GRID.shape).astype(np.float32)
    obs = g.random(GRID.shape) > 0.2
    P[~obs] = 0
    return SemanticMap(GRID, P, obs)


def test_at_origin_puts_the_local_origin_on_the_fix():
    ll = GEO.to_latlon([[0.0, 0.0]])[0]
    assert abs(ll[0] - 17.7510) < 1e-9 and abs(ll[1] + 64.7080) < 1e-9


@pytest.mark.parametrize("geo", [GEO, GeoFrame.local()], ids=["utm", "local"])
def test_geotiff_puts_a_world_point_in_its_pixel(tmp_path, geo):
    import rasterio

    smap = _map()
    rew = np.arange(GRID.n_cells, dtype=np.float32).reshape(GRID.shape)
    paths = write_map_geotiffs(smap, tmp_path / "m", geo, reward=rew)
    assert [p.name for p in paths] == ["m_topics.tif", "m_probs.tif", "m_reward.tif"]
    pt = np.array([7.3, 1.9])  # a world point (m), inside cell (7, 8)
    r, c = GRID.world_to_cell(pt)
    e, n = geo.to_projected(pt)[0]
    with rasterio.open(tmp_path / "m_topics.tif") as src:
        assert (src.width, src.height) == (GRID.cols, GRID.rows)
        row, col = src.index(e, n)
        assert (row, col) == (GRID.rows - 1 - r, c)  # north-up
        band = src.read(1)
        assert band[row, col] == smap.labels()[r, c]
        assert src.nodata == -1 and (band == -1).sum() == (~smap.observed).sum()
        if geo.is_geographic:
            assert src.crs.to_epsg() == 32620
        else:
            assert "reefscout local" in src.crs.to_wkt()
        assert src.transform.a == 0.5 and src.transform.e == -0.5
    with rasterio.open(tmp_path / "m_probs.tif") as src:
        assert src.count == 3 and src.descriptions == ("topic 0", "topic 1", "topic 2")
        np.testing.assert_array_equal(src.read()[:, row, col], smap.topic_probs[r, c])
    with rasterio.open(tmp_path / "m_reward.tif") as src:
        assert src.read(1)[row, col] == rew[r, c]
    if geo.is_geographic:  # the pixel centre back to lat/lon and to metres: within 1 cm
        from pyproj import Transformer

        with rasterio.open(tmp_path / "m_topics.tif") as src:
            ex, ny = src.xy(row, col)
        lon, lat = Transformer.from_crs("EPSG:32620", "EPSG:4326", always_xy=True
                                        ).transform(ex, ny)
        back = geo.to_local([lat], [lon])[0]
        np.testing.assert_allclose(back, GRID.cell_to_world([r, c]), atol=0.01)


def test_geojson_points_round_trip_within_a_centimetre(tmp_path):
    queries = [{"id": 0, "cell": (2, 3), "label": 1.0, "value": 0.25, "sent_s": 10.0,
                "arrival_s": 40.0}, {"id": 1, "cell": (5, 9), "label": None,
                                     "value": float("nan"), "sent_s": 50.0}]
    path = np.array([[0, 0], [0, 1], [1, 1], [2, 3]])
    feats = mission_features(GRID, GEO, path_cells=path, times=[0, 1, 2, 3], queries=queries,
                             plan_cells=path[::-1], hotspots=[(4, 4)], found_cells=[(1, 1)])
    p = write_geojson(tmp_path / "m.geojson", feats, GEO, found=3)
    doc = json.loads(p.read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: WGS 84
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["path", "plan", "query", "query", "hotspot", "target found"]
    q = [f for f in doc["features"] if f["properties"]["kind"] == "query"]
    assert q[0]["properties"]["label"] == 1.0 and q[1]["properties"]["value"] is None
    lon, lat = q[0]["geometry"]["coordinates"]
    np.testing.assert_allclose(GEO.to_local([lat], [lon])[0], GRID.cell_to_world([2, 3]),
                               atol=0.01)
    line = np.array(doc["features"][0]["geometry"]["coordinates"])
    back = GEO.to_local(line[:, 1], line[:, 0])
    np.testing.assert_allclose(back, GRID.cell_to_world(path), atol=0.01)
    local = json.loads(write_geojson(tmp_path / "l.geojson", mission_features(
        GRID, None, queries=queries[:1])).read_text())
    assert "local" in local["crs"]["properties"]["name"]
    np.testing.assert_allclose(local["features"][0]["geometry"]["coordinates"],
                               GRID.cell_to_world([2, 3]))


def test_lawnmower_thins_to_its_turns_and_loads_in_mavwp(tmp_path):
    from pymavlink import mavwp

    legs = [[(r, c) for c in (range(6) if i % 2 == 0 else range(5, -1, -1))]
            for i, r in enumerate((0, 2, 4))]
    cells = []
    for i, leg in enumerate(legs):  # three legs of six cells joined by two-cell steps
        if i:
            cells.append((leg[0][0] - 1, leg[0][1]))
        cells.extend(leg)
    tp = turning_points(np.array(cells))
    assert len(tp) == 6  # the two ends of each leg
    wps = plan_waypoints(GRID, GEO, cells, depth_m=8.0)
    assert np.all(wps[:, 2] == -8.0)
    p = write_waypoints(tmp_path / "m.waypoints", wps)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(p)) == len(wps) + 1  # home + waypoints
    for i, (lat, lon, alt) in enumerate(wps, 1):
        w = loader.wp(i)
        assert (w.command, w.frame) == (16, 3)
        assert abs(w.x - lat) < 1e-8 and abs(w.y - lon) < 1e-8 and abs(w.z - alt) < 1e-3
    plan = json.loads(write_qgc_plan(tmp_path / "m.plan", wps).read_text())
    items = plan["mission"]["items"]
    assert plan["fileType"] == "Plan" and len(items) == len(wps)
    assert items[0]["params"][4:] == pytest.approx(list(wps[0]))
    from reefscout.errors import ConfigError

    with pytest.raises(ConfigError, match="origin"):
        plan_waypoints(GRID, GeoFrame.local(), cells, 8.0)


@pytest.fixture(scope="module")
def frames(small_world):
    from reefscout.camera import CameraIntrinsics
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "coastal", CameraIntrinsics.from_fov(96, 72, 60))
    tr = survey_trajectory(small_world, 24)
    g = np.random.default_rng(1)
    return [r.render(tr.pose(i), g, float(tr.t_s[i])) for i in range(len(tr))]


def test_mcap_reads_back_with_foxglove_schemas_and_counts(tmp_path, frames):
    from mcap.reader import make_reader

    with FoxgloveLog(tmp_path / "s.mcap", t0_s=1.7e9) as log:
        for f in frames[:5]:
            log.log_frame(f, f.image)
        log.log_map(GRID, _map().labels(), 10.0)
        log.log_path(np.zeros((3, 2)), 10.0)
        obs = log.observer(GRID)
        obs({"type": "plan", "t": 11.0, "cells": [(0, 0), (1, 1)]})
        obs({"type": "query", "id": 0, "cell": (2, 2), "sent_s": 12.0})
        obs({"type": "label", "id": 0, "cell": (2, 2), "label": 1.0, "t": 13.0})
    with (tmp_path / "s.mcap").open("rb") as fh:
        s = make_reader(fh).get_summary()
    got = {c.topic: (s.schemas[c.schema_id].name, s.statistics.channel_message_counts[cid])
           for cid, c in s.channels.items()}
    assert got == {"/camera/raw": ("foxglove.CompressedImage", 5),
                   "/camera/color": ("foxglove.CompressedImage", 5),
                   "/camera/pose": ("foxglove.PoseInFrame", 5),
                   "/tf": ("foxglove.FrameTransforms", 5), "/map/topics": ("foxglove.Grid", 1),
                   "/mission/path": ("foxglove.SceneUpdate", 1),
                   "/mission/plan": ("foxglove.SceneUpdate", 1),
                   "/mission/queries": ("foxglove.SceneUpdate", 2)}
    assert set(got) == set(TOPICS)
    assert not list(tmp_path.glob(".*partial*"))


def test_a_failed_recording_leaves_no_mcap(tmp_path, frames):
    with pytest.raises(RuntimeError), FoxgloveLog(tmp_path / "x.mcap") as log:
        log.log_frame(frames[0])
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_live_websocket_client_sees_channels_and_messages(frames):
    from websockets.sync.client import connect

    with FoxgloveLog(port=0) as log:
        uri = f"ws://127.0.0.1:{log.port}"
        with connect(uri, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
            info = json.loads(ws.recv(timeout=10))
            assert info["op"] == "serverInfo"
            ads = json.loads(ws.recv(timeout=10))
            assert ads["op"] == "advertise"
            chans = {c["topic"]: c for c in ads["channels"]}
            assert set(chans) == set(TOPICS)
            assert chans["/map/topics"]["schemaName"] == "foxglove.Grid"
            cid = chans["/camera/pose"]["id"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7,
                                                                       "channelId": cid}]}))
            for _ in range(50):  # the subscription reaches the server asynchronously
                log.log_frame(frames[0])
                try:
                    msg = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(msg, bytes):
                    break
            assert isinstance(msg, bytes) and msg[0] == 1  # opcode 1: a message
            assert int.from_bytes(msg[1:5], "little") == 7  # on our subscription


def test_survey_map_resumes_to_the_uninterrupted_map(tmp_path, frames, monkeypatch):
    """...and the resumed run decodes only the frames it has not mapped yet."""
    from reefscout.experiments.survey_map import map_survey
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource
    from reefscout.field.records import FrameRecord
    from reefscout.io import load_semantic_map

    bag = write_bag(frames, tmp_path / "s.bag", format="ros1")
    # online (as a robot): fits at 4, 8 and 16 frames, the reservoir in the checkpoint
    kw = dict(calibration_frames=4, calibration_iters=20, sweeps=2, checkpoint_every=5,
              mcap=False, pooled=False)
    whole = map_survey(BagSource(bag), tmp_path / "whole", **kw)
    part = map_survey(BagSource(bag), tmp_path / "part", stop_after=13, **kw)
    assert (part / ".checkpoint" / "state.json").exists() and not (part / "map.npz").exists()
    state = json.loads((part / ".checkpoint" / "state.json").read_text())
    assert state["done"] == 13
    decoded = []
    frame = FrameRecord.frame
    monkeypatch.setattr(FrameRecord, "frame", lambda rec: decoded.append(1) or frame(rec))
    done = map_survey(BagSource(bag), tmp_path / "part", **kw)
    assert len(decoded) == len(frames) - 13
    a, b = load_semantic_map(whole / "map"), load_semantic_map(done / "map")
    assert np.array_equal(a.topic_probs, b.topic_probs)
    assert not (done / ".checkpoint").exists()
    meta = json.loads((done / "meta.json").read_text())
    assert meta["frames"] == len(frames) and meta["read"]["frames"] == len(frames)
    for name in ("map_topics.tif", "map_probs.tif", "map_perplexity.tif", "track.geojson",
                 "map.png", "water.json"):
        assert (done / name).stat().st_size > 0, name


class _FramesOnly:
    """A reader seen only as an iterable of frames (no ``records()``): every frame decoded."""

    def __init__(self, src) -> None:
        self._src = src

    def __getattr__(self, name: str):
        if name == "records":
            raise AttributeError(name)
        return getattr(self._src, name)

    def __iter__(self):
        return iter(self._src)

    def __len__(self) -> int:
        return len(self._src)


def test_the_pooled_pass_decodes_only_the_frames_its_reservoir_keeps(tmp_path, small_world,
                                                                      monkeypatch):
    """A 48-frame bag mapped with the pooled colour fit (the default): the first pass decodes
    the 32 frames the reservoir starts with and the later ones it draws a place for (about
    32 ln(48 / 32) ~ 13 of 16), not every frame, and the map, the colour model and the MCAP
    are those of the same bag read as frames, every frame decoded, byte for byte."""
    from reefscout.camera import CameraIntrinsics
    from reefscout.experiments.survey_map import map_survey
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource
    from reefscout.field.records import FrameRecord
    from reefscout.world import Renderer, survey_trajectory

    r = Renderer(small_world, "coastal", CameraIntrinsics.from_fov(96, 72, 60))
    tr = survey_trajectory(small_world, 48)
    g = np.random.default_rng(2)
    frames = [r.render(tr.pose(i), g, float(tr.t_s[i])) for i in range(len(tr))]
    bag = write_bag(frames, tmp_path / "s.bag", format="ros1")
    kw = dict(calibration_iters=20, sweeps=2)
    whole = map_survey(_FramesOnly(BagSource(bag)), tmp_path / "whole", **kw)
    decoded = []
    frame = FrameRecord.frame
    monkeypatch.setattr(FrameRecord, "frame", lambda rec: decoded.append(1) or frame(rec))
    lazy = map_survey(BagSource(bag), tmp_path / "lazy", **kw)
    n = len(frames)
    assert n + 32 <= len(decoded) < 2 * n
    for name in ("map.npz", "water.json", "survey.mcap", "map_probs.tif"):
        assert (whole / name).read_bytes() == (lazy / name).read_bytes(), name


def _first_message(ws, cid: int, sub: int, poke=None, tries: int = 100) -> bytes:
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub, "channelId": cid}]}))
    for _ in range(tries):
        if poke is not None:
            poke()
        try:
            msg = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(msg, bytes):
            return msg
    raise AssertionError("no message on the subscription")


def test_survey_map_of_srgb_frames_records_the_encoding_and_restarts_on_a_change(
        tmp_path, frames, monkeypatch):
    """``encoding`` is one of the checkpoint key's parameters: a survey begun as "linear"
    and resumed as "srgb" starts afresh (the colour model and the words differ), and the
    finished map's meta.json says which it was."""
    from reefscout.color import linear_to_srgb
    from reefscout.experiments.survey_map import map_survey
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource
    from reefscout.field.records import FrameRecord
    from reefscout.frame import Frame

    enc = [Frame(linear_to_srgb(f.image).astype(np.float32), f.range_m, f.valid, f.pose,
                 f.intrinsics, f.timestamp_s) for f in frames]
    bag = write_bag(enc, tmp_path / "s.bag", format="ros1")
    kw = dict(calibration_frames=4, calibration_iters=20, sweeps=2, checkpoint_every=5,
              mcap=False)
    part = map_survey(BagSource(bag), tmp_path / "m", stop_after=9, **kw)
    assert json.loads((part / ".checkpoint" / "state.json").read_text())["done"] == 9
    decoded = []
    frame = FrameRecord.frame
    monkeypatch.setattr(FrameRecord, "frame", lambda rec: decoded.append(1) or frame(rec))
    done = map_survey(BagSource(bag), tmp_path / "m", encoding="srgb", **kw)
    # from the first frame, not from the checkpoint: twice each (the pooled colour fit's
    # pass, then the mapping's)
    assert len(decoded) == 2 * len(frames)
    meta = json.loads((done / "meta.json").read_text())
    assert meta["parameters"]["encoding"] == "srgb"
    assert meta["frames"] == len(frames) and meta["read"]["frames"] == len(frames)


def test_serve_shows_a_live_mission_on_foxglove(tmp_path):
    from websockets.sync.client import connect

    from reefscout.supervisor.app import NewMission, Supervisor

    with FoxgloveLog(port=0) as log:
        sup = Supervisor(tmp_path / "s.sqlite", speed=2000.0, images=False, foxglove=log)
        try:
            with connect(f"ws://127.0.0.1:{log.port}", subprotocols=["foxglove.sdk.v1"],
                         open_timeout=10) as ws:
                json.loads(ws.recv(timeout=10))
                chans = {c["topic"]: c["id"] for c in json.loads(ws.recv(timeout=10))["channels"]}
                sup.create(NewMission(name="m", world="small", bandwidth_kbps=13.2))
                msg = _first_message(ws, chans["/mission/path"], 3)
                assert msg[0] == 1 and int.from_bytes(msg[1:5], "little") == 3
        finally:
            sup.shutdown()


def test_the_survey_logs_thread_keeps_frame_order_and_raises_what_it_raised():
    """``survey map`` writes its MCAP in a thread one frame behind: calls run in order, and a
    failed one is raised in the caller at its next call (or at close), not lost."""
    import threading

    from reefscout.experiments.survey_map import _Behind

    seen, threads = [], set()

    def log(i):
        threads.add(threading.get_ident())
        if i == 7:
            raise OSError("disk full")
        seen.append(i)

    b = _Behind(log)
    for i in range(7):
        b(i)
    b.close()
    assert seen == list(range(7)) and threading.get_ident() not in threads
    b = _Behind(log)
    b(7)
    with pytest.raises(OSError, match="disk full"):
        b(8)
    b.close(raise_errors=False)
    b = _Behind(log)
    b(7)
    with pytest.raises(OSError, match="disk full"):
        b.close()


def test_survey_map_starts_its_colour_model_from_given_parameters(tmp_path, frames):
    """``color_params`` (``survey map --color-params``): the calibration starts from saved
    parameters and keeps their grey reference for the whole survey (water.json says so); a
    missing file is refused before anything is written."""
    from reefscout.color import DeepSeeColor
    from reefscout.errors import InputError
    from reefscout.experiments.survey_map import map_survey
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource

    bag = write_bag(frames, tmp_path / "s.bag", format="ros1")
    start = DeepSeeColor()
    start.white_balance = np.array([1.3, 0.9, 0.8])
    start.to_json(tmp_path / "dive.json")
    kw = dict(calibration_frames=4, calibration_iters=20, sweeps=2, mcap=False)
    with pytest.raises(InputError, match="not a file"):
        map_survey(BagSource(bag), tmp_path / "bad", color_params=tmp_path / "none.json", **kw)
    assert not (tmp_path / "bad").exists()
    done = map_survey(BagSource(bag), tmp_path / "m", color_params=tmp_path / "dive.json", **kw)
    water = json.loads((done / "water.json").read_text())
    np.testing.assert_allclose(water["white_balance"], [1.3, 0.9, 0.8])
    assert water["n_updates"] == 20  # fitted on the survey's first frames, from the start


def test_pooled_survey_map_fits_on_the_whole_survey_once_and_resumes(tmp_path, frames):
    """``survey map`` (``--pooled``, the default): one colour fit, before mapping, on a
    reservoir of every frame (the fit StreamCalibration makes from them), every frame mapped
    with it; the reader's counts are those of one pass; an interrupted run resumes to the
    uninterrupted map."""
    from reefscout.color import DeepSeeColor, StreamCalibration
    from reefscout.experiments.survey_map import map_survey
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource
    from reefscout.io import load_semantic_map

    bag = write_bag(frames, tmp_path / "s.bag", format="ros1")
    kw = dict(calibration_iters=20, sweeps=2, checkpoint_every=5, mcap=False)  # pooled
    seen = []
    whole = map_survey(BagSource(bag), tmp_path / "whole", pooled_progress=lambda d, t:
                       seen.append((d, t)), **kw)
    assert seen[-1] == (len(frames), len(frames))
    cal = StreamCalibration(first_frames=len(frames) + 1, iters=20, growth=None,
                            rng=np.random.default_rng([0, 1]))
    for f in BagSource(bag):
        cal.add(f.image, f.range_m, f.valid)
    assert cal.finish()
    assert DeepSeeColor.from_json(whole / "water.json").water() == cal.model.water()
    meta = json.loads((whole / "meta.json").read_text())
    assert meta["read"]["frames"] == len(frames) and meta["parameters"]["pooled"]
    part = map_survey(BagSource(bag), tmp_path / "part", stop_after=13, **kw)
    assert not (part / "map.npz").exists()
    done = map_survey(BagSource(bag), tmp_path / "part", **kw)
    a, b = load_semantic_map(whole / "map"), load_semantic_map(done / "map")
    assert np.array_equal(a.topic_probs, b.topic_probs)


def test_online_mapping_in_its_topic_thread_is_mapping_in_line(tmp_path, frames, monkeypatch):
    """Online (``pooled=False``) the topic model maps each frame one behind, in a thread of
    its own, beside the next frame's colour fit: the map, its model, the colour model and the
    MCAP are byte for byte those of every call made in line, in the caller's thread."""
    from reefscout.experiments import survey_map
    from reefscout.field import write_bag
    from reefscout.field.bags import BagSource

    class InLine:
        def __init__(self, fn, name="") -> None:
            self.fn = fn

        def __call__(self, *args) -> None:
            self.fn(*args)

        def wait(self) -> None:
            pass

        def close(self, raise_errors: bool = True) -> None:
            pass

    bag = write_bag(frames, tmp_path / "s.bag", format="ros1")
    kw = dict(calibration_frames=4, calibration_iters=20, sweeps=2, pooled=False,
              checkpoint_every=7)
    threaded = survey_map.map_survey(BagSource(bag), tmp_path / "threaded", **kw)
    monkeypatch.setattr(survey_map, "_Behind", InLine)
    in_line = survey_map.map_survey(BagSource(bag), tmp_path / "in-line", **kw)
    for name in ("map.npz", "map_model.npz", "water.json", "survey.mcap", "map_probs.tif"):
        assert (threaded / name).read_bytes() == (in_line / name).read_bytes(), name
