"""A throw-away PostgreSQL server for tests and benchmarks, from Debian's ``postgresql`` package.

    with start_postgres() as pg:
        dsn = pg.create_database("t1")        # postgresql://postgres@127.0.0.1:PORT/t1
        ...

``initdb`` and ``pg_ctl start`` run in a fresh temporary directory (data directory, log, the unix
socket) on a free loopback port, trust authentication for the superuser ``postgres`` on
loopback only. PostgreSQL refuses to run as root: when this process is root the server runs as
the ``postgres`` system user (``runuser -u postgres --``) and the directory is chowned to it.
``stop()`` is ``pg_ctl stop -m fast`` and removes the directory. By default durability is off
(``fsync=off``): a test cluster need not survive a power cut, and tests run faster.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

PG_BIN_GLOB = "/usr/lib/postgresql/*/bin"
SERVICE_USER = "postgres"
START_TIMEOUT_S = 30


class PostgresUnavailable(RuntimeError):
    """The server binaries or the user to run them as are missing, or the server did not start."""


def find_pg_bin() -> Path:
    """The newest ``/usr/lib/postgresql/N/bin`` holding initdb and pg_ctl."""
    dirs = [Path(d) for d in glob.glob(PG_BIN_GLOB) if (Path(d) / "initdb").exists() and (Path(d) / "pg_ctl").exists()]
    if not dirs:
        raise PostgresUnavailable(
            f"no PostgreSQL server binaries ({PG_BIN_GLOB}/initdb, pg_ctl): install the Debian package "
            "'postgresql' (make test does so when run as root)")
    return max(dirs, key=lambda d: int(d.parent.name) if d.parent.name.isdigit() else 0)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PostgresServer:
    """One running cluster; ``dsn(db)`` names a database on it."""

    def __init__(self, *, durable: bool = False):
        self.bin = find_pg_bin()
        self._as: list[str] = []
        self.root = Path(tempfile.mkdtemp(prefix="tland-pg-"))
        if os.geteuid() == 0:
            try:
                pw = pwd.getpwnam(SERVICE_USER)
            except KeyError:
                shutil.rmtree(self.root, ignore_errors=True)
                raise PostgresUnavailable(f"running as root and there is no {SERVICE_USER!r} user to run "
                                          "PostgreSQL as (the Debian package creates it)") from None
            os.chown(self.root, pw.pw_uid, pw.pw_gid)
            self._as = ["runuser", "-u", SERVICE_USER, "--"]
        self.data = self.root / "data"
        self.log = self.root / "server.log"
        self.port = _free_port()
        self.host = "127.0.0.1"
        self._running = False
        try:
            self._run("initdb", "-D", str(self.data), "-U", "postgres", "--auth=trust", "-E", "UTF8",
                      "--locale=C.UTF-8", "--no-instructions")
            opts = f"-p {self.port} -k {self.root} -c listen_addresses={self.host} -c max_connections=200"
            if not durable:
                opts += " -c fsync=off -c synchronous_commit=off -c full_page_writes=off"
            self._run("pg_ctl", "-D", str(self.data), "-l", str(self.log), "-o", opts, "-w",
                      "-t", str(START_TIMEOUT_S), "start")
            self._running = True
        except BaseException:
            self.stop()
            raise

    def _run(self, tool: str, *args: str) -> None:
        argv = [*self._as, str(self.bin / tool), *args]
        p = subprocess.run(argv, capture_output=True, text=True, cwd=self.root, check=False)
        if p.returncode != 0:
            log = self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""
            raise PostgresUnavailable(f"{tool} failed ({p.returncode}): {(p.stderr or p.stdout).strip()}\n{log}")

    def dsn(self, dbname: str = "postgres") -> str:
        return f"postgresql://postgres@{self.host}:{self.port}/{dbname}"

    def create_database(self, name: str) -> str:
        """A new empty database ``name``; returns its DSN."""
        import psycopg

        with psycopg.connect(self.dsn(), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}" STRATEGY FILE_COPY')
        return self.dsn(name)

    def stop(self) -> None:
        if self._running:
            self._running = False
            try:
                self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
            except PostgresUnavailable:
                pass
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> PostgresServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_postgres(*, durable: bool = False) -> PostgresServer:
    """A running throw-away cluster (raises PostgresUnavailable with the reason if it cannot)."""
    return PostgresServer(durable=durable)
