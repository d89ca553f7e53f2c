"""Trainee records: every attempt in one SQLite file (stdlib ``sqlite3``).

The file (schema version :data:`SCHEMA_VERSION` in ``PRAGMA user_version``) holds trainees,
attempts (exercise, start/end, duration, pass/fail, score, how it ended, the faults injected),
every criterion's measured value and verdict, and each attempt's trace at the control rate (a
compressed ``.npz`` blob, :mod:`.trace`). The default file is per user:
``platformdirs.user_data_dir("awp-console")/records.sqlite`` when platformdirs is installed, else
``$XDG_DATA_HOME`` (or ``~/.local/share``) ``/awp-console/records.sqlite``; ``--db`` overrides it.

``Records(path)`` opens (creating) the file; :meth:`Records.save` stores an
:class:`~awp_console.training.exercise.AttemptResult`; :meth:`Records.trace` (and
:func:`load_trace`) give an attempt's trace back for replay.
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
from pathlib import Path

from awp_console.errors import InputError
from awp_console.training.trace import COLUMNS, Trace, from_blob, to_blob


def _new_id(cur: sqlite3.Cursor) -> int:
    """The row id of the row ``cur``'s INSERT made (sqlite3 sets it on every INSERT)."""
    assert cur.lastrowid is not None
    return cur.lastrowid


SCHEMA_VERSION = 1
FILE_NAME = "records.sqlite"

_SCHEMA = """
CREATE TABLE trainees (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    created_at TEXT NOT NULL
);
CREATE TABLE attempts (
    id INTEGER PRIMARY KEY,
    trainee_id INTEGER NOT NULL REFERENCES trainees(id),
    exercise TEXT NOT NULL,
    exercise_title TEXT NOT NULL,
    started_at TEXT NOT NULL,
    ended_at TEXT NOT NULL,
    duration_s REAL NOT NULL,
    passed INTEGER NOT NULL,
    score REAL NOT NULL,
    ended_by TEXT NOT NULL,
    autopilot INTEGER NOT NULL,
    faults TEXT NOT NULL
);
CREATE INDEX attempts_trainee ON attempts(trainee_id);
CREATE TABLE criteria (
    attempt_id INTEGER NOT NULL REFERENCES attempts(id) ON DELETE CASCADE,
    position INTEGER NOT NULL,
    metric TEXT NOT NULL,
    op TEXT NOT NULL,
    threshold REAL NOT NULL,
    unit TEXT NOT NULL,
    value REAL,
    passed INTEGER NOT NULL,
    label TEXT NOT NULL,
    PRIMARY KEY (attempt_id, position)
);
CREATE TABLE metrics (
    attempt_id INTEGER NOT NULL REFERENCES attempts(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    value REAL,
    PRIMARY KEY (attempt_id, name)
);
CREATE TABLE traces (
    attempt_id INTEGER PRIMARY KEY REFERENCES attempts(id) ON DELETE CASCADE,
    format TEXT NOT NULL,
    columns TEXT NOT NULL,
    rows INTEGER NOT NULL,
    rate_hz REAL NOT NULL,
    data BLOB NOT NULL
);
"""

#: the columns of ``records export --csv`` (one row per attempt)
EXPORT_COLUMNS = (
    "id",
    "trainee",
    "exercise",
    "started_at",
    "ended_at",
    "duration_s",
    "passed",
    "score",
    "ended_by",
    "autopilot",
)


def default_path() -> Path:
    """The per-user records file (see the module docstring)."""
    try:
        import platformdirs
    except ModuleNotFoundError:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share") / "awp-console"
    else:
        base = Path(platformdirs.user_data_dir("awp-console", appauthor=False))
    return base / FILE_NAME


def _num(v: float | None) -> float | None:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


