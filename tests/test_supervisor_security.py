"""The supervisor's server under attack and failure: the guard (host allow-list, size limit,
authentication before parsing, security headers), bounded input with no 500s, the database
(corrupt files refused unchanged, damaged missions skipped, 0600, idempotent answers), event
stream caps, query images that exist with their query, and a replay that blocks no reader."""

import os
import re
import sqlite3
import stat
import time
from contextlib import closing

import pytest
from fastapi.testclient import TestClient

from reefscout.errors import ConfigError, CorruptFileError, InputError
from reefscout.supervisor.app import NewMission, StreamSlots, Supervisor, create_app
from reefscout.supervisor.guard import CSP, host_names
from reefscout.supervisor.store import Store

from .test_supervisor import TOKEN, _auth

AUTH = _auth()


@pytest.fixture
def sup(tmp_path):
    s = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=200, images=False)
    yield s
    s.shutdown()


def _client(sup, **kw) -> TestClient:
    return TestClient(create_app(sup, **kw))


def _wait(pred, timeout=60.0, every=0.02):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(every)
    raise AssertionError("timed out waiting")


def _delivered(c, mid):
    qs = c.get(f"/api/missions/{mid}/queries", headers=AUTH).json()
    return next((q for q in qs if q["status"] == "delivered"), None)


# -- the guard -------------------------------------------------------------------------------
def test_every_response_carries_the_security_headers(sup):
    c = _client(sup)
    for r in (c.get("/"), c.get("/page.js"), c.get("/api/info", headers=AUTH),
              c.get("/api/info"), c.get("/api/missions/5/state", headers=AUTH)):
        assert r.headers["content-security-policy"] == CSP
        assert "frame-ancestors 'none'" in CSP and "script-src 'self'" in CSP
        assert "unsafe-inline" not in CSP
        assert r.headers["referrer-policy"] == "no-referrer"
        assert r.headers["x-frame-options"] == "DENY"
    html = c.get("/").text + c.get("/page.js").text
    assert "<script>" not in html  # only <script src=...>: nothing inline
    assert not re.search(r"\son[a-z]+\s*=", html), re.search(r"\son[a-z]+\s*=", html)
    assert "innerHTML" not in html and "insertAdjacentHTML" not in html
    assert "style=" not in html  # a strict style-src: no inline styles either


def test_only_the_servers_own_host_names_are_answered(sup):
    hosts = host_names("127.0.0.1", ["reef.local"])
    for host, code in (("127.0.0.1:8765", 200), ("localhost", 200), ("[::1]:8765", 200),
                       ("reef.local:80", 200), ("evil.example", 421),
                       ("127.0.0.1.evil.example", 421), ("", 421)):
        c = TestClient(create_app(sup, hosts=hosts), base_url=f"http://{host or 'x'}")
        r = c.get("/api/info", headers=AUTH | {"host": host})
        assert r.status_code == code, (host, r.status_code)
    assert {"0.0.0.0", "::"} & host_names("127.0.0.1") == set()
    assert len(host_names("0.0.0.0")) > len(host_names("127.0.0.1"))  # this machine's names


def _asgi_post(app, chunks: int, headers: list) -> tuple[int, int]:
    """POST a body of ``chunks`` 1 MB chunks (no Content-Length) straight to the ASGI app;
    returns (status, chunks the app read)."""
    import asyncio

    read, status = [0], []

    async def receive():
        read[0] += 1
        return {"type": "http.request", "body": b"x" * 1_000_000,
                "more_body": read[0] < chunks}

    async def send(message):
        if message["type"] == "http.response.start":
            status.append(message["status"])

    scope = {"type": "http", "method": "POST", "path": "/api/missions", "headers": headers,
             "query_string": b"", "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 80),
             "scheme": "http", "http_version": "1.1", "root_path": "", "asgi": {"version": "3.0"}}
    asyncio.run(app(scope, receive, send))
    return status[0], read[0]


