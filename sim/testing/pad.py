"""Test-fixture helper: run a real ``tland pad --sim`` process on loopback.

    from sim.testing.pad import start_sim_pad

    with start_sim_pad(tmp_path, pad_id="pad-a", site=(48.1, 11.6), time_scale=50) as pad:
        httpx.get(pad.http_url + "/api/status")
        # Zenoh: connect a session to pad.zenoh_endpoint (multicast scouting off)

The process listens for Zenoh on a free ``tcp/127.0.0.1`` port and serves HTTP on a free port;
``start_sim_pad`` returns once the service printed its ``tland-pad ready ...`` line (or raises
:class:`SimPadError` with the process's stderr tail). ``stop()`` sends SIGINT and waits
(SIGKILL after ``timeout_s``); ``kill()`` kills at once. The pad signs with its own key from
``fleet`` (a :class:`sim.testing.fleet.Fleet`; default: a throw-away fleet in ``tmp_path/fleet``,
shared by every pad started under the same ``tmp_path``); ``pad.vehicle("uav-01")`` gives a
vehicle's credentials in that fleet. It accepts the operator token
:data:`pad_service.config.DEV_OPERATOR_TOKEN` unless ``operator_token`` is given.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

from pad_service.config import DEV_OPERATOR_TOKEN
from protocol.trust import Credentials
from protocol.zenoh_config import ZENOH_PORT_IN_USE
from sim.testing.fleet import Fleet, fleet_at

READY_RE = re.compile(r"^tland-pad ready http=(\S+) zenoh=(\S+) pad_id=(\S+)")
DEFAULT_START_TIMEOUT_S = 60.0


class SimPadError(RuntimeError):
    """The sim pad did not start (or died)."""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tland_command() -> list[str]:
    exe = Path(sys.executable).with_name("tland")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tland"]


class SimPadProcess:
    """A running ``tland pad --sim``. Use as a context manager, or call :meth:`stop`."""

    def __init__(self, proc: subprocess.Popen[str], *, pad_id: str, data_dir: Path, log_path: Path,
                 fleet: Fleet, operator_token: str):
        self.proc = proc
        self.pad_id = pad_id
        self.data_dir = data_dir
        self.log_path = log_path
        self.fleet = fleet
        self.operator_token = operator_token
        self.http_url = ""
        self.zenoh_endpoint = ""
        self.stdout_lines: deque[str] = deque(maxlen=500)
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read_stdout, name=f"simpad-{pad_id}-stdout", daemon=True)
        self._reader.start()

    def _read_stdout(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.stdout_lines.append(line)
            m = READY_RE.match(line)
            if m and not self._ready.is_set():
                self.http_url, self.zenoh_endpoint = m.group(1), m.group(2)
                self._ready.set()

    def wait_ready(self, timeout_s: float = DEFAULT_START_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._ready.wait(0.1):
                return
            if self.proc.poll() is not None:
                raise SimPadError(f"tland pad --sim exited with {self.proc.returncode}:\n{self.stderr_tail()}")
        self.kill()
        raise SimPadError(f"tland pad --sim not ready within {timeout_s:g} s:\n{self.stderr_tail()}")

    def stderr_tail(self, lines: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int | None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGINT)
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode

    def kill(self) -> None:
        """SIGKILL the service at once (a crash). Its padfw-sim child cannot be stopped by a
        killed parent, so it is killed here too (from the pid file the service keeps)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
        from sim.padrun import kill_stale_padfw
        kill_stale_padfw(self.data_dir / "padfw-sim.pid")

    def vehicle(self, vehicle_id: str) -> Credentials:
        """Credentials of vehicle ``vehicle_id`` in this pad's fleet (made on first use)."""
        return self.fleet.vehicle(vehicle_id)

    def __enter__(self) -> SimPadProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_sim_pad(tmp_path: Path | str, pad_id: str = "pad-01", site: tuple[float, float] | None = None,
                  time_scale: float = 20.0, extra_args: Sequence[str] = (), *, name: str | None = None,
                  zenoh_port: int | None = None, http_port: int | None = None,
                  fleet: Fleet | None = None, operator_token: str | None = None,
                  ambient_c: float | None = None, start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
                  env: dict[str, str] | None = None) -> SimPadProcess:
    """Start ``tland pad --sim`` with its data under ``tmp_path/<pad_id>`` and wait until ready.

    Ports left to this function are picked free just before the start; another process can take
    one in between (common when test suites run side by side), so a start that fails on a port in
    use (the HTTP server's "Address already in use", or the one-line Zenoh error of
    :func:`protocol.zenoh_config.open_error`) is retried on fresh ports, up to ``PORT_RETRIES`` times."""
    for attempt in range(PORT_RETRIES + 1):
        try:
            return _start_sim_pad_once(tmp_path, pad_id, site, time_scale, extra_args, name=name,
                                       zenoh_port=zenoh_port or _free_port(), http_port=http_port or _free_port(),
                                       fleet=fleet, operator_token=operator_token,
                                       ambient_c=ambient_c, start_timeout_s=start_timeout_s, env=env)
        except SimPadError as exc:
            ours = zenoh_port is None or http_port is None
            in_use = "Address already in use" in str(exc) or ZENOH_PORT_IN_USE in str(exc)
            if not (ours and in_use and attempt < PORT_RETRIES):
                raise
    raise AssertionError("unreachable")


PORT_RETRIES = 3


def _start_sim_pad_once(tmp_path: Path | str, pad_id: str, site: tuple[float, float] | None, time_scale: float,
                        extra_args: Sequence[str], *, name: str | None, zenoh_port: int, http_port: int,
                        fleet: Fleet | None, operator_token: str | None, ambient_c: float | None,
                        start_timeout_s: float, env: dict[str, str] | None) -> SimPadProcess:
    base = Path(tmp_path) / pad_id
    data_dir = base / "data"
    data_dir.mkdir(parents=True, exist_ok=True)
    zport, hport = zenoh_port, http_port
    extra = list(extra_args)
    cmd = [*tland_command(), "pad", "--sim", "--pad-id", pad_id, "--data-dir", str(data_dir), "--time-scale", f"{time_scale:g}"]
    # extra_args may bring their own endpoints (e.g. a tls/ listener); then the defaults stay out
    if "--zenoh-listen" not in extra and "--zenoh-mode" not in extra:
        cmd += ["--zenoh-listen", f"tcp/127.0.0.1:{zport}"]
    if "--http" not in extra:
        cmd += ["--http", f"127.0.0.1:{hport}"]
    if site is not None:
        cmd += ["--site", f"{site[0]},{site[1]}"]
    if name is not None:
        cmd += ["--name", name]
    if ambient_c is not None:
        cmd += ["--ambient-c", f"{ambient_c:g}"]
    fleet = fleet or fleet_at(Path(tmp_path) / "fleet")
    if "--key" not in extra:
        cmd += fleet.args(pad_id)
    token = operator_token or DEV_OPERATOR_TOKEN
    if operator_token is not None:
        cmd += ["--operator-token", operator_token]
    cmd += extra
    log_path = base / "pad.log"
    log = open(log_path, "w")  # noqa: SIM115 - owned by the child
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True, env=full_env, cwd=str(base))
    log.close()
    pad = SimPadProcess(proc, pad_id=pad_id, data_dir=data_dir, log_path=log_path, fleet=fleet, operator_token=token)
    try:
        pad.wait_ready(start_timeout_s)
    except BaseException:
        pad.kill()
        raise
    return pad
