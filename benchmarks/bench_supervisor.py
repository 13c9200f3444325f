"""Supervisor server benchmarks (``reefscout serve`` in a subprocess, HTTP over loopback):

1. **Replay**: a tektite mission of 3.3 simulated hours (13.2 kbit/s, every query answered) is
   stopped and the server restarted; while it replays, 50 concurrent readers call
   ``/api/info`` and ``/api/missions/1/state``.  p50 / p99 latency during the replay, against
   the same readers on the same server once the replay is over (the baseline, same process).
   Target: p99 <= 100 ms for both during the replay.
2. **Restart**: a learned 3-robot fleet (perception pipelines) flown to 75 simulated seconds
   and stopped; the wall time from a new server's ``resume()`` to the mission flying live
   again, from its checkpoint against re-flying it from its stamped answers (the baseline:
   ``checkpoint_s=0``), on copies of one database; and what one checkpoint costs to write.
3. **Load**: 12 robots (three 4-robot fleets) and 10 viewers (each polling state, queries and a
   map layer, holding an event stream, and answering what is delivered) for
   ``REEFSCOUT_BENCH_LOAD_S`` seconds (600 by default: the issue's 10 minutes); p50 / p99 per
   endpoint; every acknowledged label checked in the database, and every query's image.

Writes bench-results/supervisor/{results.csv, table.md, meta.json}.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np
from rich.console import Console

from bench_foundation import report
from reefscout.supervisor.app import NewMission, Supervisor
from reefscout.supervisor.store import Store

OUT = Path("bench-results/supervisor")
TOKEN = "bench-token-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
#: the harness's own polls through one client: ``httpx.get`` builds a TLS context per call
#: (~50 ms of CPU), which would compete with the server being measured
_HTTP = httpx.Client(limits=httpx.Limits(max_keepalive_connections=0))
REPLAY_S = 12_000.0  # 3.3 simulated hours
RESTART_T = 75.0  # simulated seconds the learned fleet of the restart benchmark flies first


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Serve:
    def __init__(self, db: Path, *args: str):
        self.port = _port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = open(db.with_suffix(".log"), "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "reefscout.cli", "serve", "--db", str(db), "--port",
             str(self.port), "--token", TOKEN, "--no-new-mission", *args],
            stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                if _HTTP.get(self.url + "/api/info", headers=AUTH, timeout=1).is_success:
                    return
            except httpx.HTTPError:
                time.sleep(0.1)
        self.kill()
        raise RuntimeError("the server did not start")

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)
        self.log.close()


def _answer_all(store: Store, mid: int) -> int:
    n = 0
    for q in store.queries(mid):
        if q["status"] == "delivered":
            n += store.answer(mid, q["idx"], q["idx"] % 2, "bench")
    return n


def _readers(url: str, n: int, stop: threading.Event, lat: dict, period_s: float
             ) -> threading.Thread:
    """``n`` readers on one asyncio loop (a thread), each asking for ``/api/info`` then the
    state every ``period_s`` seconds (0: as fast as answers come); latencies into ``lat``."""
    import asyncio

    async def reader(c, i):
        await asyncio.sleep(period_s * i / n)  # spread out
        while not stop.is_set():
            t_next = time.perf_counter() + period_s
            for p in ("/api/info", "/api/missions/1/state"):
                t0 = time.perf_counter()
                r = await c.get(p)
                dt = time.perf_counter() - t0
                # not parsed: the readers share one thread, and parsing 36 kB states would
                # delay the next answer's clock
                lat[p].append((dt, r.status_code, b'"resuming":true' in r.content))
            await asyncio.sleep(max(0.0, t_next - time.perf_counter()))

    async def run():
        limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
        async with httpx.AsyncClient(base_url=url, headers=AUTH, timeout=30,
                                     limits=limits) as c:
            await asyncio.gather(*(reader(c, i) for i in range(n)))

    t = threading.Thread(target=lambda: asyncio.run(run()), daemon=True)
    t.start()
    return t


def _pct(xs, q) -> float:
    return float(np.percentile(xs, q)) * 1e3 if xs else float("nan")


def _flown_mission(tmp: Path) -> Path:
    """A database holding a tektite mission flown to REPLAY_S with every query answered and
    its images stored (as a live server stores them); kept in OUT for the next run."""
    cached = OUT / "replay-base.sqlite"
    db = tmp / "replay.sqlite"
    if not cached.exists():
        OUT.mkdir(parents=True, exist_ok=True)
        sup = Supervisor(tmp / "base.sqlite", token=TOKEN, speed=1e6, images=True)
        mid = sup.create(NewMission(world="tektite", world_seed=2023, bandwidth_kbps=13.2,
                                    duration_s=REPLAY_S + 600))
        lm = sup.live[mid]
        t0 = time.perf_counter()
        while lm.mission.t < REPLAY_S and not lm.done:
            _answer_all(sup.store, mid)
            time.sleep(0.01)
        sup.shutdown()
        print(f"mission flown to {Store(tmp / 'base.sqlite').mission(mid)['sim_t']:.0f} s in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        src = sqlite3.connect(tmp / "base.sqlite")
        dst = sqlite3.connect(cached)
        src.backup(dst)
        src.close()
        dst.close()
    shutil.copyfile(cached, db)
    return db


def bench_replay(tmp: Path) -> list[dict]:
    db = _flown_mission(tmp)
    sim_t = Store(db).mission(1)["sim_t"]
    rows = []
    for period_s, what in ((1.0, "50 page-like readers (1 Hz)"), (0.0, "50 readers flat out")):
        run_db = tmp / f"replay-{period_s}.sqlite"
        shutil.copyfile(db, run_db)
        # no checkpoints: this measures the replay itself (a restart under other code)
        srv = Serve(run_db, "--speed", "1", "--checkpoint-s", "0")
        try:
            stop = threading.Event()
            during = {"/api/info": [], "/api/missions/1/state": []}
            t0 = time.perf_counter()
            th = _readers(srv.url, 50, stop, during, period_s)
            while True:
                st = _HTTP.get(srv.url + "/api/missions/1/state", headers=AUTH,
                               timeout=30).json()
                if not st["resuming"]:
                    break
                time.sleep(0.5)
            replay_wall = time.perf_counter() - t0
            stop.set()
            th.join(60)
            after = {"/api/info": [], "/api/missions/1/state": []}
            stop = threading.Event()
            t1 = time.perf_counter()
            th = _readers(srv.url, 50, stop, after, period_s)
            time.sleep(10)
            stop.set()
            th.join(60)
            after_wall = time.perf_counter() - t1
        finally:
            srv.kill()
        n_resuming = sum(bool(res) for _, _, res in during["/api/missions/1/state"])
        for p in during:
            d = [dt for dt, code, _ in during[p] if code == 200]
            a = [dt for dt, code, _ in after[p] if code == 200]
            for q in (50, 99):
                rows.append(dict(
                    name=f"{p} p{q} during a {sim_t / 3600:.1f} h replay, {what}", unit="ms",
                    value=_pct(d, q), baseline=f"after the replay {_pct(a, q):.1f} ms",
                    ratio=f"{_pct(d, q) / max(_pct(a, q), 1e-9):.2f}x"
                    + (" (target p99 <= 100 ms)" if q == 99 else "")))
        n_d = sum(len(v) for v in during.values())
        n_a = sum(len(v) for v in after.values())
        rows.append(dict(name=f"replay of {sim_t:.0f} s under {what} (wall)", unit="s",
                         value=replay_wall, baseline=f"{n_d / replay_wall:.0f} requests/s "
                         f"during ({n_resuming} states said resuming), "
                         f"{n_a / after_wall:.0f}/s after", ratio=""))
    return rows


def bench_restart(tmp: Path) -> list[dict]:
    db = tmp / "restart.sqlite"
    sup = Supervisor(db, token=TOKEN, speed=1e6, images=False)
    mid = sup.create(NewMission(world="small", bandwidth_kbps=13.2, duration_s=1500, robots=3,
                                semantics="learned", seed=7))
    lm = sup.live[mid]
    while lm.mission.t < RESTART_T and not lm.done:
        _answer_all(sup.store, mid)
        time.sleep(0.01)
    lm.stop()  # writes the checkpoint; time it again (all of it, and the mission thread's
    # part: the pickling; compressing and storing run on a writer thread), and its size
    from reefscout.supervisor.mission_checkpoint import pickled

    writes, stalls = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        with lm.lock:
            lm._checkpoint(background=False)
        t1 = time.perf_counter()
        pickled(lm.mission, lm._externals(lm.supervisor))
        writes.append(t1 - t0)
        stalls.append(time.perf_counter() - t1)
    size_mb = len(sup.store.checkpoint(mid)["data"]) / 1e6
    sim_t = lm.mission.t
    sup.shutdown()
    rows, took = [], {}
    for checkpoint_s, how in ((10.0, "from its checkpoint"), (0.0, "re-flown from answers")):
        run_db = tmp / f"restart-{checkpoint_s:g}.sqlite"
        shutil.copyfile(db, run_db)
        b = Supervisor(run_db, token=TOKEN, speed=1.0, images=False, checkpoint_s=checkpoint_s)
        t0 = time.perf_counter()
        b.resume()
        lm = b.live[mid]
        lm.mission  # noqa: B018 - built
        while lm.resuming:
            time.sleep(0.01)
        took[how] = time.perf_counter() - t0
        assert (lm.resumed_from is not None) == (checkpoint_s > 0), how
        b.shutdown()
    fast, slow = took["from its checkpoint"], took["re-flown from answers"]
    rows.append(dict(name=f"restart of a learned 3-robot fleet at t = {sim_t:.0f} s, from its "
                     "checkpoint (wall)", unit="s", value=fast,
                     baseline=f"re-flown from its answers {slow:.1f} s",
                     ratio=f"{slow / fast:.1f}x faster"))
    rows.append(dict(name="one checkpoint of that fleet: the mission thread's part, pickling "
                     "(wall, median of 5)", unit="s", value=float(np.median(stalls)),
                     baseline=f"all of it {np.median(writes):.2f} s (compressed and stored on a "
                     f"writer thread), {size_mb:.1f} MB", ratio=f"{np.median(stalls) / 10:.1%}"
                     " of the flying time (one per 10 s)"))
    return rows


def bench_load(tmp: Path, seconds: float) -> list[dict]:
    db = tmp / "load.sqlite"
    store = Store(db)
    store.close()
    srv = Serve(db, "--speed", "20")
    acked: dict[tuple[int, int], int] = {}
    lat: dict[str, list] = {}
    errors: list = []
    busy: list = []
    lock = threading.Lock()
    stop = threading.Event()
    try:
        for i in range(3):
            r = _HTTP.post(srv.url + "/api/missions", headers=AUTH, timeout=30, json={
                "name": f"fleet {i}", "world": "booby", "robots": 4, "seed": i,
                "bandwidth_kbps": 13.2, "duration_s": 20_000})
            r.raise_for_status()

        def timed(c, method, path, **kw):
            t0 = time.perf_counter()
            r = c.request(method, path, **kw)
            key = path.split("?")[0]
            for mid in (1, 2, 3):
                key = key.replace(f"/missions/{mid}/", "/missions/{mid}/")
            key = key.rsplit("/queries/", 1)[0] + "/queries/{idx}/..." if "/queries/" in key \
                else key
            with lock:
                lat.setdefault(f"{method} {key}", []).append(time.perf_counter() - t0)
            if r.status_code == 503:  # a map layer while the mission lock is busy: retry
                busy.append(path)
            elif r.status_code >= 500:
                errors.append((path, r.status_code))
            return r

        def viewer(i):
            mid = 1 + i % 3
            rng = np.random.default_rng(i)
            with httpx.Client(base_url=srv.url, headers=AUTH, timeout=30) as c:
                while not stop.is_set():
                    timed(c, "GET", f"/api/missions/{mid}/state")
                    qs = timed(c, "GET", f"/api/missions/{mid}/queries").json()
                    timed(c, "GET", f"/api/missions/{mid}/layer/reward.png")
                    for q in [q for q in qs if q["status"] == "delivered"][:1]:
                        timed(c, "GET", f"/api/missions/{mid}/queries/{q['idx']}/image")
                        lab = ["interesting", "not"][int(rng.integers(2))]
                        r = timed(c, "POST", f"/api/missions/{mid}/queries/{q['idx']}/answer",
                                  json={"label": lab, "who": f"viewer{i}"})
                        if r.status_code == 200 and not r.json()["repeated"]:
                            with lock:
                                acked[(mid, q["idx"])] = int(lab == "interesting")
                    stop.wait(1.0)

        def streamer(i):
            mid = 1 + i % 3
            while not stop.is_set():
                try:
                    with httpx.Client(base_url=srv.url, headers=AUTH, timeout=None) as c, \
                            c.stream("GET", f"/api/missions/{mid}/events") as r:
                        for _ in r.iter_lines():
                            if stop.is_set():
                                return
                except httpx.HTTPError:
                    if not stop.is_set():
                        errors.append(("events", "broke"))

        ts = [threading.Thread(target=viewer, args=(i,), daemon=True) for i in range(10)]
        ts += [threading.Thread(target=streamer, args=(i,), daemon=True) for i in range(10)]
        for t in ts:
            t.start()
        time.sleep(seconds)
        stop.set()
        for t in ts[:10]:
            t.join(60)
    finally:
        srv.kill()
    store = Store(db)
    lost = sum(1 for (mid, idx), y in acked.items()
               if store.queries(mid)[idx]["label"] != y)
    no_image = sum(not store.has_images(mid, q["idx"]) for mid in (1, 2, 3)
                   for q in store.queries(mid))
    n_queries = sum(len(store.queries(mid)) for mid in (1, 2, 3))
    rows = [dict(name=f"{k} p99 (12 robots, 10 viewers, {seconds:.0f} s)", unit="ms",
                 value=_pct(v, 99), baseline=f"p50 {_pct(v, 50):.1f} ms, {len(v)} requests",
                 ratio="") for k, v in sorted(lat.items())]
    rows.append(dict(name="labels lost / acknowledged; queries without image / all; 5xx "
                     "other than 503 busy", unit="count", value=float(lost),
                     baseline=f"{lost} / {len(acked)}; {no_image} / {n_queries}; "
                     f"{len(errors)} ({len(busy)} layer 503s: busy, retried by the page)",
                     ratio="target 0 / 0 / 0"))
    return rows


def main() -> int:
    console = Console()
    seconds = float(os.environ.get("REEFSCOUT_BENCH_LOAD_S", "600"))
    with tempfile.TemporaryDirectory() as d:
        rows = bench_replay(Path(d))
        rows += bench_restart(Path(d))
        rows += bench_load(Path(d), seconds)
    report(rows, "reefscout supervisor server benchmarks", OUT,
           {"replay_s": REPLAY_S, "load_s": seconds}, console)
    return 0


if __name__ == "__main__":
    sys.exit(main())