class Records:
    """One records file; use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path | None = None, *, create: bool = True):
        self.path = Path(path) if path is not None else default_path()
        if self.path.is_dir():
            raise InputError(f"records file {self.path}: is a folder (--db wants a file)")
        if not create and not self.path.exists():
            raise InputError(f"records file {self.path}: no such file (no attempt recorded there yet)")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(self.path)
        except (OSError, sqlite3.Error) as e:
            raise InputError(f"records file {self.path}: cannot open: {e}") from None
        self.db.row_factory = sqlite3.Row
        try:
            self.db.execute("PRAGMA foreign_keys = ON")
            version = self.db.execute("PRAGMA user_version").fetchone()[0]
            tables = self.db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        except sqlite3.DatabaseError as e:
            self.db.close()
            raise InputError(f"records file {self.path}: not an awp-console records file ({e})") from None
        if version == 0 and tables == 0:
            with self.db:
                self.db.executescript(_SCHEMA)
                self.db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        elif version != SCHEMA_VERSION:
            self.db.close()
            what = "no awp-console schema" if version == 0 else f"schema version {version}"
            raise InputError(f"records file {self.path}: {what}, this awp-console reads version {SCHEMA_VERSION}")

    def __enter__(self) -> Records:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    # -- writing ----------------------------------------------------------------------------
    def trainee_id(self, name: str) -> int:
        """The trainee's id (signed in by name; created on first use)."""
        name = name.strip()
        if not name:
            raise InputError("trainee: a name is needed (got an empty one)")
        row = self.db.execute("SELECT id FROM trainees WHERE name = ?", (name,)).fetchone()
        if row is not None:
            return int(row[0])
        from awp_console.training.attempt import utc_now

        with self.db:
            cur = self.db.execute("INSERT INTO trainees (name, created_at) VALUES (?, ?)", (name, utc_now()))
        return _new_id(cur)

    def save(self, result, rate_hz: float = 100.0) -> int:
        """Store one finished attempt with its criteria, metrics and trace; its record id."""
        tid = self.trainee_id(result.trainee)
        ex = result.exercise
        with self.db:
            cur = self.db.execute(
                "INSERT INTO attempts (trainee_id, exercise, exercise_title, started_at, ended_at, duration_s,"
                " passed, score, ended_by, autopilot, faults) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    tid,
                    ex.id,
                    ex.title,
                    result.started_at,
                    result.ended_at,
                    float(result.duration_s),
                    int(result.passed),
                    float(result.score),
                    result.ended_by,
                    int(result.autopilot),
                    json.dumps(result.faults),
                ),
            )
            aid = _new_id(cur)
            self.db.executemany(
                "INSERT INTO criteria VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    (aid, i, c.metric, c.op, c.threshold, c.unit, _num(c.value), int(c.passed), c.label)
                    for i, c in enumerate(result.criteria)
                ],
            )
            self.db.executemany(
                "INSERT INTO metrics VALUES (?, ?, ?)", [(aid, k, _num(v)) for k, v in result.metrics.items()]
            )
            tr = result.trace
            self.db.execute(
                "INSERT INTO traces VALUES (?, ?, ?, ?, ?, ?)",
                (aid, "npz", ",".join(COLUMNS), len(tr), float(rate_hz), to_blob(tr)),
            )
        return aid

    # -- reading ----------------------------------------------------------------------------
    def attempts(self, trainee: str | None = None, exercise: str | None = None) -> list[dict]:
        """Every attempt (oldest first), optionally of one trainee and/or one exercise."""
        sql = (
            "SELECT a.id, t.name AS trainee, a.exercise, a.exercise_title, a.started_at, a.ended_at,"
            " a.duration_s, a.passed, a.score, a.ended_by, a.autopilot FROM attempts a"
            " JOIN trainees t ON t.id = a.trainee_id"
        )
        where, args = [], []
        if trainee is not None:
            where.append("t.name = ?")
            args.append(trainee.strip())
        if exercise is not None:
            where.append("a.exercise = ?")
            args.append(exercise)
        if where:
            sql += " WHERE " + " AND ".join(where)
        rows = self.db.execute(sql + " ORDER BY a.id", args).fetchall()
        return [self._attempt_dict(r) for r in rows]

    @staticmethod
    def _attempt_dict(r: sqlite3.Row) -> dict:
        d = dict(r)
        d["passed"] = bool(d["passed"])
        d["autopilot"] = bool(d["autopilot"])
        return d

    def attempt(self, attempt_id: int) -> dict:
        """One attempt with its criteria, metrics and the faults injected."""
        rows = [a for a in self._one(attempt_id)]
        d = rows[0]
        d["criteria"] = [
            {k: (bool(v) if k == "passed" else v) for k, v in dict(c).items() if k not in ("attempt_id", "position")}
            for c in self.db.execute("SELECT * FROM criteria WHERE attempt_id = ? ORDER BY position", (attempt_id,))
        ]
        d["metrics"] = {
            r["name"]: r["value"]
            for r in self.db.execute("SELECT name, value FROM metrics WHERE attempt_id = ?", (attempt_id,))
        }
        d["faults"] = json.loads(
            self.db.execute("SELECT faults FROM attempts WHERE id = ?", (attempt_id,)).fetchone()[0]
        )
        t = self.db.execute("SELECT rows, rate_hz FROM traces WHERE attempt_id = ?", (attempt_id,)).fetchone()
        d["trace_rows"], d["trace_rate_hz"] = (t["rows"], t["rate_hz"]) if t is not None else (0, None)
        return d

    def _one(self, attempt_id: int) -> list[dict]:
        r = self.db.execute(
            "SELECT a.id, t.name AS trainee, a.exercise, a.exercise_title, a.started_at, a.ended_at,"
            " a.duration_s, a.passed, a.score, a.ended_by, a.autopilot FROM attempts a"
            " JOIN trainees t ON t.id = a.trainee_id WHERE a.id = ?",
            (attempt_id,),
        ).fetchone()
        if r is None:
            raise InputError(f"records file {self.path}: no attempt with id {attempt_id}")
        return [self._attempt_dict(r)]

    def trace(self, attempt_id: int) -> Trace:
        """The attempt's trace (for replay and the report's plots)."""
        self._one(attempt_id)
        r = self.db.execute("SELECT format, data FROM traces WHERE attempt_id = ?", (attempt_id,)).fetchone()
        if r is None:
            raise InputError(f"records file {self.path}: attempt {attempt_id} has no trace")
        if r["format"] != "npz":
            raise InputError(f"records file {self.path}: attempt {attempt_id}: unknown trace format {r['format']!r}")
        return from_blob(r["data"])

    def trainees(self) -> list[str]:
        return [r[0] for r in self.db.execute("SELECT name FROM trainees ORDER BY name")]


def load_trace(path: str | Path | None, attempt_id: int) -> Trace:
    """The trace of attempt ``attempt_id`` in records file ``path`` (None: the default file)."""
    with Records(path, create=False) as rec:
        return rec.trace(attempt_id)