def test_a_huge_body_is_refused_unread_and_before_authentication(sup):
    c = _client(sup)
    r = c.post("/api/missions", content=b"x" * 100_000_000)  # declared length, no token
    assert r.status_code == 413
    # a 100 MB body without a length: with the token, read only to the limit
    status, read = _asgi_post(create_app(sup), 100, [(b"authorization", AUTH[
        "Authorization"].encode()), (b"content-type", b"application/json")])
    assert (status, read) == (413, 1)
    # without the token: refused before a byte of it is read
    status, read = _asgi_post(create_app(sup), 100, [(b"content-type", b"application/json")])
    assert (status, read) == (401, 0)
    # authentication comes before the body is parsed: no token, a broken body
    r = c.post("/api/missions", content=b"{broken", headers={"content-type": "application/json"})
    assert r.status_code == 401


def test_tokens_compare_safely_and_short_ones_are_refused(sup, tmp_path):
    c = _client(sup)
    for bad in ("Bearer ü".encode("latin-1"), b"Bearer \xff\xfe", b"Bearer ", b"Basic abc",
                ("Bearer " + TOKEN[:-1]).encode()):
        assert c.get("/api/info", headers={"Authorization": bad}).status_code in (401, 403)
    assert c.get("/api/info", headers=AUTH).status_code == 200
    with pytest.raises(ConfigError, match="16"):
        Supervisor(tmp_path / "t.sqlite", token="a")
    from typer.testing import CliRunner

    from reefscout.cli import app

    r = CliRunner().invoke(app, ["serve", "--db", str(tmp_path / "u.sqlite"), "--token", "a"])
    assert isinstance(r.exception, InputError) and "16" in str(r.exception)
    assert not (tmp_path / "u.sqlite").exists()


def test_public_read_opens_reads_and_nothing_else(sup):
    mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=300))
    c = _client(sup, public_read=True)
    assert c.get("/api/missions").status_code == 200
    assert c.get(f"/api/missions/{mid}/state").status_code == 200
    assert c.post(f"/api/missions/{mid}/pause").status_code == 401
    assert c.post("/api/missions", json={}).status_code == 401
    assert c.post(f"/api/missions/{mid}/queries/0/answer", json={"label": "not"}
                  ).status_code == 401


# -- input ------------------------------------------------------------------------------------
@pytest.mark.parametrize("body", [
    b'{"seed": 9223372036854775808}', b'{"world_seed": 18446744073709551616}',
    b'{"seed": -1}', b'{"bandwidth_kbps": NaN}', b'{"duration_s": Infinity}',
    b'{"bandwidth_kbps": -Infinity}', b'{"name": "\\ud800"}', b'{"name": "a\\u0000b"}',
    b'{"name": "   "}', b'{"name": "' + b"x" * 65 + b'"}', b'{"robots": 1e400}',
    b'{"unknown_field": 1}', b"[]", b"null", b'"\\udfff"', b"\xff\xfe", b"{" * 5000,
])
def test_bad_mission_specs_get_422_never_500(sup, body):
    r = _client(sup).post("/api/missions", content=body,
                          headers=AUTH | {"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert isinstance(r.json()["detail"], list)


@pytest.mark.parametrize("path", [
    "/api/missions/9223372036854775808/state", "/api/missions/99999999999999999999/queries",
    "/api/missions/-1/state", "/api/missions/1/queries/9223372036854775808/image",
    "/api/missions/1/queries/1e9/image", "/api/missions/1/layer/secret.png",
    "/api/missions/1/queries/0/image?kind=../../etc",
])
def test_out_of_range_path_parameters_get_4xx(sup, path):
    r = _client(sup).get(path, headers=AUTH)
    assert 400 <= r.status_code < 500, (path, r.status_code)


def test_answers_with_bad_labeller_names_are_refused_and_nothing_is_stored(sup):
    mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=900))
    c = _client(sup)
    q = _wait(lambda: _delivered(c, mid))
    url = f"/api/missions/{mid}/queries/{q['idx']}/answer"
    for body in (b'{"label": "not", "who": "\\ud800x"}', b'{"label": "not", "who": ""}',
                 b'{"label": "not", "who": "a\\nb"}', b'{"label": NaN}'):
        r = c.post(url, content=body, headers=AUTH | {"content-type": "application/json"})
        assert r.status_code == 422
    stored = next(x for x in sup.store.queries(mid) if x["idx"] == q["idx"])
    assert stored["status"] == "delivered" and stored["labeller"] is None


