"""The PostgreSQL record store (psycopg 3): several registry replicas on one database.

    store = PostgresStore("postgresql://registry@db.example/fleet")    # libpq URL or key=value

The SQL is :class:`registry.store.SqlStore`'s, shared with SQLite; what this module adds is the
connection and the schema. Migrations are the files ``registry/migrations/NNNN_name.sql``,
applied in order on open, each once: all of them in one transaction that first takes a
transaction-level advisory lock (:data:`MIGRATION_LOCK`), so two replicas starting together
apply them once and the second sees the result; table ``schema_version`` records which were
applied. A database migrated by a newer registry (a version this build does not know) is
refused rather than written with an old idea of the schema.

One connection per store, autocommit, serialised by a lock; ``batch()`` is one transaction
(nested batches are savepoints). A connection the server dropped is reopened on the next call
outside a batch. Errors say which server and database and what failed, in one line, never
with the password.
"""

from __future__ import annotations

import contextlib
import re
import threading
import time
from collections.abc import Iterator
from importlib import resources

import psycopg
from psycopg import conninfo

from registry.errors import StorageConflict, StorageError
from registry.store import SqlStore

MIGRATION_LOCK = 0x746C616E64  # "tland": the advisory lock key the migrating replica holds
CONNECT_TIMEOUT_S = 10
_MIGRATION_NAME = re.compile(r"^(\d{4})_[a-z0-9_]+\.sql$")


def describe_dsn(dsn: str) -> str:
    """``postgresql://USER@HOST:PORT/DB`` with libpq's defaults filled in and no password."""
    try:
        d = conninfo.conninfo_to_dict(dsn)
    except psycopg.ProgrammingError as exc:
        raise StorageError(f"--dsn: not a PostgreSQL connection string: {_one_line(exc)}") from exc
    host = d.get("host") or d.get("hostaddr") or "localhost"
    return f"postgresql://{d.get('user') or '(default user)'}@{host}:{d.get('port') or 5432}/{d.get('dbname') or '(default db)'}"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def migrations() -> list[tuple[int, str, str]]:
    """(version, file name, SQL) of every migration kept in the package, in order."""
    found = []
    for f in resources.files("registry").joinpath("migrations").iterdir():
        m = _MIGRATION_NAME.match(f.name)
        if m:
            found.append((int(m.group(1)), f.name, f.read_text(encoding="utf-8")))
    found.sort()
    versions = [v for v, _, _ in found]
    if versions != list(range(1, len(found) + 1)):
        raise StorageError(f"registry/migrations: versions must run 1, 2, 3, ... without gaps, found {versions}")
    return found


class PostgresStore(SqlStore):
    """PostgreSQL backend; ``dsn`` in libpq's URL or key=value syntax."""

    _LEAST = "LEAST"
    _GREATEST = "GREATEST"

    def __init__(self, dsn: str):
        self.dsn = dsn
        self.where = describe_dsn(dsn)
        self._lock = threading.RLock()
        self._depth = 0
        self._conn = self._connect()
        try:
            self.schema_version = self._migrate()
        except BaseException:
            self._conn.close()
            raise

    def _connect(self) -> psycopg.Connection:
        try:
            return psycopg.connect(self.dsn, autocommit=True, connect_timeout=CONNECT_TIMEOUT_S,
                                   application_name="tland-registry")
        except psycopg.Error as exc:
            raise StorageError(f"{self.where}: cannot connect: {_one_line(exc)}") from exc

    def _migrate(self) -> int:
        todo = migrations()
        try:
            with self._conn.transaction():
                self._conn.execute("SELECT pg_advisory_xact_lock(%s)", (MIGRATION_LOCK,))
                self._conn.execute("CREATE TABLE IF NOT EXISTS schema_version (version integer PRIMARY KEY, "
                                   "name text NOT NULL, applied_s double precision NOT NULL)")
                row = self._conn.execute("SELECT coalesce(max(version), 0) FROM schema_version").fetchone()
                current = int(row[0]) if row else 0
                if current > len(todo):
                    raise StorageError(f"{self.where}: database schema version {current}, this registry knows "
                                       f"up to {len(todo)} (a newer registry migrated it)")
                for version, name, sql in todo[current:]:
                    self._conn.execute(sql.encode())  # no parameters: several statements in one go
                    self._conn.execute("INSERT INTO schema_version (version, name, applied_s) VALUES (%s, %s, %s)",
                                       (version, name, time.time()))
                return len(todo)
        except psycopg.Error as exc:
            raise StorageError(f"{self.where}: schema migration failed: {_one_line(exc)}") from exc

    def _reconnect_if_lost(self) -> None:
        """A closed or broken connection is replaced (outside a batch: inside one the transaction is lost
        with it, and the batch fails). Called with the lock held."""
        if self._depth == 0 and (self._conn.closed or self._conn.broken):
            self._conn = self._connect()

    def _run(self, sql: str, args: tuple[object, ...] = (), fetch: bool = False) -> tuple[int, list[tuple[object, ...]]]:
        with self._lock:
            self._reconnect_if_lost()
            try:
                cur = self._conn.execute(sql.replace("?", "%s"), args)
                return int(cur.rowcount), (list(cur.fetchall()) if fetch else [])
            except (psycopg.errors.DeadlockDetected, psycopg.errors.SerializationFailure) as exc:
                raise StorageConflict(f"{self.where}: {_one_line(exc)}") from exc
            except psycopg.Error as exc:
                raise StorageError(f"{self.where}: {'read' if fetch else 'write'} failed: {_one_line(exc)}") from exc

    @contextlib.contextmanager
    def batch(self) -> Iterator[None]:
        with self._lock:
            self._reconnect_if_lost()
            try:
                with self._conn.transaction():
                    self._depth += 1
                    try:
                        yield
                    finally:
                        self._depth -= 1
            except psycopg.Error as exc:
                raise StorageError(f"{self.where}: transaction failed: {_one_line(exc)}") from exc

    _driver_error = psycopg.Error

    def _bytes(self) -> int:
        (nbytes,), = self._query("SELECT pg_total_relation_size('pads') + pg_total_relation_size('history') "
                                 "+ pg_total_relation_size('schema_version')")
        return int(nbytes)  # type: ignore[call-overload]


__all__ = ["MIGRATION_LOCK", "PostgresStore", "describe_dsn", "migrations"]
