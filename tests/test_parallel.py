"""parallel.run_jobs: identical results on every backend, including a real Dask cluster."""

import numpy as np
import pytest

from reefscout.checkpoint import JobStore, source_fingerprint
from reefscout.errors import ConfigError, InputError
from reefscout.parallel import job_rngs, run_jobs


def draw(params, rng):
    """A job whose result depends on its parameters and every bit of its generator."""
    scale, n = params
    return float(scale * rng.standard_normal(n).sum()), rng.integers(0, 2**62, 3).tolist()


def fail_on_three(params, rng):
    if params == 3:
        raise RuntimeError("job 3 failed")
    return params


PARAMS = [(float(s), n) for s, n in zip(range(1, 13), [5, 50, 500] * 4, strict=True)]


def test_serial_results_are_the_documented_seeds():
    out = run_jobs(draw, PARAMS, seed=42, backend="serial")
    for p, r, res in zip(PARAMS, job_rngs(42, len(PARAMS)), out, strict=True):
        assert res == draw(p, r)


def test_process_backend_matches_serial():
    seen = []
    serial = run_jobs(draw, PARAMS, seed=7, backend="serial")
    procs = run_jobs(draw, PARAMS, seed=7, backend="process", n_workers=2,
                     progress=lambda done, total: seen.append((done, total)))
    assert procs == serial
    assert seen == [(k, len(PARAMS)) for k in range(1, len(PARAMS) + 1)]
    assert run_jobs(draw, PARAMS, seed=8, backend="serial") != serial


def test_dask_local_cluster_matches_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    serial = run_jobs(draw, PARAMS, seed=7, backend="serial")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1")
        seen = []
        # by address, as a user on another machine would pass it
        out = run_jobs(draw, PARAMS, seed=7, cluster=cluster.scheduler_address,
                       progress=lambda d, t: seen.append(d))
        assert out == serial
        assert sorted(seen) == list(range(1, len(PARAMS) + 1))
        with distributed.Client(cluster) as client:  # or with a client already connected
            assert run_jobs(draw, PARAMS, seed=7, cluster=client) == serial
            with pytest.raises(RuntimeError, match="job 3 failed"):
                run_jobs(fail_on_three, [1, 2, 3], seed=0, cluster=client)
            marks = tmp_path / "marks"
            marks.mkdir()
            with pytest.raises(RuntimeError, match="job 0 failed"):  # the rest cancelled
                run_jobs(fail_first_then_mark, [(str(marks), i) for i in range(60)], seed=0,
                         cluster=client)
            assert len(list(marks.glob("*.ran"))) < 30
            # the cluster's results land in the checkpoint as they come back
            names = [f"job{i}" for i in range(len(PARAMS))]
            db = tmp_path / "dask.sqlite"
            assert run_jobs(draw, PARAMS, seed=7, cluster=client, checkpoint=db,
                            keys=names) == serial
    CALLS.clear()
    assert run_jobs(counted, PARAMS, seed=7, backend="serial", checkpoint=db,
                    keys=names) == serial
    assert CALLS == []


def test_errors_propagate_and_bad_arguments():
    with pytest.raises(RuntimeError, match="job 3 failed"):
        run_jobs(fail_on_three, [1, 2, 3, 4], seed=0, backend="process", n_workers=2)
    with pytest.raises(ConfigError, match="backend"):
        run_jobs(draw, PARAMS, seed=0, backend="threads")
    with pytest.raises(ConfigError, match="cluster"):
        run_jobs(draw, PARAMS, seed=0, backend="dask")
    assert run_jobs(draw, [], seed=0) == []
    ss = np.random.SeedSequence(3)
    assert run_jobs(draw, PARAMS[:2], seed=ss, backend="serial") == \
        run_jobs(draw, PARAMS[:2], seed=3, backend="serial")


def worker_threads(_params, _rng):
    import os

    return os.environ.get("OMP_NUM_THREADS"), os.environ.get("NUMBA_NUM_THREADS")