# -- answers ------------------------------------------------------------------------------------
def test_a_finished_mission_takes_no_answers(tmp_path):
    s = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=5000, images=False)
    try:
        mid = s.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=200))
        _wait(lambda: s.store.mission(mid)["status"] == "complete")
        c = _client(s)
        left = [q for q in s.store.queries(mid) if q["status"] == "delivered"]
        assert left, "the mission ended with no query waiting; pick another duration"
        r = c.post(f"/api/missions/{mid}/queries/{left[0]['idx']}/answer",
                   json={"label": "interesting"}, headers=AUTH)
        assert r.status_code == 409 and "over" in r.text
        assert s.store.queries(mid)[left[0]["idx"]]["label"] is None
    finally:
        s.shutdown()


# -- event streams -----------------------------------------------------------------------------
def test_event_streams_are_capped_per_client_and_in_total(sup):
    mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=900))
    slots = StreamSlots(per_client=2, total=3)
    c = _client(sup, streams=slots, stream_s=0.3)
    assert slots.take("testclient") and slots.take("testclient")  # two held elsewhere
    r = c.get(f"/api/missions/{mid}/events", headers=AUTH)
    assert r.status_code == 429 and r.headers["retry-after"]
    slots.give("testclient")
    with c.stream("GET", f"/api/missions/{mid}/events", headers=AUTH) as r:
        assert r.status_code == 200
        assert any(line.startswith("data:") for line in r.iter_lines())
    assert slots._by == {"testclient": 1}  # the ended stream gave its slot back
    assert slots.take("other") and slots.take("other2")
    assert not slots.take("other3")  # 3 in total


# -- the database -------------------------------------------------------------------------------
def test_new_databases_are_private(tmp_path):
    s = Supervisor(tmp_path / "s.sqlite", token=TOKEN, images=False)
    s.create(NewMission(world="small", duration_s=100))
    for f in tmp_path.glob("s.sqlite*"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    s.shutdown()


@pytest.mark.parametrize("damage", ["garbage", "scribbled", "foreign", "truncated"])
def test_a_corrupt_database_is_refused_and_left_unchanged(tmp_path, damage):
    db = tmp_path / "s.sqlite"
    s = Supervisor(db, token=TOKEN, speed=5000, images=False)
    s.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=300))
    time.sleep(0.5)
    s.shutdown()
    with closing(sqlite3.connect(db)) as con:  # one file, no WAL beside it
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    data = bytearray(db.read_bytes())
    if damage == "garbage":
        data = bytearray(b"this is not a database" * 100)
    elif damage == "scribbled":  # pages past the header overwritten
        data[4096 + 100:4096 * 3] = os.urandom(4096 * 3 - 4096 - 100)
    elif damage == "truncated":
        data = data[: len(data) // 2 + 7]
    else:
        db.unlink()
        with closing(sqlite3.connect(db)) as con:
            con.execute("CREATE TABLE photos (x)")
            con.commit()
        data = bytearray(db.read_bytes())
    db.write_bytes(bytes(data))
    with pytest.raises(CorruptFileError, match="not changed"):
        Supervisor(db, token=TOKEN)
    # the command line says so in one line (InputError -> exit code 2), no traceback
    from typer.testing import CliRunner

    from reefscout.cli import app

    r = CliRunner().invoke(app, ["serve", "--db", str(db), "--token", TOKEN, "--port", "1"])
    assert isinstance(r.exception, CorruptFileError)
    assert db.read_bytes() == bytes(data)
    assert not (tmp_path / "s.sqlite-wal").exists()


def test_a_mission_with_a_damaged_config_is_reported_and_the_others_resume(tmp_path):
    db = tmp_path / "s.sqlite"
    s = Supervisor(db, token=TOKEN, speed=50, images=False)
    ids = [s.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=5000))
           for _ in range(3)]
    s.shutdown()
    with closing(sqlite3.connect(db)) as con:
        con.execute("UPDATE missions SET config = '{not json' WHERE id = ?", (ids[0],))
        con.execute("UPDATE missions SET config = '{\"no_such_field\": 1}' WHERE id = ?",
                    (ids[1],))
        con.commit()
    s = Supervisor(db, token=TOKEN, speed=50, images=False)
    try:
        assert s.resume() == [ids[2]]
        assert set(s.not_resumed) == {ids[0], ids[1]}
        assert "unreadable" in s.not_resumed[ids[0]]
        assert "no_such_field" in s.not_resumed[ids[1]]
        c = _client(s)
        ms = c.get("/api/missions", headers=AUTH).json()
        assert [m["id"] for m in ms] == ids  # kept, listed
        assert c.get(f"/api/missions/{ids[0]}/state", headers=AUTH).status_code == 409
    finally:
        s.shutdown()
    assert Store(db).mission(ids[0])["status"] == "running"  # not lost, not rewritten


