"""parallel.run_jobs: identical results on every backend, including a real Dask cluster."""

import numpy as np
import pytest

from reefscout.errors import ConfigError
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


def test_dask_local_cluster_matches_serial():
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