def test_process_workers_share_the_cores():
    import os

    before = os.environ.get("OMP_NUM_THREADS")
    out = run_jobs(worker_threads, [0, 1], seed=0, backend="process", n_workers=2)
    expect = str(max(1, (os.cpu_count() or 1) // 2))
    assert out == [(expect, expect)] * 2
    assert os.environ.get("OMP_NUM_THREADS") == before  # the parent is left as it was


CALLS: list = []
FAIL: set = set()


def counted(params, rng):
    """``draw``, recording each call (serial backend: same process) and failing on FAIL."""
    CALLS.append(params)
    if params in FAIL:
        raise RuntimeError(f"job {params} failed")
    return draw(params, rng)


def test_an_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    db = tmp_path / "jobs.sqlite"
    full = run_jobs(draw, PARAMS, seed=5, backend="serial")
    CALLS.clear()
    FAIL.add(PARAMS[5])
    try:
        with pytest.raises(RuntimeError, match="failed"):
            run_jobs(counted, PARAMS, seed=5, backend="serial", checkpoint=db)
    finally:
        FAIL.clear()
    assert CALLS == PARAMS[:6]
    with JobStore(db) as store:
        assert len(store) == 5  # every job that finished, none that did not
    CALLS.clear()
    seen = []
    out = run_jobs(counted, PARAMS, seed=5, backend="serial", checkpoint=db,
                   progress=lambda d, t: seen.append((d, t)))
    assert CALLS == PARAMS[5:]  # only what was missing ran
    assert out == full  # and the results are those of an uninterrupted run
    assert seen[0] == (5, 12) and seen[-1] == (12, 12)
    CALLS.clear()
    assert run_jobs(counted, PARAMS, seed=5, backend="serial", checkpoint=db) == full
    assert CALLS == []
    # another seed is another set of jobs (the default key holds the job's seed)
    assert run_jobs(counted, PARAMS[:2], seed=6, backend="serial", checkpoint=db) == \
        run_jobs(draw, PARAMS[:2], seed=6, backend="serial")
    assert CALLS == PARAMS[:2]


def test_process_runs_extend_a_checkpoint_and_custom_keys(tmp_path):
    db = tmp_path / "jobs.sqlite"
    full = run_jobs(draw, PARAMS, seed=9, backend="serial")
    # the first jobs of a longer list have the same seeds, so the same default keys
    assert run_jobs(draw, PARAMS[:6], seed=9, n_workers=2, checkpoint=db) == full[:6]
    seen = []
    assert run_jobs(draw, PARAMS, seed=9, n_workers=2, checkpoint=db,
                    progress=lambda d, t: seen.append(d)) == full
    assert seen[0] == 6 and len(seen) == 7
    # with keys of its own, a job is found whatever its position
    keyed = tmp_path / "keyed.sqlite"
    names = [f"p{s}" for s, _ in PARAMS]
    first = run_jobs(lambda p, r: p[0] * 2, PARAMS, seed=0, backend="serial",
                     checkpoint=keyed, keys=names)
    CALLS.clear()
    back = run_jobs(counted, PARAMS[::-1], seed=1, backend="serial", checkpoint=keyed,
                    keys=names[::-1])
    assert back == first[::-1] and CALLS == []


def test_checkpoint_errors_name_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="checkpoint= too"):
        run_jobs(draw, PARAMS[:2], seed=0, backend="serial", keys=["a", "b"])
    with pytest.raises(ConfigError, match="distinct keys"):
        run_jobs(draw, PARAMS[:2], seed=0, backend="serial", checkpoint=tmp_path / "k",
                 keys=["a", "a"])
    with pytest.raises(ConfigError, match="distinct keys"):
        run_jobs(draw, PARAMS[:2], seed=0, backend="serial", checkpoint=tmp_path / "k",
                 keys=["a"])
    JobStore(tmp_path / "old.sqlite", fingerprint="1" * 64).close()
    with pytest.raises(ConfigError, match="other reefscout code"):
        run_jobs(draw, PARAMS[:2], seed=0, backend="serial", checkpoint=tmp_path / "old.sqlite")
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 100)
    with pytest.raises(InputError, match="not a readable SQLite"):
        JobStore(tmp_path / "junk.sqlite")
    with pytest.raises(InputError, match="folder"):
        JobStore(tmp_path)
    with JobStore(tmp_path / "s.sqlite") as store:
        store.put("x", [1, 2])
        assert "x" in store and "y" not in store and store.get("y", None) is None
        with pytest.raises(KeyError):
            store.get("y")
        store._db.execute("UPDATE jobs SET result = ? WHERE key = 'x'", (b"\x80\x05trunc",))
        with pytest.raises(InputError, match="cannot be read"):
            store.get("x")


