"""Where the registry keeps what it learnt: one record per pad and a status history.

The interface is :class:`RecordStore`. Two backends share its SQL (:class:`SqlStore`, plain SQL
that SQLite and PostgreSQL both speak; ``?`` placeholders, ``ON CONFLICT`` upserts):

- :class:`SqliteStore`, the embedded default (one file, WAL journal so that the HTTP readers
  never block the writer, ``synchronous=NORMAL`` since a lost last second of history after a
  power cut is acceptable),
- :class:`registry.pg.PostgresStore` (psycopg 3), for several registry replicas on one server.

Tables (timestamps are Unix seconds as REAL / DOUBLE PRECISION)::

    pads(pad_id PK, info_json, last_status_json, online, first_seen_s, last_seen_s,
         lat_deg, lon_deg, ready, status_rx_s, status_epoch, status_seq)
                                    partial index (lat_deg, lon_deg) WHERE ready AND online
    history(id PK, pad_id, stamp_s, state, ready, online, epoch, seq)
                                    index (pad_id, stamp_s), index (stamp_s),
                                    unique (pad_id, epoch, seq, online)

Idempotent writes, so that replicas sharing one database never disagree or duplicate: a pad's
record is an upsert keyed by its id; a status carries the pad's signed (boot epoch, seq) and
never replaces a newer one of the same epoch; a history sample made from a status carries that
status's (epoch, seq), and a second copy of it (the other replica saw the same status) is
dropped by the unique key (``ON CONFLICT DO NOTHING``). Samples without a status version
(records kept from before a restart) are always stored.

Writes made inside ``with store.batch():`` share one transaction (the registry's writer thread
batches a burst of status updates that way); outside a batch every call commits by itself.
"""

from __future__ import annotations

import abc
import contextlib
import math
import os
import sqlite3
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol.errors import MessageValidationError
from protocol.messages import PadInfo, PadState, PadStatus, RegistryPadRecord, StatusSample, parse
from registry.errors import StorageError
from registry.geo import EARTH_MEAN_RADIUS_M

STORE_SCHEMA_VERSION = 2
DEFAULT_HISTORY_LIMIT = 500
PRUNE_BATCH_ROWS = 5000
"""History rows deleted per transaction when pruning (short transactions, no long lock)."""

StatusVersion = tuple[str, int]
"""A pad's signed (boot epoch, seq) of one status (protocol.trust.Verified.epoch / .seq)."""


@dataclass(frozen=True)
class StoreSize:
    pads: int
    history_rows: int
    bytes: int
    """On disk: SQLite file + WAL; PostgreSQL pg_total_relation_size of the tables (with indexes)."""


class RecordStore(abc.ABC):
    """Persistence of pad records and status history. Implementations are thread-safe."""

    @abc.abstractmethod
    def upsert_info(self, info: PadInfo, seen_s: float) -> None:
        """Insert the pad (first_seen = last_seen = seen_s) or replace its info and bump last_seen."""

    @abc.abstractmethod
    def update_status(self, pad_id: str, status: PadStatus, seen_s: float, version: StatusVersion | None = None) -> None:
        """Store the pad's latest status received at ``seen_s`` and bump last_seen (no-op for an
        unknown pad, or when the stored status has the same epoch and the same or a higher seq)."""

    @abc.abstractmethod
    def set_online(self, pad_id: str, online: bool, seen_s: float) -> None:
        """Mark the pad online or offline (no-op for an unknown pad)."""

    @abc.abstractmethod
    def mark_all_offline(self) -> int:
        """At start-up nothing is known to be alive; returns how many records were online."""

    @abc.abstractmethod
    def append_history(self, pad_id: str, sample: StatusSample, version: StatusVersion | None = None) -> bool:
        """Append one status sample made from the status ``version``; False if that sample
        (pad, version, online flag) was already stored."""

    @abc.abstractmethod
    def prune_history(self, before_s: float, batch_rows: int = PRUNE_BATCH_ROWS) -> int:
        """Delete history samples stamped before ``before_s``, ``batch_rows`` per transaction;
        returns how many."""

    @abc.abstractmethod
    def get(self, pad_id: str) -> RegistryPadRecord | None:
        """The stored record, or None."""

    @abc.abstractmethod
    def records(self) -> list[RegistryPadRecord]:
        """Every stored record, by pad id."""

    @abc.abstractmethod
    def history(self, pad_id: str, since_s: float | None = None, limit: int = DEFAULT_HISTORY_LIMIT) -> list[StatusSample]:
        """The latest ``limit`` samples at or after ``since_s``, oldest first."""

    @abc.abstractmethod
    def ready_near(self, lat_deg: float, lon_deg: float, radius_m: float, limit: int,
                   status_after_s: float) -> list[RegistryPadRecord]:
        """Online pads whose last status is READY and was received at or after
        ``status_after_s``, within ``radius_m`` (great circle), nearest first, ``distance_m`` set."""

    @abc.abstractmethod
    def size(self) -> StoreSize:
        """Rows and bytes on disk."""

    @abc.abstractmethod
    def batch(self) -> contextlib.AbstractContextManager[None]:
        """Group the writes made inside the ``with`` into one transaction."""

    @abc.abstractmethod
    def close(self) -> None:
        """Flush and release the backend."""

    def __enter__(self) -> RecordStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bounding_box(lat_deg: float, lon_deg: float, radius_m: float) -> tuple[float, float, float, float] | None:
    """(lat_min, lat_max, lon_min, lon_max) in degrees holding every point within ``radius_m``
    on the sphere, or None when the circle reaches a pole or crosses the antimeridian (then
    only the great-circle test applies). Half-width in longitude: asin(sin(r/R) / cos φ)."""
    ang = radius_m / EARTH_MEAN_RADIUS_M
    dlat = math.degrees(ang)
    if ang >= math.pi / 2 or abs(lat_deg) + dlat >= 90.0:
        return None
    dlon = math.degrees(math.asin(min(1.0, math.sin(ang) / math.cos(math.radians(lat_deg)))))
    if lon_deg - dlon < -180.0 or lon_deg + dlon > 180.0:
        return None
    return lat_deg - dlat, lat_deg + dlat, lon_deg - dlon, lon_deg + dlon


