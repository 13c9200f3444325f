"""The supervisor's SQLite store (WAL): missions, queries with their images, labels (who,
when) and plans.  Everything a restarted server needs to resume a mission is here: a mission
is deterministic given its configuration, seed and the labels with the simulated time each was
applied at, so resuming is a fast replay (:mod:`reefscout.supervisor.live`), from the
mission's latest checkpoint when it has one (:mod:`reefscout.supervisor.mission_checkpoint`).

Safety: a new database file is created readable by its owner only (0600; SQLite gives its
``-wal`` and ``-shm`` files the same mode); an existing one is checked (``PRAGMA
quick_check``) before anything is written to it, and a damaged or foreign file is refused with
:class:`~reefscout.errors.CorruptFileError`, never repaired or overwritten.  A query is stored
with its images in one statement (:meth:`Store.upsert_query`), so no query exists without
them.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any, Literal

from ..errors import CorruptFileError, InputError

__all__ = ["AnswerOutcome", "Store"]

#: what :meth:`Store.answer_query` did: ``new`` (stored), ``same`` (this label was already
#: stored: a retried request), ``conflict`` (another label was), ``not-delivered`` (no such
#: query, or not yet on the supervisor's screen), ``finished`` (the mission is over)
AnswerOutcome = Literal["new", "same", "conflict", "not-delivered", "finished"]

SCHEMA = """
CREATE TABLE IF NOT EXISTS missions (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    world TEXT NOT NULL,
    world_seed INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    config TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'running',
    sim_t REAL NOT NULL DEFAULT 0,
    found INTEGER NOT NULL DEFAULT 0,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS queries (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    idx INTEGER NOT NULL,
    sent_s REAL NOT NULL,
    arrival_s REAL NOT NULL,
    cell_r INTEGER NOT NULL,
    cell_c INTEGER NOT NULL,
    z TEXT NOT NULL,
    value REAL,
    status TEXT NOT NULL,
    image BLOB,
    corrected BLOB,
    label REAL,
    unsure INTEGER NOT NULL DEFAULT 0,
    labeller TEXT,
    answered_at REAL,
    label_sim_s REAL,
    robot INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (mission_id, idx)
);
CREATE TABLE IF NOT EXISTS plans (
    mission_id INTEGER NOT NULL REFERENCES missions(id),
    sim_t REAL NOT NULL,
    n_hotspots INTEGER NOT NULL,
    threshold REAL NOT NULL,
    cells TEXT NOT NULL,
    robot INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (mission_id, robot, sim_t)
);
CREATE TABLE IF NOT EXISTS checkpoints (
    mission_id INTEGER PRIMARY KEY REFERENCES missions(id),
    sim_t REAL NOT NULL,
    code TEXT NOT NULL,
    supervisor TEXT NOT NULL,
    data BLOB NOT NULL,
    written REAL NOT NULL
);
"""

#: Databases written before fleets (no ``robot`` columns) are brought up to date on opening.
_PLANS_WITH_ROBOT = (
    "CREATE TABLE plans_new (mission_id INTEGER NOT NULL REFERENCES missions(id),"
    " sim_t REAL NOT NULL, n_hotspots INTEGER NOT NULL, threshold REAL NOT NULL,"
    " cells TEXT NOT NULL, robot INTEGER NOT NULL DEFAULT 0,"
    " PRIMARY KEY (mission_id, robot, sim_t));"
    "INSERT INTO plans_new (mission_id, sim_t, n_hotspots, threshold, cells)"
    " SELECT mission_id, sim_t, n_hotspots, threshold, cells FROM plans;"
    "DROP TABLE plans; ALTER TABLE plans_new RENAME TO plans;")


class Store:
    """Thread-safe access to the database at ``path`` (created if missing)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.is_dir():
            raise InputError(f"database {self.path} is a folder; expected an SQLite file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.path.exists():  # created by us, for our eyes only
            os.close(os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None,
                                   timeout=30)
        self._db.row_factory = sqlite3.Row
        try:
            self._check()
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(SCHEMA)
            self._migrate()
        except BaseException:
            self._db.close()
            raise

    def _check(self) -> None:
        """Refuse a file that is not an intact SQLite database, before writing anything."""
        if self.path.stat().st_size == 0:
            return  # new (or empty): nothing to lose
        try:
            rows = [r[0] for r in self._db.execute("PRAGMA quick_check").fetchall()]
            tables = {r[0] for r in self._db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as e:
            raise CorruptFileError(
                f"database {self.path} is not a readable SQLite file ({e}); it was not "
                "changed. Move it away (or pass another --db) to start afresh") from None
        if rows != ["ok"]:
            raise CorruptFileError(
                f"database {self.path} is damaged (integrity check: {'; '.join(rows[:3])}); it "
                "was not changed. Restore a backup, or move it away to start afresh")
        if tables and "missions" not in tables:
            raise CorruptFileError(
                f"database {self.path} is an SQLite file of something else (tables "
                f"{sorted(tables)[:5]}); it was not changed. Pass another --db")

    def _columns(self, table: str) -> set[str]:
        return {r["name"] for r in self._db.execute(f"PRAGMA table_info({table})")}

    def _migrate(self) -> None:
        """Add the ``robot`` columns (fleets) to a database from an earlier version, in one
        transaction, keeping every row."""
        if "robot" in self._columns("queries") and "robot" in self._columns("plans"):
            return
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                if "robot" not in self._columns("queries"):
                    self._db.execute("ALTER TABLE queries ADD COLUMN robot INTEGER NOT NULL"
                                     " DEFAULT 0")
                if "robot" not in self._columns("plans"):
                    for stmt in _PLANS_WITH_ROBOT.split(";"):
                        if stmt.strip():
                            self._db.execute(stmt)
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def _exec(self, sql: str, args: tuple = ()) -> sqlite3.Cursor:
        with self._lock:
            return self._db.execute(sql, args)

    # -- missions ----------------------------------------------------------------------------
    def add_mission(self, name: str, world: str, world_seed: int, seed: int,
                    config: dict[str, Any]) -> int:
        cur = self._exec("INSERT INTO missions (name, world, world_seed, seed, config, created)"
                         " VALUES (?, ?, ?, ?, ?, ?)",
                         (name, world, world_seed, seed, json.dumps(config), time.time()))
        return int(cur.lastrowid)

    @staticmethod
    def _mission_row(r: sqlite3.Row) -> dict:
        """A mission row as a dict; a configuration that does not parse becomes ``{}`` with
        the reason in ``config_error`` (the row is reported, not fatal to the others)."""
        d = dict(r)
        try:
            d["config"] = json.loads(r["config"])
            if not isinstance(d["config"], dict):
                raise ValueError(f"expected a JSON object, got {type(d['config']).__name__}")
        except (ValueError, TypeError) as e:
            d["config"], d["config_error"] = {}, f"its stored configuration is unreadable ({e})"
        return d

    def missions(self, status: str | None = None) -> list[dict]:
        sql = "SELECT * FROM missions" + (" WHERE status = ?" if status else "") + " ORDER BY id"
        rows = self._exec(sql, (status,) if status else ()).fetchall()
        return [self._mission_row(r) for r in rows]

    def mission(self, mid: int) -> dict | None:
        r = self._exec("SELECT * FROM missions WHERE id = ?", (mid,)).fetchone()
        return None if r is None else self._mission_row(r)

    def update_mission(self, mid: int, **fields: Any) -> None:
        cols = ", ".join(f"{k} = ?" for k in fields)
        self._exec(f"UPDATE missions SET {cols} WHERE id = ?", (*fields.values(), mid))

    # -- queries -----------------------------------------------------------------------------
    def upsert_query(self, mid: int, q: dict, image: bytes | None = None,
                     corrected: bytes | None = None) -> None:
        """Insert a query (of robot ``q.get("robot", 0)``) or update its status; never
        overwrites a stored label or image."""
        self._exec(
            "INSERT INTO queries (mission_id, idx, sent_s, arrival_s, cell_r, cell_c, z, value,"
            " status, image, corrected, robot) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
            " ON CONFLICT (mission_id, idx) DO UPDATE SET"
            " status = CASE WHEN queries.label IS NULL AND queries.unsure = 0"
            "               THEN excluded.status ELSE queries.status END,"
            " image = COALESCE(queries.image, excluded.image),"
            " corrected = COALESCE(queries.corrected, excluded.corrected)",
            (mid, q["id"], q["sent_s"], q["arrival_s"], int(q["cell"][0]), int(q["cell"][1]),
             json.dumps(q["z"]), None if q["value"] != q["value"] else q["value"], q["status"],
             image, corrected, int(q.get("robot", 0))))

    def queries(self, mid: int, *, with_images: bool = False) -> list[dict]:
        cols = "*" if with_images else ("mission_id, idx, sent_s, arrival_s, cell_r, cell_c, z,"
                                        " value, status, label, unsure, labeller, answered_at,"
                                        " label_sim_s, robot")
        rows = self._exec(f"SELECT {cols} FROM queries WHERE mission_id = ? ORDER BY idx",
                          (mid,)).fetchall()
        return [dict(r) | {"z": json.loads(r["z"])} for r in rows]

    def has_images(self, mid: int, idx: int) -> bool:
        """Whether query ``idx`` is stored with its images."""
        r = self._exec("SELECT image IS NOT NULL AND corrected IS NOT NULL FROM queries WHERE"
                       " mission_id = ? AND idx = ?", (mid, idx)).fetchone()
        return bool(r and r[0])

    def without_images(self, mid: int) -> list[tuple[int, tuple[int, int]]]:
        """``(idx, cell)`` of mission ``mid``'s queries stored without their images."""
        rows = self._exec("SELECT idx, cell_r, cell_c FROM queries WHERE mission_id = ? AND"
                          " (image IS NULL OR corrected IS NULL) ORDER BY idx",
                          (mid,)).fetchall()
        return [(r["idx"], (r["cell_r"], r["cell_c"])) for r in rows]

    def add_images(self, mid: int, idx: int, image: bytes, corrected: bytes) -> None:
        """Give query ``idx`` the images it lacks (one stored by a server that rendered
        none); images it has are kept."""
        self._exec("UPDATE queries SET image = COALESCE(image, ?), corrected ="
                   " COALESCE(corrected, ?) WHERE mission_id = ? AND idx = ?",
                   (image, corrected, mid, idx))

    def query_image(self, mid: int, idx: int, kind: str) -> bytes | None:
        col = "corrected" if kind == "corrected" else "image"
        r = self._exec(f"SELECT {col} FROM queries WHERE mission_id = ? AND idx = ?",
                       (mid, idx)).fetchone()
        return None if r is None else r[0]

    def answer(self, mid: int, idx: int, label: int | None, labeller: str) -> bool:
        """Record the supervisor's answer (``None``: unsure) for a delivered query; True only
        if this call stored it (see :meth:`answer_query` for why not)."""
        return self.answer_query(mid, idx, label, labeller) == "new"

    def answer_query(self, mid: int, idx: int, label: int | None,
                     labeller: str) -> AnswerOutcome:
        """Record the supervisor's answer (``None``: unsure) for a delivered query of a
        running or paused mission, atomically; returns what happened (:data:`AnswerOutcome`).
        The same label again is ``same`` (a client retrying after a lost reply), not an
        error; the stored labeller and time are kept."""
        with self._lock:
            m = self._db.execute("SELECT status FROM missions WHERE id = ?", (mid,)).fetchone()
            r = self._db.execute("SELECT status, label, unsure FROM queries WHERE mission_id = ?"
                                 " AND idx = ?", (mid, idx)).fetchone()
            if m is None or r is None:
                return "not-delivered"
            if r["status"] in ("answered", "unsure"):
                stored = None if r["unsure"] else r["label"]
                same = (stored is None) == (label is None) and (
                    label is None or float(label) == stored)
                return "same" if same else "conflict"
            if m["status"] not in ("running", "paused"):
                return "finished"
            if r["status"] != "delivered":
                return "not-delivered"
            self._db.execute("UPDATE queries SET label = ?, unsure = ?, labeller = ?,"
                             " answered_at = ?, status = ? WHERE mission_id = ? AND idx = ?",
                             (None if label is None else float(label), int(label is None),
                              labeller, time.time(), "unsure" if label is None else "answered",
                              mid, idx))
            return "new"

    def unapplied_answers(self, mid: int) -> list[dict]:
        """Answers the mission has not yet applied (no simulated time stamped)."""
        rows = self._exec("SELECT idx, label, unsure FROM queries WHERE mission_id = ? AND"
                          " status IN ('answered', 'unsure') AND label_sim_s IS NULL"
                          " ORDER BY answered_at, idx", (mid,)).fetchall()
        return [dict(r) for r in rows]

    def stamp_answer(self, mid: int, idx: int, sim_t: float) -> None:
        self._exec("UPDATE queries SET label_sim_s = ? WHERE mission_id = ? AND idx = ?",
                   (sim_t, mid, idx))

    def last_event_s(self, mid: int) -> float:
        """The latest simulated time (s) anything of mission ``mid`` was persisted at: its
        ``sim_t``, a plan, a query sent, delivered or answered.  A mission resumed after a
        crash may have flown past its last ``sim_t`` before it died; until it is past this
        time again its replay must not take in a new answer, or what the dead process stored
        would belong to another mission than the one flown from the stamped answers."""
        r = self._exec(
            "SELECT MAX(t) FROM ("
            " SELECT sim_t AS t FROM missions WHERE id = ?1"
            " UNION ALL SELECT MAX(sim_t) FROM plans WHERE mission_id = ?1"
            " UNION ALL SELECT MAX(sent_s) FROM queries WHERE mission_id = ?1"
            " UNION ALL SELECT MAX(label_sim_s) FROM queries WHERE mission_id = ?1"
            " UNION ALL SELECT MAX(arrival_s) FROM queries WHERE mission_id = ?1"
            "  AND status != 'in flight')", (mid,)).fetchone()
        return 0.0 if r is None or r[0] is None else float(r[0])

    def applied_answers(self, mid: int) -> list[dict]:
        rows = self._exec("SELECT idx, label, unsure, label_sim_s FROM queries WHERE"
                          " mission_id = ? AND label_sim_s IS NOT NULL ORDER BY label_sim_s,"
                          " idx", (mid,)).fetchall()
        return [dict(r) for r in rows]

    # -- plans -------------------------------------------------------------------------------
    def add_plan(self, mid: int, sim_t: float, n_hotspots: int, threshold: float,
                 cells: list, robot: int = 0) -> None:
        """Record robot ``robot``'s plan made at ``sim_t`` (kept once: a replay after a
        restart re-makes the same plans)."""
        self._exec("INSERT OR IGNORE INTO plans (mission_id, sim_t, n_hotspots, threshold,"
                   " cells, robot) VALUES (?, ?, ?, ?, ?, ?)",
                   (mid, sim_t, n_hotspots, threshold, json.dumps(cells), int(robot)))

    def plans(self, mid: int) -> list[dict]:
        rows = self._exec("SELECT sim_t, n_hotspots, threshold, robot FROM plans WHERE"
                          " mission_id = ? ORDER BY sim_t, robot", (mid,)).fetchall()
        return [dict(r) for r in rows]

    # -- checkpoints -------------------------------------------------------------------------
    def put_checkpoint(self, mid: int, sim_t: float, code: str, supervisor: dict,
                       data: bytes) -> None:
        """Keep ``data`` (:func:`reefscout.supervisor.mission_checkpoint.dumps`) as mission
        ``mid``'s checkpoint at ``sim_t``, replacing the one before in one statement (a crash
        leaves the old one or the new one, never half of either)."""
        self._exec("INSERT OR REPLACE INTO checkpoints (mission_id, sim_t, code, supervisor,"
                   " data, written) VALUES (?, ?, ?, ?, ?, ?)",
                   (mid, float(sim_t), code, json.dumps(supervisor), data, time.time()))

    def checkpoint(self, mid: int) -> dict | None:
        """Mission ``mid``'s checkpoint (``sim_t``, ``code``, ``supervisor``, ``data``), or
        None."""
        r = self._exec("SELECT sim_t, code, supervisor, data FROM checkpoints WHERE"
                       " mission_id = ?", (mid,)).fetchone()
        return None if r is None else dict(r) | {"supervisor": json.loads(r["supervisor"])}

    def drop_checkpoint(self, mid: int) -> None:
        self._exec("DELETE FROM checkpoints WHERE mission_id = ?", (mid,))
