"""Start ``tland sim-fc`` as a real process on a free UDP port."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

TLAND = str(Path(sys.executable).with_name("tland"))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimFcProcess:
    def __init__(self, args: list[str], port: int) -> None:
        self.port = port
        self.url = f"udpout:127.0.0.1:{port}"
        self.proc = subprocess.Popen([TLAND, "sim-fc", "--mavlink", f"udpin:127.0.0.1:{port}", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.events: list[dict] = []
        self.ready = threading.Event()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()
        if not self.ready.wait(30):
            self.stop()
            raise RuntimeError(f"sim-fc did not start: {self.proc.stderr.read()}")

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)
            if line.startswith("tland-sim-fc ready"):
                self.ready.set()
            elif line.startswith("{"):
                self.events.append(json.loads(line))

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._t.join(2)


@pytest.fixture
def start_sim_fc():
    procs: list[SimFcProcess] = []

    def start(*args: str) -> SimFcProcess:
        p = SimFcProcess(list(args), free_udp_port())
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop()
