"""Run many independent, seeded jobs: serially, in local processes, or on a Dask cluster.

Every job ``i`` gets ``rng_i = numpy.random.default_rng(SeedSequence(seed).spawn(n)[i])``, so
results depend only on ``(seed, i, params_i)``: the same on every backend, any worker count and
any completion order.  Results come back in input order.

>>> def trial(p, rng):
...     return p * rng.random()
>>> run_jobs(trial, [1.0, 2.0], seed=0, backend="serial")  # doctest: +SKIP

For a real cluster start ``dask scheduler`` and ``dask worker tcp://host:8786`` on the machines
and pass ``cluster="tcp://host:8786"`` (the CLI's ``--cluster``); the function must be importable
or picklable by cloudpickle on the workers, and reefscout installed there.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing
import os
import pickle
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from .checkpoint import JobStore
from .errors import ConfigError

__all__ = ["BACKENDS", "job_key", "job_rngs", "run_jobs"]

log = logging.getLogger(__name__)

BACKENDS = ("serial", "process", "dask")
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                "NUMBA_NUM_THREADS", "OPENCV_FOR_THREADS_NUM")
Progress = Callable[[int, int], None]


def job_seeds(seed: int | np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """The ``n`` independent child seed sequences of ``seed`` (``SeedSequence.spawn``)."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return ss.spawn(n)


def job_rngs(seed: int | np.random.SeedSequence, n: int) -> list[np.random.Generator]:
    """The Generators jobs ``0..n-1`` receive."""
    return [np.random.default_rng(s) for s in job_seeds(seed, n)]


def _call(fn: Callable[[Any, np.random.Generator], Any], params: Any,
          seed: np.random.SeedSequence) -> Any:
    return fn(params, np.random.default_rng(seed))


def _watch_parent() -> None:
    """In a local worker: exit as soon as the run that started it dies.  Ctrl-C stops the
    workers with it, but a run killed outright cleans nothing up, and its workers would go on
    with the jobs queued for them, then wait for more forever."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def watch() -> None:
        parent.join()  # returns when the parent's sentinel closes: it has died
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="reefscout-watch-parent").start()


def job_key(fn: Callable, params: Any, seed: np.random.SeedSequence) -> str:
    """The default checkpoint key of a job: a SHA-256 of the function's name, the pickled
    parameters and the job's seed sequence (entropy and spawn key, so its index)."""
    blob = pickle.dumps((fn.__module__, fn.__qualname__, params, seed.entropy,
                         seed.spawn_key), protocol=4)
    return hashlib.sha256(blob).hexdigest()


def _env_workers() -> int | None:
    """``$REEFSCOUT_WORKERS``: how many local processes experiments use by default (a busy
    robot or a test run on two cores may want 1); None when unset."""
    raw = os.environ.get("REEFSCOUT_WORKERS")
    if raw is None or raw.strip() == "":
        return None
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"REEFSCOUT_WORKERS={raw!r}; expected a positive integer (local "
                          "processes for experiments)")
    return n


