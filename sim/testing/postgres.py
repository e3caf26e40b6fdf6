"""A throw-away PostgreSQL server for tests and benchmarks, from Debian's ``postgresql`` package.

    with start_postgres() as pg:
        dsn = pg.create_database("t1")        # postgresql://postgres@127.0.0.1:PORT/t1
        ...

``initdb`` runs in a fresh temporary directory (data directory, log, the unix socket), then the
server on a free loopback port, trust authentication for the superuser ``postgres`` on loopback
only. The server is this process's own child (``postgres -D ...`` under ``subprocess.Popen``),
not daemonized by ``pg_ctl start``: the test session kills the daemons it finds re-parented to
it (tests/conftest.py), and a server belongs to its fixture. PostgreSQL refuses to run as root:
when this process is root the server runs as the ``postgres`` system user (``runuser -u postgres
--``) and the directory is chowned to it. ``stop()`` is ``pg_ctl stop -m fast`` and removes the
directory. By default durability is off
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
import time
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
        self._proc: subprocess.Popen[bytes] | None = None
        try:
            self._run("initdb", "-D", str(self.data), "-U", "postgres", "--auth=trust", "-E", "UTF8",
                      "--locale=C.UTF-8", "--no-instructions")
            opts = ["-p", str(self.port), "-k", str(self.root), "-c", f"listen_addresses={self.host}",
                    "-c", "max_connections=200"]
            if not durable:
                opts += ["-c", "fsync=off", "-c", "synchronous_commit=off", "-c", "full_page_writes=off"]
            with open(self.log, "ab") as log:
                # its own session: a signal to the test's process group must not reach the server
                self._proc = subprocess.Popen([*self._as, str(self.bin / "postgres"), "-D", str(self.data), *opts],
                                              stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                              cwd=self.root, start_new_session=True)
            self._wait_ready()
        except BaseException:
            self.stop()
            raise

    def _wait_ready(self) -> None:
        import psycopg

        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            assert self._proc is not None
            if self._proc.poll() is not None:
                raise PostgresUnavailable(f"postgres exited with {self._proc.returncode}:\n{self._log_tail()}")
            try:
                psycopg.connect(self.dsn(), connect_timeout=2).close()
                return
            except psycopg.OperationalError:
                if time.monotonic() > deadline:
                    raise PostgresUnavailable(f"postgres not accepting connections after {START_TIMEOUT_S} s:\n"
                                              f"{self._log_tail()}") from None
                time.sleep(0.05)

    def _log_tail(self) -> str:
        return self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""

    def _run(self, tool: str, *args: str) -> None:
        argv = [*self._as, str(self.bin / tool), *args]
        # its own session: a signal to the test's process group must not reach the server
        p = subprocess.run(argv, capture_output=True, text=True, cwd=self.root, check=False)
        if p.returncode != 0:
            raise PostgresUnavailable(f"{tool} failed ({p.returncode}): {(p.stderr or p.stdout).strip()}\n{self._log_tail()}")

    def dsn(self, dbname: str = "postgres") -> str:
        return f"postgresql://postgres@{self.host}:{self.port}/{dbname}"

    def create_database(self, name: str) -> str:
        """A new empty database ``name``; returns its DSN."""
        import psycopg

        with psycopg.connect(self.dsn(), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}" STRATEGY FILE_COPY')
        return self.dsn(name)

    def stop(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                try:
                    self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
                except PostgresUnavailable:
                    pass
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> PostgresServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_postgres(*, durable: bool = False) -> PostgresServer:
    """A running throw-away cluster (raises PostgresUnavailable with the reason if it cannot)."""
    return PostgresServer(durable=durable)
