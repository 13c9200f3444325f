"""Finished jobs of a long experiment, kept in an SQLite file so that a run can be resumed.

A full Table 6.1-6.2 run (1500 missions in each of 192 cells) takes ~10 h on two cores; an
interrupted run should lose at most the jobs that were in flight.  :func:`reefscout.parallel.
run_jobs` stores each job's result here as soon as it finishes (``checkpoint=``) and, when run
again with the same file, returns the stored results instead of recomputing them.

A job is identified by a key its caller derives from everything its result depends on
(parameters, seeds).  The file also records a fingerprint of the reefscout source code it was
written with: results of other code are never mixed in; opening such a file is an error that
says so.  Results are pickled: open only checkpoints you (or your cluster) wrote.

>>> with JobStore(tmp_path / "jobs.sqlite") as store:  # doctest: +SKIP
...     store.put("a", {"found": 3})
...     store.get("a")
{'found': 3}
"""

from __future__ import annotations

import hashlib
import pickle
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .errors import ConfigError, InputError

__all__ = ["JobStore", "source_fingerprint"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    key TEXT PRIMARY KEY,
    result BLOB NOT NULL,
    finished REAL NOT NULL
);
"""
_MISSING = object()


def source_fingerprint(root: str | Path | None = None) -> str:
    """SHA-256 over the Python sources under ``root`` (default: the reefscout package): the
    path and bytes of every ``.py`` file, in sorted order, so it changes with any code."""
    root = Path(__file__).resolve().parent if root is None else Path(root)
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()


class JobStore:
    """The results of finished jobs, by key, in the SQLite file ``path`` (created if missing).

    Parameters
    ----------
    path : the database file
    fingerprint : the code the results belong to (default :func:`source_fingerprint`); a file
        written under another raises :class:`~reefscout.errors.ConfigError`
    """

    def __init__(self, path: str | Path, fingerprint: str | None = None):
        self.path = Path(path)
        self.fingerprint = fingerprint or source_fingerprint()
        if self.path.is_dir():
            raise InputError(f"checkpoint {self.path} is a folder, not a file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30)
            self._db.executescript(_SCHEMA)
            row = self._db.execute("SELECT value FROM meta WHERE name = 'code'").fetchone()
        except sqlite3.DatabaseError as e:
            raise InputError(f"checkpoint {self.path} is not a readable SQLite database "
                             f"({e}); move it away or pass another path") from None
        if row is None:
            self._db.execute("INSERT INTO meta VALUES ('code', ?)", (self.fingerprint,))
        elif row[0] != self.fingerprint:
            self._db.close()
            raise ConfigError(
                f"checkpoint {self.path} holds results of other reefscout code (source "
                f"{row[0][:12]}, this is {self.fingerprint[:12]}); delete it (or pass "
                "--fresh) to start again, or resume with the code that wrote it")

    def __enter__(self) -> JobStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM jobs").fetchone()[0])

    def __contains__(self, key: str) -> bool:
        return self._db.execute("SELECT 1 FROM jobs WHERE key = ?", (key,)).fetchone() \
            is not None

    def put(self, key: str, result: Any) -> None:
        """Store (or replace) one job's result; committed at once."""
        self._db.execute("INSERT OR REPLACE INTO jobs VALUES (?, ?, ?)",
                         (key, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL),
                          time.time()))

    def get(self, key: str, default: Any = _MISSING) -> Any:
        """The stored result of ``key``; ``default`` (or KeyError) if it has none."""
        row = self._db.execute("SELECT result FROM jobs WHERE key = ?", (key,)).fetchone()
        if row is None:
            if default is _MISSING:
                raise KeyError(key)
            return default
        try:
            return pickle.loads(row[0])
        except Exception as e:  # a truncated or foreign blob
            raise InputError(f"checkpoint {self.path}: the result of job {key!r} cannot be "
                             f"read ({type(e).__name__}: {e})") from None

    def found(self, keys: Iterable[str]) -> dict[str, Any]:
        """The stored results among ``keys``: ``{key: result}``."""
        none = object()
        out = {}
        for k in keys:
            v = self.get(k, none)
            if v is not none:
                out[k] = v
        return out
