"""Persistent event log and downsampled telemetry (SQLite from the standard library, WAL).

One file, ``<data_dir>/pad.db``:

    events(id INTEGER PRIMARY KEY, stamp_s REAL, kind TEXT, severity TEXT, message TEXT, data TEXT json)
    telemetry(id INTEGER PRIMARY KEY, stamp_s REAL, data TEXT json)

Events: state changes, faults, sessions, control actions, config changes, link problems.
Telemetry: one row per ``telemetry_period_s`` (the service downsamples before it writes).
Rows older than ``retention_s`` are deleted, and each table keeps at most ``max_rows``
(checked every few hundred writes). The store is
shared by the poll loop, the Zenoh threads and the HTTP handlers: one connection, one lock.
"""

from __future__ import annotations

import enum
import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

from pad_service.errors import StoreError

DEFAULT_RETENTION_S = 7 * 24 * 3600.0
PRUNE_EVERY_WRITES = 200
MAX_ROWS = 5000  # per read
MAX_STORED_ROWS = 200_000  # per table: a flood of bad requests cannot fill the disk


class Severity(str, enum.Enum):
    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stamp_s REAL NOT NULL,
    kind TEXT NOT NULL,
    severity TEXT NOT NULL,
    message TEXT NOT NULL,
    data TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX IF NOT EXISTS events_stamp ON events(stamp_s);
CREATE TABLE IF NOT EXISTS telemetry (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stamp_s REAL NOT NULL,
    data TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS telemetry_stamp ON telemetry(stamp_s);
"""


class Store:
    def __init__(self, data_dir: Path | str, *, retention_s: float = DEFAULT_RETENTION_S, max_rows: int = MAX_STORED_ROWS):
        self.path = Path(data_dir) / "pad.db"
        self.retention_s = retention_s
        self.max_rows = max_rows
        self._lock = threading.Lock()
        self._writes = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None, timeout=5.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"cannot open the store {self.path}: {exc}") from exc

    def close(self) -> None:
        with self._lock:
            try:
                self._db.close()
            except sqlite3.Error:
                pass

    # ---- writes -------------------------------------------------------------------------------
    def add_event(self, *, stamp_s: float, kind: str, message: str, severity: Severity = Severity.INFO,
                  data: dict[str, Any] | None = None) -> dict[str, Any]:
        payload = json.dumps(data or {}, default=str)
        with self._lock:
            try:
                cur = self._db.execute("INSERT INTO events(stamp_s, kind, severity, message, data) VALUES (?,?,?,?,?)",
                                       (stamp_s, kind, Severity(severity).value, message, payload))
            except sqlite3.Error as exc:
                raise StoreError(f"cannot write an event: {exc}") from exc
            row_id = cur.lastrowid
            self._after_write_locked(stamp_s)
        return {"id": row_id, "stamp_s": stamp_s, "kind": kind, "severity": Severity(severity).value,
                "message": message, "data": data or {}}

    def add_telemetry(self, *, stamp_s: float, row: dict[str, Any]) -> None:
        with self._lock:
            try:
                self._db.execute("INSERT INTO telemetry(stamp_s, data) VALUES (?,?)", (stamp_s, json.dumps(row)))
            except sqlite3.Error as exc:
                raise StoreError(f"cannot write telemetry: {exc}") from exc
            self._after_write_locked(stamp_s)

    def _after_write_locked(self, now_s: float) -> None:
        self._writes += 1
        if self._writes % PRUNE_EVERY_WRITES == 0:
            self._prune_locked(now_s)

    def prune(self, now_s: float) -> int:
        with self._lock:
            return self._prune_locked(now_s)

    def _prune_locked(self, now_s: float) -> int:
        horizon = now_s - self.retention_s
        try:
            n = 0
            for table in ("events", "telemetry"):
                n += self._db.execute(f"DELETE FROM {table} WHERE stamp_s < ?", (horizon,)).rowcount
                n += self._db.execute(f"DELETE FROM {table} WHERE id <= (SELECT MAX(id) FROM {table}) - ?",
                                      (self.max_rows,)).rowcount
        except sqlite3.Error as exc:
            raise StoreError(f"cannot prune: {exc}") from exc
        return n

    # ---- reads --------------------------------------------------------------------------------
    def events(self, *, since_s: float | None = None, kind: str | None = None, limit: int = 200,
               after_id: int | None = None) -> list[dict[str, Any]]:
        limit = max(1, min(int(limit), MAX_ROWS))
        sql = "SELECT id, stamp_s, kind, severity, message, data FROM events WHERE 1=1"
        args: list[Any] = []
        if since_s is not None:
            sql += " AND stamp_s >= ?"
            args.append(since_s)
        if after_id is not None:
            sql += " AND id > ?"
            args.append(after_id)
        if kind:
            sql += " AND kind = ?"
            args.append(kind)
        sql += " ORDER BY id DESC LIMIT ?"
        args.append(limit)
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        return [{"id": r[0], "stamp_s": r[1], "kind": r[2], "severity": r[3], "message": r[4], "data": json.loads(r[5])}
                for r in reversed(rows)]

    def telemetry(self, *, since_s: float | None = None, limit: int = 1000) -> list[dict[str, Any]]:
        """Rows since ``since_s``, oldest first, thinned evenly to at most ``limit``."""
        limit = max(1, min(int(limit), MAX_ROWS))
        with self._lock:
            rows = self._db.execute("SELECT stamp_s, data FROM telemetry WHERE stamp_s >= ? ORDER BY stamp_s",
                                    (since_s if since_s is not None else 0.0,)).fetchall()
        if len(rows) > limit:
            step = len(rows) / limit
            rows = [rows[int(i * step)] for i in range(limit)]
        return [{"stamp_s": r[0], **json.loads(r[1])} for r in rows]

    def count(self, table: str) -> int:
        if table not in ("events", "telemetry"):
            raise ValueError(table)
        with self._lock:
            return int(self._db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])
