"""Where the registry keeps what it learnt: one record per pad and a status history.

The interface is :class:`RecordStore`; :class:`SqliteStore` is the default backend (one file,
WAL journal so that the HTTP readers never block the writer, ``synchronous=NORMAL`` since a
lost last second of history after a power cut is acceptable). A PostgreSQL backend can follow
behind the same interface: the SQL below is plain (no SQLite-only upserts beyond
``ON CONFLICT``, which PostgreSQL shares), timestamps are Unix seconds as REAL/DOUBLE.

Tables::

    pads(pad_id PK, info_json, last_status_json, online, first_seen_s, last_seen_s)
    history(id PK, pad_id, stamp_s, state, ready, online)     index (pad_id, stamp_s)
    meta(key PK, value)                                        schema version

Writes made inside ``with store.batch():`` share one transaction (the registry's writer thread
batches a burst of status updates that way); outside a batch every call commits by itself.
"""

from __future__ import annotations

import abc
import contextlib
import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path

from protocol.errors import MessageValidationError
from protocol.messages import PadInfo, PadState, PadStatus, RegistryPadRecord, StatusSample, parse
from registry.errors import StorageError

STORE_SCHEMA_VERSION = 1
DEFAULT_HISTORY_LIMIT = 500


class RecordStore(abc.ABC):
    """Persistence of pad records and status history. Implementations are thread-safe."""

    @abc.abstractmethod
    def upsert_info(self, info: PadInfo, seen_s: float) -> None:
        """Insert the pad (first_seen = last_seen = seen_s) or replace its info and bump last_seen."""

    @abc.abstractmethod
    def update_status(self, pad_id: str, status: PadStatus, seen_s: float) -> None:
        """Store the pad's latest status and bump last_seen (no-op for an unknown pad)."""

    @abc.abstractmethod
    def set_online(self, pad_id: str, online: bool, seen_s: float) -> None:
        """Mark the pad online or offline (no-op for an unknown pad)."""

    @abc.abstractmethod
    def mark_all_offline(self) -> int:
        """At start-up nothing is known to be alive; returns how many records were online."""

    @abc.abstractmethod
    def append_history(self, pad_id: str, sample: StatusSample) -> None:
        """Append one status sample to the pad's history."""

    @abc.abstractmethod
    def prune_history(self, before_s: float) -> int:
        """Delete history samples stamped before ``before_s``; returns how many."""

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
    def batch(self) -> contextlib.AbstractContextManager[None]:
        """Group the writes made inside the ``with`` into one transaction."""

    @abc.abstractmethod
    def close(self) -> None:
        """Flush and release the backend."""

    def __enter__(self) -> RecordStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SCHEMA = """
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


class SqliteStore(RecordStore):
    """SQLite backend (WAL). ``path`` may be ``":memory:"`` for throwaway stores."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        try:
            if self.path != ":memory:":
                Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            # isolation_level=None: we issue BEGIN/COMMIT ourselves (see batch()).
            self._conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False, timeout=10.0)
            self._conn.execute("PRAGMA journal_mode=WAL")
            self._conn.execute("PRAGMA synchronous=NORMAL")
            self._conn.executescript(_SCHEMA)
            row = self._conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            if row is None:
                self._conn.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?)", (str(STORE_SCHEMA_VERSION),))
            elif int(row[0]) != STORE_SCHEMA_VERSION:
                raise StorageError(f"{self.path}: store schema version {row[0]}, this registry needs {STORE_SCHEMA_VERSION}")
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: cannot open SQLite store: {exc}") from exc
        self._lock = threading.RLock()
        self._in_batch = False

    @property
    def journal_mode(self) -> str:
        with self._lock:
            return str(self._conn.execute("PRAGMA journal_mode").fetchone()[0])

    # -- writes -----------------------------------------------------------------------------

    def _write(self, sql: str, args: tuple[object, ...]) -> None:
        try:
            with self._lock:
                self._conn.execute(sql, args)
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: write failed: {exc}") from exc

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

    def upsert_info(self, info: PadInfo, seen_s: float) -> None:
        self._write(
            "INSERT INTO pads (pad_id, info_json, online, first_seen_s, last_seen_s) VALUES (?, ?, 1, ?, ?) "
            "ON CONFLICT (pad_id) DO UPDATE SET info_json = excluded.info_json, "
            "last_seen_s = MAX(pads.last_seen_s, excluded.last_seen_s)",
            (info.pad_id, info.to_json(), seen_s, seen_s),
        )

    def update_status(self, pad_id: str, status: PadStatus, seen_s: float) -> None:
        self._write(
            "UPDATE pads SET last_status_json = ?, last_seen_s = MAX(last_seen_s, ?) WHERE pad_id = ?",
            (status.to_json(), seen_s, pad_id),
        )

    def set_online(self, pad_id: str, online: bool, seen_s: float) -> None:
        self._write(
            "UPDATE pads SET online = ?, last_seen_s = MAX(last_seen_s, ?) WHERE pad_id = ?",
            (1 if online else 0, seen_s, pad_id),
        )

    def mark_all_offline(self) -> int:
        try:
            with self._lock:
                cur = self._conn.execute("UPDATE pads SET online = 0 WHERE online = 1")
                return int(cur.rowcount)
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: write failed: {exc}") from exc

    def append_history(self, pad_id: str, sample: StatusSample) -> None:
        self._write(
            "INSERT INTO history (pad_id, stamp_s, state, ready, online) VALUES (?, ?, ?, ?, ?)",
            (pad_id, sample.stamp_s, sample.state.value, 1 if sample.ready else 0, 1 if sample.online else 0),
        )

    def prune_history(self, before_s: float) -> int:
        try:
            with self._lock:
                return int(self._conn.execute("DELETE FROM history WHERE stamp_s < ?", (before_s,)).rowcount)
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: prune failed: {exc}") from exc

    # -- reads ------------------------------------------------------------------------------

    def _record(self, row: tuple[object, ...]) -> RegistryPadRecord:
        pad_id, info_json, status_json, online, first_s, last_s = row
        try:
            info = parse(PadInfo, str(info_json))
            status = parse(PadStatus, str(status_json)) if status_json is not None else None
        except MessageValidationError as exc:
            raise StorageError(f"{self.path}: stored record of pad {pad_id!r} no longer parses: {exc}") from exc
        return RegistryPadRecord(
            pad_id=str(pad_id), info=info, last_status=status, online=bool(online),
            first_seen_s=float(first_s), last_seen_s=float(last_s),  # type: ignore[arg-type]
        )

    def _query(self, sql: str, args: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
        try:
            with self._lock:
                return list(self._conn.execute(sql, args).fetchall())
        except sqlite3.Error as exc:
            raise StorageError(f"{self.path}: read failed: {exc}") from exc

    _COLUMNS = "pad_id, info_json, last_status_json, online, first_seen_s, last_seen_s"

    def get(self, pad_id: str) -> RegistryPadRecord | None:
        rows = self._query(f"SELECT {self._COLUMNS} FROM pads WHERE pad_id = ?", (pad_id,))
        return self._record(rows[0]) if rows else None

    def records(self) -> list[RegistryPadRecord]:
        return [self._record(r) for r in self._query(f"SELECT {self._COLUMNS} FROM pads ORDER BY pad_id")]

    def history(self, pad_id: str, since_s: float | None = None, limit: int = DEFAULT_HISTORY_LIMIT) -> list[StatusSample]:
        rows = self._query(
            "SELECT stamp_s, state, ready, online FROM history WHERE pad_id = ? AND stamp_s >= ? "
            "ORDER BY stamp_s DESC, id DESC LIMIT ?",
            (pad_id, float("-inf") if since_s is None else since_s, int(limit)),
        )
        return [
            StatusSample(stamp_s=float(s), state=PadState(str(st)), ready=bool(r), online=bool(o))  # type: ignore[arg-type]
            for s, st, r, o in reversed(rows)
        ]

    def close(self) -> None:
        with self._lock:
            try:
                self._conn.close()
            except sqlite3.Error as exc:
                raise StorageError(f"{self.path}: close failed: {exc}") from exc


def open_store(db: str | Path | None = None, dsn: str | None = None) -> RecordStore:
    """The store named by ``--db PATH`` (SQLite) or ``--dsn URL``.

    ``sqlite:///abs/path.db`` and ``sqlite:relative.db`` are SQLite DSNs. ``postgresql://``
    is reserved for the PostgreSQL backend, which is not part of this build yet.
    """
    if db is not None and dsn is not None:
        raise StorageError("give --db or --dsn, not both")
    if dsn is None:
        return SqliteStore(db if db is not None else "registry.db")
    if dsn.startswith("sqlite:"):
        path = dsn[len("sqlite:"):]
        if path.startswith("///"):
            path = path[2:]
        elif path.startswith("//"):
            raise StorageError(f"--dsn {dsn!r}: use sqlite:///ABSOLUTE/PATH or sqlite:RELATIVE/PATH")
        if not path:
            raise StorageError(f"--dsn {dsn!r}: no database path")
        return SqliteStore(path)
    if dsn.startswith(("postgresql:", "postgres:")):
        raise StorageError(
            f"--dsn {dsn.split('@')[-1]!r}: the PostgreSQL backend is not implemented in this build "
            "(the RecordStore interface in registry/store.py is what it will implement); use --db PATH"
        )
    raise StorageError(f"--dsn {dsn!r}: unknown scheme (sqlite:///PATH)")
