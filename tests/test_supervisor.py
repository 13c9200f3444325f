"""The supervisor web app: API contract, a real browser, restart without losing labels, and
load from 20 concurrent clients."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
import pytest

from reefscout.explore.mission import MissionConfig
from reefscout.supervisor.app import NewMission, Supervisor, create_app

TOKEN = "test-token-0123456789"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """``reefscout serve`` in a subprocess."""

    def __init__(self, db: Path, port: int, *extra: str):
        self.url = f"http://127.0.0.1:{port}"
        cmd = [sys.executable, "-m", "reefscout.cli", "serve", "--db", str(db), "--port",
               str(port), "--token", TOKEN, "--world", "small", "--bandwidth-kbps", "13.2",
               "--speed", "60", *extra]
        # the server's output goes to a file beside its database: a pipe nobody reads would
        # block the server once 64 kB of warnings filled it
        self.log = db.with_suffix(".log")
        with open(self.log, "ab") as out:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        deadline = time.time() + 60
        while time.time() < deadline:
            try:
                if get(self.url + "/api/missions", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.kill()
        raise RuntimeError("server did not start: " + self.output())

    def output(self, tail: int = 4000) -> str:
        """The last ``tail`` characters the server printed."""
        return self.log.read_text(errors="replace")[-tail:] if self.log.exists() else ""

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)


needs_chromium = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Chromium is not "
                                    "installed (apt-get install chromium); `make test` "
                                    "installs it")


@contextmanager
def supervisor_page(db: Path, *server_args: str, bypass_csp: bool = True):
    """``reefscout serve`` (:class:`Server`) with a headless Chromium page open on it, logged
    in with the token: yields ``(server, page)``.  ``bypass_csp``: let Playwright's
    ``wait_for_function`` evaluate its predicates (the page's own policy forbids string
    evaluation); ``tests/test_supervisor_browser_security.py`` runs the page under it."""
    from playwright.sync_api import sync_playwright

    srv = Server(db, _free_port(), *server_args)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                        args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 900},
                                    bypass_csp=bypass_csp)
            page.goto(f"{srv.url}/#token={TOKEN}")
            yield srv, page
            browser.close()
    finally:
        srv.kill()


def _auth():
    return {"Authorization": f"Bearer {TOKEN}"}


#: one client for every poll: ``httpx.get`` builds a TLS context per call (~50 ms of CPU, more
#: than the request), which made the tests' polling loops the busiest thing on the machine.
#: No keep-alive, so that a server killed and restarted on the same port leaves no stale
#: connection behind.
_CLIENT = httpx.Client(limits=httpx.Limits(max_keepalive_connections=0), timeout=5.0)


def get(url: str, *, headers: dict | None = None, **kw) -> httpx.Response:
    """GET with the server's token (every read needs it), through the shared client."""
    return _CLIENT.get(url, headers=_auth() if headers is None else headers, **kw)


def post(url: str, *, headers: dict | None = None, **kw) -> httpx.Response:
    """POST with the server's token, through the shared client."""
    return _CLIENT.post(url, headers=_auth() if headers is None else headers, **kw)


def _wait_delivered(url, mid=1, timeout=60, exclude=()):
    deadline = time.time() + timeout
    while time.time() < deadline:
        qs = get(f"{url}/api/missions/{mid}/queries").json()
        d = [q for q in qs if q["status"] == "delivered" and q["idx"] not in exclude]
        if d:
            return d[0]
        time.sleep(0.2)
    raise AssertionError("no query was delivered in time")


@pytest.fixture
def api(tmp_path):
    from fastapi.testclient import TestClient

    sup = Supervisor(tmp_path / "s.sqlite", token=TOKEN, speed=100, images=False)
    mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=900))
    assert sup.live[mid].mission is not None  # built (on the mission's thread)
    client = TestClient(create_app(sup), headers=_auth())
    yield client, mid
    sup.shutdown()


def test_api_rejects_unauthorised_and_malformed_requests(api):
    from fastapi.testclient import TestClient

    c, mid = api
    anon = TestClient(c.app)  # the same app, no token
    url = f"/api/missions/{mid}/queries/0/answer"
    assert anon.post(url, json={"label": "interesting"}).status_code == 401
    assert anon.post(url, json={"label": "interesting"},
                     headers={"Authorization": "Bearer nope"}).status_code == 403
    r = c.post(url, json={"label": "perhaps"})
    assert r.status_code == 422 and "label" in r.text
    assert c.post(url, content=b"{not json", headers={
        "Content-Type": "application/json"}).status_code == 422
    assert c.post("/api/missions", json={"world": "atlantis"}).status_code == 422
    assert c.get("/api/missions/999/state").status_code == 404
    assert anon.post("/api/missions/1/pause").status_code == 401
    # reads need the token too
    for path in ("/api/missions", f"/api/missions/{mid}/state", f"/api/missions/{mid}/queries",
                 f"/api/missions/{mid}/layer/reward.png", f"/api/missions/{mid}/events",
                 "/api/info", "/api/worlds", f"/api/missions/{mid}/queries/0/image"):
        assert anon.get(path).status_code == 401, path
    assert c.get(f"/api/missions/{mid}/state").status_code == 200
    # a map is 503 Busy (Retry-After) while the first step (the first plan) holds the lock
    deadline = time.time() + 30
    while (lay := c.get(f"/api/missions/{mid}/layer/reward.png")).status_code == 503 \
            and time.time() < deadline:
        assert lay.headers["retry-after"] == "1" and "busy" in lay.json()["detail"]
        time.sleep(0.1)
    assert lay.status_code == 200 and lay.headers["content-type"] == "image/png"
    # the page itself is open (it asks for the token)
    assert anon.get("/").status_code == 200 and anon.get("/page.js").status_code == 200


