"""The registry's store, chosen by ``--db PATH`` or ``--dsn URL``: SQLite
(:class:`registry.store.SqliteStore`, embedded, the default) or PostgreSQL
(:class:`registry.pg.PostgresStore`, one database shared by several registry replicas)."""

from __future__ import annotations

from pathlib import Path

from registry.errors import StorageError
from registry.pg import PostgresStore
from registry.store import RecordStore, SqliteStore


def open_store(db: str | Path | None = None, dsn: str | None = None) -> RecordStore:
    """The store named by ``--db PATH`` (SQLite) or ``--dsn URL``.

    ``sqlite:///abs/path.db`` and ``sqlite:relative.db`` are SQLite DSNs; ``postgresql://`` (or
    ``postgres://``) URLs, in libpq's syntax, open :class:`registry.pg.PostgresStore`.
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
        return PostgresStore(dsn)
    raise StorageError(f"--dsn {dsn.split('@')[-1]!r}: unknown scheme (sqlite:///PATH or postgresql://USER@HOST/DB)")