# -- images and replay ---------------------------------------------------------------------------
def test_every_query_has_its_images_from_the_moment_it_exists(tmp_path):
    s = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=400, images=True)
    try:
        mid = s.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=400))
        c = _client(s)
        checked = set()
        deadline = time.time() + 120
        while time.time() < deadline and s.store.mission(mid)["status"] == "running":
            for q in c.get(f"/api/missions/{mid}/queries", headers=AUTH).json():
                if q["idx"] in checked:  # when it was first listed (images stay)
                    continue
                for kind in ("raw", "corrected"):
                    r = c.get(f"/api/missions/{mid}/queries/{q['idx']}/image?kind={kind}",
                              headers=AUTH)
                    assert r.status_code == 200 and r.content[:2] == b"\xff\xd8", q["idx"]
                checked.add(q["idx"])
            time.sleep(0.05)
        assert len(checked) >= 3
    finally:
        s.shutdown()


def test_a_query_stored_without_images_gets_them_on_resume(tmp_path):
    db = tmp_path / "s.sqlite"
    s = Supervisor(db, token=TOKEN, speed=400, images=False)  # an older server: no images
    mid = s.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=3000))
    _wait(lambda: len(s.store.queries(mid)) >= 2)
    s.shutdown()
    n = len(Store(db).queries(mid))
    s = Supervisor(db, token=TOKEN, speed=1, images=True)
    try:
        s.resume()
        _wait(lambda: not s.live[mid].resuming, timeout=120)
        assert s.live[mid].resumed_from is not None  # not re-flown: the images were added
        _wait(lambda: all(s.store.has_images(mid, i) for i in range(n)), timeout=60)
    finally:
        s.shutdown()


def test_readers_are_served_while_a_mission_replays(tmp_path):
    """A restart replays the mission on its thread; state, layers and the lists answer during
    it (the state marked resuming, with its progress), not after it."""
    db = tmp_path / "s.sqlite"
    # no checkpoints: the replay from the start (a restart under other code) is the subject
    s = Supervisor(db, token=TOKEN, speed=20_000, images=False, checkpoint_s=0)
    # the thesis' model: a long replay is the subject, cheaper to fly to than the learned
    # prior's (which re-values every step while no query is worth sending)
    mid = s.create(NewMission(world="booby", bandwidth_kbps=13.2, duration_s=12_000,
                              reward="beta"))
    _wait(lambda: s.live[mid].mission.t > 2000, timeout=240, every=0.1)
    s.shutdown()
    s = Supervisor(db, token=TOKEN, speed=1, images=False, checkpoint_s=0)
    try:
        s.resume()
        lm = s.live[mid]
        c = _client(s)
        during = []
        while lm.resuming:
            st = c.get(f"/api/missions/{mid}/state", headers=AUTH).json()
            info = c.get("/api/info", headers=AUTH)
            ms = c.get("/api/missions", headers=AUTH).json()
            lay = c.get(f"/api/missions/{mid}/layer/reward.png", headers=AUTH)
            assert info.status_code == 200 and lay.status_code in (200, 503)
            if lm.resuming:  # answered while the replay was still going
                during.append((st["resuming"], st["resume_progress"], ms[0]["resuming"]))
            time.sleep(0.05)
        assert len(during) >= 3, "the replay was over before it could be watched"
        progress = [p for r, p, _ in during if r]
        assert progress and all(0 <= p < 1 for p in progress)
        assert progress == sorted(progress)
        assert all(m for _, _, m in during)
        _wait(lambda: not c.get(f"/api/missions/{mid}/state", headers=AUTH).json()["resuming"],
              timeout=5)
    finally:
        s.shutdown()