def test_answer_only_delivered_queries_once(api):
    c, mid = api
    deadline = time.time() + 30
    while time.time() < deadline:
        qs = c.get(f"/api/missions/{mid}/queries").json()
        if any(q["status"] == "delivered" for q in qs):
            break
        time.sleep(0.1)
    q = next(q for q in qs if q["status"] == "delivered")
    url = f"/api/missions/{mid}/queries/{q['idx']}/answer"
    assert c.post(url, json={"label": "not", "who": "alice"}).json() == {"ok": True,
                                                                       "repeated": False}
    # a retry after a lost reply is not an error; another label is
    assert c.post(url, json={"label": "not", "who": "bob"}).json() == {"ok": True,
                                                                     "repeated": True}
    assert c.post(url, json={"label": "interesting"}).status_code == 409
    assert c.post(url, json={"label": "unsure"}).status_code == 409
    stored = next(x for x in c.get(f"/api/missions/{mid}/queries").json() if x["idx"] == q["idx"])
    assert stored["label"] == 0 and stored["labeller"] == "alice"


@needs_chromium
def test_browser_answers_with_mouse_and_keyboard_and_the_plan_changes(tmp_path):
    # the thesis' model (beta) queries from the first minute; the default learned prior flies
    # in the plain HTTP kill -9 test
    with supervisor_page(tmp_path / "s.sqlite", "--reward", "beta") as (srv, page):
        page.wait_for_selector(".answer-interesting", timeout=60_000)
        first = int(page.locator(".card").first.get_attribute("data-idx"))
        page.click(".answer-interesting")  # the mouse
        page.wait_for_function(f"!document.querySelector('.card[data-idx=\"{first}\"]')",
                               timeout=30_000)
        page.wait_for_selector(".card", timeout=60_000)
        second = int(page.locator(".card").first.get_attribute("data-idx"))
        assert second != first
        page.keyboard.press("n")  # the keyboard
        page.wait_for_function(f"!document.querySelector('.card[data-idx=\"{second}\"]')",
                               timeout=30_000)
        qs = {q["idx"]: q for q in get(f"{srv.url}/api/missions/1/queries").json()}
        assert qs[first]["label"] == 1 and qs[first]["labeller"] == "browser"
        assert qs[second]["label"] == 0
        # the robot plans on the labels: the page's plan counter moves on
        plans0 = int(page.inner_text("#plan-count"))
        page.wait_for_function(f"+document.getElementById('plan-count').textContent > "
                               f"{plans0}", timeout=90_000)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(tmp_path / "supervisor.png"))
        assert (tmp_path / "supervisor.png").stat().st_size > 20_000
        history = page.inner_text("#history")
        assert "interesting" in history and "not" in history


def test_kill_9_restart_resumes_the_mission_with_every_label(tmp_path):
    """(Without query images: tests/test_supervisor_crash.py kills servers that render them.)"""
    db, port = tmp_path / "s.sqlite", _free_port()
    srv = Server(db, port, "--no-images")
    answered = {}
    try:
        for _ in range(3):
            q = _wait_delivered(srv.url, exclude=answered)
            lab = "interesting" if len(answered) % 2 == 0 else "not"
            r = post(f"{srv.url}/api/missions/1/queries/{q['idx']}/answer",
                     json={"label": lab})
            assert r.status_code == 200
            answered[q["idx"]] = 1.0 if lab == "interesting" else 0.0
        time.sleep(1.0)
        t_before = get(f"{srv.url}/api/missions/1/state").json()["t"]
    finally:
        srv.kill()  # kill -9: no shutdown handlers run
    srv = Server(db, port, "--no-images")
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            st = get(f"{srv.url}/api/missions/1/state").json()
            # the snapshot of a mission still being built has the persisted time (which
            # may be past t_before) and says it is replaying
            if st["t"] > t_before and not st["replaying"] and not st.get("starting"):
                break
            time.sleep(0.3)
        assert st["t"] > t_before  # the mission continued from where it was
        qs = {q["idx"]: q for q in get(f"{srv.url}/api/missions/1/queries").json()}
        for idx, y in answered.items():
            assert qs[idx]["label"] == y  # no label lost
        assert len(get(f"{srv.url}/api/missions").json()) == 1  # resumed, not restarted
        # the resumed robot has all three labels in its model
        st = get(f"{srv.url}/api/missions/1/state").json()
        # (the default learned prior counts each label's class mix, which sums to 1:
        # "interesting", "not", "interesting" are 2 successes and 1 failure)
        assert MissionConfig().reward == "hier"
        assert sum(st["model"]["successes"]) == pytest.approx(2)
        assert sum(st["model"]["failures"]) == pytest.approx(1)
        q = _wait_delivered(srv.url, exclude=answered)
        assert post(f"{srv.url}/api/missions/1/queries/{q['idx']}/answer",
                    json={"label": "unsure"}).status_code == 200
        # --no-images: the queries are sent and answered, and have no rendered image
        assert get(f"{srv.url}/api/missions/1/queries/{q['idx']}/image").status_code == 404
    finally:
        srv.kill()