def run_jobs(fn: Callable[[Any, np.random.Generator], Any], params: Sequence[Any], *,
             seed: int | np.random.SeedSequence, backend: str = "process",
             n_workers: int | None = None, cluster: Any = None,
             progress: Progress | None = None, checkpoint: str | Path | JobStore | None = None,
             keys: Sequence[str] | None = None) -> list[Any]:
    """Evaluate ``fn(params[i], rng_i)`` for every ``i``; return the results in order.

    Parameters
    ----------
    fn : callable ``(params, rng) -> result``; must be picklable for the process/dask backends
        (a module-level function)
    params : one entry per job
    seed : root seed; job seeds are ``SeedSequence(seed).spawn(len(params))``
    backend : ``"serial"``, ``"process"`` (default; local processes, spawn start method) or
        ``"dask"``; giving ``cluster`` implies ``"dask"``
    n_workers : local processes (default: ``$REEFSCOUT_WORKERS`` if set, else the CPU count;
        1 runs the jobs in this process); ignored for dask
    cluster : a ``distributed.Client`` or a scheduler address such as ``"tcp://host:8786"``
    progress : called as ``progress(done, total)`` after each job completes (and once at the
        start with the jobs a checkpoint already holds, if any)
    checkpoint : an SQLite file (or open :class:`~reefscout.checkpoint.JobStore`) that keeps
        each result as soon as its job finishes; jobs it already holds are not run again, so
        an interrupted run resumes where it stopped
    keys : with ``checkpoint``, one unique key per job naming everything its result depends
        on (default :func:`job_key`, which includes the job's index); pass your own to reuse
        results across runs that order or number their jobs differently
    """
    params = list(params)
    if n_workers is None:
        n_workers = _env_workers()
    if cluster is not None:
        backend = "dask"
    if backend not in BACKENDS:
        raise ConfigError(f"backend={backend!r}; expected one of {BACKENDS}")
    if backend == "dask" and cluster is None:
        raise ConfigError("the dask backend needs cluster= (a distributed.Client or a "
                          "scheduler address like 'tcp://127.0.0.1:8786')")
    if keys is not None and checkpoint is None:
        raise ConfigError("keys= names jobs in a checkpoint; pass checkpoint= too")
    n = len(params)
    seeds = job_seeds(seed, n)
    results: list[Any] = [None] * n
    if n == 0:
        return results
    store = None
    if checkpoint is not None:
        keys = [job_key(fn, p, s) for p, s in zip(params, seeds, strict=True)] \
            if keys is None else [str(k) for k in keys]
        if len(keys) != n or len(set(keys)) != n:
            raise ConfigError(f"keys: expected {n} distinct keys, one per job; got "
                              f"{len(set(keys))} distinct of {len(keys)}")
        store = checkpoint if isinstance(checkpoint, JobStore) else JobStore(checkpoint)
    try:
        held = store.found(keys) if store is not None else {}
        todo = []
        for i in range(n):
            if store is not None and keys[i] in held:
                results[i] = held[keys[i]]
            else:
                todo.append(i)
        done = n - len(todo)
        if progress and done:
            progress(done, n)

        def finish(i: int, result: Any) -> None:
            nonlocal done
            results[i] = result
            if store is not None:
                store.put(keys[i], result)
            done += 1
            if progress:
                progress(done, n)

        jobs = [(i, params[i], seeds[i]) for i in todo]
        if not jobs:
            return results
        if backend == "serial" or (backend == "process" and
                                   (n_workers == 1 or len(jobs) == 1)):
            for i, p, s in jobs:
                finish(i, _call(fn, p, s))
        elif backend == "process":
            _run_processes(fn, jobs, n_workers, finish)
        else:
            _run_dask(fn, jobs, cluster, finish)
    finally:
        if store is not None and store is not checkpoint:
            store.close()
    return results


def _run_processes(fn, jobs, n_workers, finish) -> None:
    workers = min(len(jobs), n_workers or os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"n_workers={n_workers}; expected at least 1")
    # spawn: forking a process that already runs OpenMP/numba/OpenCV threads can deadlock.
    ctx = multiprocessing.get_context("spawn")
    # Each worker gets its share of the cores for its own thread pools (torch, numba, BLAS,
    # OpenCV): without this, 2 workers x 2 threads on 2 cores spin against each other and run
    # many times slower.  Spawned children read these variables when they import the libraries.
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: threads for k in _THREAD_VARS})
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=_watch_parent) as pool:
            pending = {pool.submit(_call, fn, p, s): i for i, p, s in jobs}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        finish(pending.pop(fut), fut.result())
            except BaseException:
                # a failed job (or Ctrl-C) ends the run now: leaving the pool would wait
                # for every queued job first, hours of work whose failure is already known
                for fut in pending:
                    fut.cancel()
                raise
    finally:  # the workers (spawned on demand) have inherited the limits by now
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_dask(fn, jobs, cluster, finish) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - distributed is a dependency
        raise ConfigError("the dask backend needs `pip install distributed`") from None
    own = not isinstance(cluster, Client)
    client = Client(cluster) if own else cluster
    try:
        idx, ps, ss = zip(*jobs, strict=True)
        futures = client.map(_call, [fn] * len(jobs), ps, ss, pure=False)
        index = {f.key: i for i, f in zip(idx, futures, strict=True)}
        try:
            for fut in as_completed(futures):
                finish(index[fut.key], fut.result())
        except BaseException:
            client.cancel(futures)  # as with local processes: stop at the first failure
            raise
    finally:
        if own:
            client.close()