class SqlStore(RecordStore):
    """The SQL both backends run. A subclass gives the connection: :meth:`_run` executes one
    statement under its lock, :meth:`batch` wraps a transaction; ``_LEAST`` / ``_GREATEST`` are
    the two-argument scalar min / max (SQLite MIN/MAX, PostgreSQL LEAST/GREATEST)."""

    _LEAST = "MIN"
    _GREATEST = "MAX"
    where: str
    """How error messages name the store (a path, or a DSN without its password)."""

    @abc.abstractmethod
    def _run(self, sql: str, args: tuple[object, ...] = (), fetch: bool = False) -> tuple[int, list[tuple[object, ...]]]:
        """Execute one statement; (rowcount, rows if ``fetch``). Raises StorageError."""

    def _write(self, sql: str, args: tuple[object, ...]) -> int:
        return self._run(sql, args)[0]

    def _query(self, sql: str, args: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
        return self._run(sql, args, fetch=True)[1]

    # -- writes -----------------------------------------------------------------------------

    def upsert_info(self, info: PadInfo, seen_s: float) -> None:
        self._write(
            "INSERT INTO pads (pad_id, info_json, online, first_seen_s, last_seen_s, lat_deg, lon_deg) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) "
            "ON CONFLICT (pad_id) DO UPDATE SET info_json = excluded.info_json, lat_deg = excluded.lat_deg, "
            f"lon_deg = excluded.lon_deg, last_seen_s = {self._GREATEST}(pads.last_seen_s, excluded.last_seen_s)",
            (info.pad_id, info.to_json(), True, seen_s, seen_s, info.site.lat_deg, info.site.lon_deg),
        )

    def update_status(self, pad_id: str, status: PadStatus, seen_s: float, version: StatusVersion | None = None) -> None:
        epoch, seq = version if version is not None else (None, None)
        sql = (f"UPDATE pads SET last_status_json = ?, ready = ?, status_rx_s = ?, status_epoch = ?, status_seq = ?, "
               f"last_seen_s = {self._GREATEST}(last_seen_s, ?) WHERE pad_id = ?")
        args: tuple[object, ...] = (status.to_json(), status.ready, seen_s, epoch, seq, seen_s, pad_id)
        # the row keeps a newer status of the same boot, and is not rewritten for the same one
        # (the other replica stored it first: half the row churn and lock waits with two)
        if version is not None:
            sql += " AND (status_epoch IS NULL OR status_epoch <> ? OR status_seq < ?)"
            args += (epoch, seq)
        self._write(sql, args)

    def set_online(self, pad_id: str, online: bool, seen_s: float) -> None:
        self._write(f"UPDATE pads SET online = ?, last_seen_s = {self._GREATEST}(last_seen_s, ?) WHERE pad_id = ?",
                    (online, seen_s, pad_id))

    def mark_all_offline(self) -> int:
        return self._write("UPDATE pads SET online = ? WHERE online = ?", (False, True))

    def append_history(self, pad_id: str, sample: StatusSample, version: StatusVersion | None = None) -> bool:
        epoch, seq = version if version is not None else (None, None)
        return self._write(
            "INSERT INTO history (pad_id, stamp_s, state, ready, online, epoch, seq) VALUES (?, ?, ?, ?, ?, ?, ?) "
            "ON CONFLICT DO NOTHING",
            (pad_id, sample.stamp_s, sample.state.value, sample.ready, sample.online, epoch, seq),
        ) > 0

    def prune_history(self, before_s: float, batch_rows: int = PRUNE_BATCH_ROWS) -> int:
        if batch_rows < 1:
            raise StorageError(f"prune_history: batch_rows must be >= 1, got {batch_rows}")
        total = 0
        while True:
            with self.batch():
                n = self._write("DELETE FROM history WHERE id IN "
                                "(SELECT id FROM history WHERE stamp_s < ? ORDER BY id LIMIT ?)", (before_s, batch_rows))
            total += n
            if n < batch_rows:
                return total

    # -- reads ------------------------------------------------------------------------------

    _COLUMNS = "pad_id, info_json, last_status_json, online, first_seen_s, last_seen_s"

    def _record(self, row: tuple[object, ...]) -> RegistryPadRecord:
        pad_id, info_json, status_json, online, first_s, last_s = row[:6]
        try:
            info = parse(PadInfo, str(info_json))
            status = parse(PadStatus, str(status_json)) if status_json is not None else None
        except MessageValidationError as exc:
            raise StorageError(f"{self.where}: stored record of pad {pad_id!r} no longer parses: {exc}") from exc
        return RegistryPadRecord(
            pad_id=str(pad_id), info=info, last_status=status, online=bool(online),
            first_seen_s=float(first_s), last_seen_s=float(last_s),  # type: ignore[arg-type]
            distance_m=None if len(row) < 7 else float(row[6]),  # type: ignore[arg-type]
        )

    def get(self, pad_id: str) -> RegistryPadRecord | None:
        rows = self._query(f"SELECT {self._COLUMNS} FROM pads WHERE pad_id = ?", (pad_id,))
        return self._record(rows[0]) if rows else None

    def records(self) -> list[RegistryPadRecord]:
        return [self._record(r) for r in self._query(f"SELECT {self._COLUMNS} FROM pads ORDER BY pad_id")]

    def history(self, pad_id: str, since_s: float | None = None, limit: int = DEFAULT_HISTORY_LIMIT) -> list[StatusSample]:
        sql = "SELECT stamp_s, state, ready, online FROM history WHERE pad_id = ?"
        args: tuple[object, ...] = (pad_id,)
        if since_s is not None:
            sql += " AND stamp_s >= ?"
            args += (since_s,)
        rows = self._query(sql + " ORDER BY stamp_s DESC, id DESC LIMIT ?", args + (int(limit),))
        return [
            StatusSample(stamp_s=float(s), state=PadState(str(st)), ready=bool(r), online=bool(o))  # type: ignore[arg-type]
            for s, st, r, o in reversed(rows)
        ]

    def ready_near(self, lat_deg: float, lon_deg: float, radius_m: float, limit: int,
                   status_after_s: float) -> list[RegistryPadRecord]:
        # haversine as in registry.geo, in SQL; the partial index serves the bounding box
        d = (f"2 * {EARTH_MEAN_RADIUS_M!r} * asin({self._LEAST}(1.0, sqrt("
             "power(sin(radians(lat_deg - ?) / 2), 2) + "
             "cos(radians(?)) * cos(radians(lat_deg)) * power(sin(radians(lon_deg - ?) / 2), 2))))")
        where = "ready = ? AND online = ? AND status_rx_s >= ?"
        args: tuple[object, ...] = (lat_deg, lat_deg, lon_deg, True, True, status_after_s)
        box = bounding_box(lat_deg, lon_deg, radius_m)
        if box is not None:
            where += " AND lat_deg BETWEEN ? AND ? AND lon_deg BETWEEN ? AND ?"
            args += box
        rows = self._query(
            f"SELECT * FROM (SELECT {self._COLUMNS}, {d} AS distance_m FROM pads WHERE {where}) AS near "
            "WHERE distance_m <= ? ORDER BY distance_m, pad_id LIMIT ?",
            args + (radius_m, int(limit)))
        return [self._record(r) for r in rows]

    def size(self) -> StoreSize:
        (pads,), = self._query("SELECT count(*) FROM pads")
        (hist,), = self._query("SELECT count(*) FROM history")
        return StoreSize(int(pads), int(hist), self._bytes())  # type: ignore[call-overload]

    @abc.abstractmethod
    def _bytes(self) -> int:
        """The store's size on disk."""

    # the subclass's connection, its lock, and the exceptions of its driver
    _conn: Any  # sqlite3.Connection | psycopg.Connection
    _lock: threading.RLock
    _driver_error: type[Exception] = sqlite3.Error

    def close(self) -> None:
        with self._lock:
            try:
                self._conn.close()
            except self._driver_error as exc:
                raise StorageError(f"{self.where}: close failed: {' '.join(str(exc).split())}") from exc


_SQLITE_SCHEMA_V1 = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS pads (
    pad_id TEXT PRIMARY KEY,
    info_json TEXT NOT NULL,
    last_status_json TEXT,
    online INTEGER NOT NULL DEFAULT 0,
    first_seen_s REAL NOT NULL,
    last_seen_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS history (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    pad_id TEXT NOT NULL,
    stamp_s REAL NOT NULL,
    state TEXT NOT NULL,
    ready INTEGER NOT NULL,
    online INTEGER NOT NULL DEFAULT 1
);
CREATE INDEX IF NOT EXISTS history_pad_stamp ON history (pad_id, stamp_s);
"""

_SQLITE_MIGRATIONS: dict[int, str] = {
    # 1 -> 2: position and readiness columns for "ready near a point", the status version for
    # idempotent writes (the same as registry/migrations/0001_init.sql on PostgreSQL)
    2: """
ALTER TABLE pads ADD COLUMN lat_deg REAL NOT NULL DEFAULT 0;
ALTER TABLE pads ADD COLUMN lon_deg REAL NOT NULL DEFAULT 0;
ALTER TABLE pads ADD COLUMN ready INTEGER NOT NULL DEFAULT 0;
ALTER TABLE pads ADD COLUMN status_rx_s REAL;
ALTER TABLE pads ADD COLUMN status_epoch TEXT;
ALTER TABLE pads ADD COLUMN status_seq INTEGER;
UPDATE pads SET lat_deg = json_extract(info_json, '$.site.lat_deg'), lon_deg = json_extract(info_json, '$.site.lon_deg');
CREATE INDEX pads_ready_near ON pads (lat_deg, lon_deg) WHERE ready AND online;
ALTER TABLE history ADD COLUMN epoch TEXT;
ALTER TABLE history ADD COLUMN seq INTEGER;
CREATE UNIQUE INDEX history_status ON history (pad_id, epoch, seq, online);
CREATE INDEX history_stamp ON history (stamp_s);
""",
}


def _run_script(conn: sqlite3.Connection, script: str) -> None:
    """Statement by statement: executescript() would commit the open transaction first."""
    for stmt in filter(str.strip, script.split(";")):
        conn.execute(stmt)


class SqliteStore(SqlStore):
    """SQLite backend (WAL). ``path`` may be ``":memory:"`` for throwaway stores."""

    def __init__(self, path: str | Path):
        self.path = self.where = str(path)
        self._lock = threading.RLock()
        self._in_batch = False
        try:
            if self.path != ":memory:":
                Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            # isolation_level=None: we issue BEGIN/COMMIT ourselves (see batch()).
            self._conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False, timeout=10.0)
            self._conn.execute("PRAGMA journal_mode=WAL")
            self._conn.execute("PRAGMA synchronous=NORMAL")
            self._migrate()
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: cannot open SQLite store: {exc}") from exc

    def _migrate(self) -> None:
        self._conn.execute("BEGIN IMMEDIATE")  # one process migrates; another waits (timeout)
        try:
            _run_script(self._conn, _SQLITE_SCHEMA_V1)
            row = self._conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            version = 1 if row is None else int(row[0])
            if version > STORE_SCHEMA_VERSION:
                raise StorageError(f"{self.path}: store schema version {version}, this registry needs "
                                   f"{STORE_SCHEMA_VERSION} (a newer registry wrote it)")
            for v in range(version + 1, STORE_SCHEMA_VERSION + 1):
                _run_script(self._conn, _SQLITE_MIGRATIONS[v])
            self._conn.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?) "
                               "ON CONFLICT (key) DO UPDATE SET value = excluded.value", (str(STORE_SCHEMA_VERSION),))
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    @property
    def journal_mode(self) -> str:
        with self._lock:
            return str(self._conn.execute("PRAGMA journal_mode").fetchone()[0])

    def _run(self, sql: str, args: tuple[object, ...] = (), fetch: bool = False) -> tuple[int, list[tuple[object, ...]]]:
        try:
            with self._lock:
                cur = self._conn.execute(sql, args)
                return int(cur.rowcount), (list(cur.fetchall()) if fetch else [])
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: {'read' if fetch else 'write'} failed: {exc}") from exc

    @contextlib.contextmanager
    def batch(self) -> Iterator[None]:
        with self._lock:
            if self._in_batch:  # nested: the outer batch commits
                yield
                return
            try:
                self._conn.execute("BEGIN")
                self._in_batch = True
                try:
                    yield
                except BaseException:
                    self._conn.execute("ROLLBACK")
                    raise
                else:
                    self._conn.execute("COMMIT")
                finally:
                    self._in_batch = False
            except sqlite3.Error as exc:
                raise StorageError(f"{self.path}: transaction failed: {exc}") from exc

    def _bytes(self) -> int:
        files = [self.path, self.path + "-wal"] if self.path != ":memory:" else []
        return sum(os.path.getsize(f) for f in files if os.path.exists(f))