def test_twenty_concurrent_clients_lose_nothing(tmp_path):
    """20 clients poll, stream events and race to answer for REEFSCOUT_LOAD_S seconds (20 by
    default; benchmarks/bench_supervisor.py runs 10 minutes) counted from the first delivered
    query (on a loaded machine the mission may need a while to send one); every accepted answer
    is stored, a repeated one is the stored label, and p95 latency stays low."""
    duration = float(os.environ.get("REEFSCOUT_LOAD_S", "20"))
    srv = Server(tmp_path / "s.sqlite", _free_port(), "--speed", "200")
    lat, errors, accepted, repeated = [], [], [], []
    stop, delivered = threading.Event(), threading.Event()
    lock = threading.Lock()

    def client(i):
        with httpx.Client(base_url=srv.url, timeout=10, headers=_auth()) as c:
            rng = np.random.default_rng(i)
            while not stop.is_set():
                t0 = time.perf_counter()
                try:
                    qs = c.get("/api/missions/1/queries").json()
                    c.get("/api/missions/1/state").raise_for_status()
                    d = [q for q in qs if q["status"] == "delivered"]
                    if d:
                        delivered.set()
                        q = d[int(rng.integers(len(d)))]
                        lab = ["interesting", "not"][int(rng.integers(2))]
                        r = c.post(f"/api/missions/1/queries/{q['idx']}/answer",
                                   json={"label": lab, "who": f"client{i}"}, headers=_auth())
                        if r.status_code == 200 and not r.json()["repeated"]:
                            with lock:
                                accepted.append((q["idx"], lab, f"client{i}"))
                        elif r.status_code == 200:  # the label already stored, again
                            with lock:
                                repeated.append((q["idx"], lab))
                        elif r.status_code != 409:
                            errors.append(r.status_code)
                except httpx.HTTPError as e:
                    errors.append(repr(e))
                with lock:
                    lat.append(time.perf_counter() - t0)
                time.sleep(0.05)

    def streamer():
        try:
            with httpx.Client(base_url=srv.url, timeout=None, headers=_auth()) as c, \
                    c.stream("GET", "/api/missions/1/events") as r:
                for line in r.iter_lines():
                    if stop.is_set():
                        break
                    if line.startswith("data:"):
                        json.loads(line[5:])
        except httpx.HTTPError:
            if not stop.is_set():  # a stream may only end when the test stops the server
                errors.append("event stream broke")

    threads = [threading.Thread(target=client, args=(i,)) for i in range(20)]
    threads += [threading.Thread(target=streamer, daemon=True) for _ in range(20)]
    try:
        for t in threads:
            t.start()
        assert delivered.wait(180), "the mission delivered no query in 180 s"
        time.sleep(duration)
        stop.set()
        for t in threads[:20]:
            t.join(30)
        qs = {q["idx"]: q for q in get(f"{srv.url}/api/missions/1/queries").json()}
    finally:
        stop.set()
        srv.kill()
    assert not errors, (errors[:5], srv.output())
    assert accepted, "no query was answered"
    assert len({a[0] for a in accepted}) == len(accepted)  # each query accepted once
    for idx, lab, who in accepted:
        assert qs[idx]["label"] == (1.0 if lab == "interesting" else 0.0)
        assert qs[idx]["labeller"] == who
    for idx, lab in repeated:  # idempotent: only ever the label that was stored
        assert qs[idx]["label"] == (1.0 if lab == "interesting" else 0.0)
    p95 = float(np.percentile(lat, 95))
    print(f"\n20 clients x {duration:.0f} s: {len(lat)} requests, p95 latency {1e3 * p95:.0f} ms, "
          f"{len(accepted)} answers accepted")
    assert p95 < 2.0
