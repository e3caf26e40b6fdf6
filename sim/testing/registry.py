"""Real registry and router processes for test fixtures and benchmarks (loopback only).

    with start_registry(tmp_path, connect=["tcp/127.0.0.1:7447"]) as reg:
        httpx.get(f"{reg.http_url}/api/pads")
        reg.zenoh_endpoint   # the registry listens here too, so pads / vehicles can connect to it

    with start_router(listen="tcp/127.0.0.1:7450") as site_a: ...

Each runs ``tland registry ...`` as a subprocess, waits for its ``... ready`` line on stdout and
stops it with SIGTERM (then SIGKILL) on exit; stderr goes to a log file next to the database.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from protocol.trust import Fleet
from sim.testing.fleet import fleet_at

TLAND = str(Path(sys.executable).with_name("tland"))
READY_TIMEOUT_S = 20.0


def free_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/HOST:PORT`` Zenoh endpoint whose port was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


class _Proc:
    ready_prefix = ""

    def __init__(self, argv: list[str], log_path: Path):
        self.argv = argv
        self.log_path = log_path
        self.ready_line = ""
        self.fields: dict[str, str] = {}
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log_path, "ab")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        try:
            self._wait_ready()
        except BaseException:
            self.kill()
            raise

    def _wait_ready(self) -> None:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + READY_TIMEOUT_S
        buf = b""
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{' '.join(self.argv)} exited with {self.proc.returncode}; log:\n{self.log_tail()}")
            r, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if not r:
                continue
            chunk = os.read(self.proc.stdout.fileno(), 4096)
            buf += chunk
            for line in buf.decode(errors="replace").splitlines():
                if line.startswith(self.ready_prefix):
                    self.ready_line = line
                    self.fields = dict(kv.split("=", 1) for kv in line.split()[2:] if "=" in kv)
                    return
        raise RuntimeError(f"{' '.join(self.argv)} not ready within {READY_TIMEOUT_S} s; log:\n{self.log_tail()}")

    def log_tail(self, n: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, wait, SIGKILL if needed; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._close()
        return self.proc.returncode

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._close()

    def _close(self) -> None:
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._log.close()

    def __enter__(self):  # type: ignore[no-untyped-def]
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class RegistryProcess(_Proc):
    ready_prefix = "tland-registry ready"

    def __init__(self, argv: list[str], log_path: Path, db_path: Path, zenoh_endpoint: str):
        self.db_path = db_path
        self.zenoh_endpoint = zenoh_endpoint
        super().__init__(argv, log_path)
        self.http_url = self.fields.get("http", "")


class RouterProcess(_Proc):
    ready_prefix = "tland-router ready"

    def __init__(self, argv: list[str], log_path: Path, endpoint: str):
        self.zenoh_endpoint = endpoint
        super().__init__(argv, log_path)


def start_registry(
    tmp_path: Path,
    *,
    connect: Sequence[str] = (),
    listen: str | None = None,
    db_path: Path | None = None,
    mode: str = "peer",
    extra_args: Sequence[str] = (),
    name: str = "registry",
    fleet: Fleet | None = None,
    dsn: str | None = None,
) -> RegistryProcess:
    """``tland registry`` with its own SQLite file (``db_path``, default tmp_path/NAME.db),
    HTTP on a free port, listening on a free Zenoh endpoint (or ``listen``), signing with the
    key of registry NAME in ``fleet`` (default: the throw-away fleet in tmp_path/fleet, the one
    :func:`sim.testing.pad.start_sim_pad` uses for the same tmp_path). ``dsn``: a store URL
(``--dsn``, e.g. a PostgreSQL database that several replicas share) instead of the SQLite file."""
    db = db_path or (tmp_path / f"{name}.db")
    fleet = fleet or fleet_at(Path(tmp_path) / "fleet")
    ep = listen or free_endpoint()
    argv = [TLAND, "registry", *(["--dsn", dsn] if dsn else ["--db", str(db)]), "--http", "127.0.0.1:0", "--zenoh-mode", mode]
    if mode != "client":
        argv += ["--zenoh-listen", ep]
    for c in connect:
        argv += ["--zenoh-connect", c]
    if "--key" not in extra_args:
        argv += fleet.args(name, "registry")
    argv += list(extra_args)
    proc = RegistryProcess(argv, tmp_path / f"{name}.log", db, ep)
    proc.fleet = fleet
    return proc


def start_router(tmp_path: Path, *, listen: str | None = None, connect: Sequence[str] = (), name: str = "router") -> RouterProcess:
    ep = listen or free_endpoint()
    argv = [TLAND, "registry", "router", "--listen", ep]
    for c in connect:
        argv += ["--connect", c]
    return RouterProcess(argv, tmp_path / f"{name}.log", ep)