def test_source_fingerprint_follows_the_code(tmp_path):
    fp = source_fingerprint()
    assert len(fp) == 64 and fp == source_fingerprint()
    with JobStore(tmp_path / "j.sqlite") as store:
        assert store.fingerprint == fp
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "notes.txt").write_text("not code")
    prints = [source_fingerprint(pkg)]
    (pkg / "notes.txt").write_text("still not code")
    assert source_fingerprint(pkg) == prints[0]
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    prints.append(source_fingerprint(pkg))
    (pkg / "sub" / "b.py").rename(pkg / "b.py")
    prints.append(source_fingerprint(pkg))
    assert len(set(prints)) == 3


def test_workers_stop_when_their_run_is_killed(tmp_path):
    """A run killed outright (SIGKILL, no clean-up) leaves no worker behind, neither running
    the jobs queued for it nor waiting for more."""
    import os
    import signal
    import subprocess
    import sys
    import time

    log = tmp_path / "jobs.log"
    script = tmp_path / "run.py"
    script.write_text(
        "import os, time\n"
        "from reefscout.parallel import run_jobs\n"
        "def job(p, rng):\n"
        f"    open({str(log)!r}, 'a').write(f'{{os.getpid()}}\\n')\n"
        "    time.sleep(0.5)\n"
        "    return p\n"
        "if __name__ == '__main__':\n"
        "    run_jobs(job, list(range(40)), seed=0, n_workers=2)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env)

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.monotonic() + 60
    while (not log.exists() or len(set(log.read_text().split())) < 2) and \
            time.monotonic() < deadline:
        time.sleep(0.1)
    workers = {int(p) for p in log.read_text().split()}
    assert len(workers) == 2, "the workers never started"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [w for w in workers if alive(w)]
    for w in left:  # do not leave them to the next test
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived their run"
    assert len(log.read_text().split()) < 40


def fail_first_then_mark(params, rng):
    """Job 0 fails at once; every other job leaves a file, so a test can see which ran."""
    import time
    from pathlib import Path

    folder, i = params
    if i == 0:
        raise RuntimeError("job 0 failed")
    time.sleep(0.05)
    Path(folder, f"{i}.ran").touch()
    return i


def test_a_failed_job_stops_a_process_run_instead_of_running_the_rest(tmp_path):
    """The pool keeps at most a few jobs ahead of its workers; the rest are cancelled, not
    run to the end before the error is raised (hours of work in a long sweep)."""
    params = [(str(tmp_path), i) for i in range(60)]
    with pytest.raises(RuntimeError, match="job 0 failed"):
        run_jobs(fail_first_then_mark, params, seed=0, backend="process", n_workers=2)
    ran = len(list(tmp_path.glob("*.ran")))
    assert ran < 30  # without cancelling, all 59 others run


def _pid(p, rng):
    import os

    return os.getpid()


def test_reefscout_workers_sets_the_default_processes(monkeypatch):
    """``$REEFSCOUT_WORKERS=1``: the jobs run in this process unless ``n_workers`` says
    otherwise; a bad value is refused by name."""
    import os

    monkeypatch.setenv("REEFSCOUT_WORKERS", "1")
    assert set(run_jobs(_pid, [0, 1, 2], seed=0)) == {os.getpid()}
    assert os.getpid() not in run_jobs(_pid, [0, 1], seed=0, n_workers=2)
    for bad in ("0", "two"):
        monkeypatch.setenv("REEFSCOUT_WORKERS", bad)
        with pytest.raises(ConfigError, match="REEFSCOUT_WORKERS"):
            run_jobs(_pid, [0, 1], seed=0)
