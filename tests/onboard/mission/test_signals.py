"""A stop request ends every wait at once: SIGTERM while ``tland onboard`` waits for a HEARTBEAT that
never comes (it was ignored for 19 s before), and the exit code says how it ended."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

TLAND = str(Path(sys.executable).with_name("tland"))


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sigterm_while_waiting_for_the_autopilot_ends_within_a_second_with_143(tmp_path):
    from sim.testing.fleet import make_fleet
    keys = make_fleet(tmp_path / "fleet", vehicles=["uav-01"]).args("uav-01", "vehicle")  # no built-in key
    udp = _free_port(socket.SOCK_DGRAM)
    zport = _free_port(socket.SOCK_STREAM)
    p = subprocess.Popen([TLAND, "onboard", "--mavlink", f"udpin:127.0.0.1:{udp}", "--zenoh-connect",
                          f"tcp/127.0.0.1:{zport}", "--no-status-line", *keys], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        time.sleep(3.0)  # well inside the 20 s heartbeat wait
        assert p.poll() is None, p.communicate()
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=10)
        assert time.monotonic() - t0 < 2.0
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, (out, err)
    assert '"event": "error"' in out and "SIGTERM" in out
