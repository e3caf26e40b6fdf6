"""A scripted autopilot on a real UDP socket, to drive onboard.link.MavLink from the other side."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from onboard.link._mav import mavlink, mavutil


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ScriptedAutopilot:
    """Listens on udpin, sends HEARTBEAT at 10 Hz while ``beating``, answers commands with ``results``."""

    CLOCK_OFFSET_S = 1000.0  # the autopilot booted long before us

    def __init__(self, port: int, autopilot: int = mavlink.MAV_AUTOPILOT_PX4) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
        self.autopilot = autopilot
        self.beating = True
        self.results: dict[int, int] = {}
        self.silent_commands: set[int] = set()
        self.received: list = []
        self.custom_mode = 3 << 16
        self._stop = threading.Event()
        self._peer = False
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()

    def now_s(self) -> float:
        return time.monotonic() + self.CLOCK_OFFSET_S

    def _loop(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._peer = True
                self.received.append(msg)
                t = msg.get_type()
                if t == "COMMAND_LONG" and msg.command not in self.silent_commands:
                    self.conn.mav.command_ack_send(msg.command, self.results.get(msg.command, mavlink.MAV_RESULT_ACCEPTED))
                elif t == "TIMESYNC" and msg.tc1 == 0:
                    time.sleep(0.002)
                    self.conn.mav.timesync_send(int(self.now_s() * 1e9), msg.ts1)
            if self._peer and self.beating and time.monotonic() >= next_hb:
                next_hb = time.monotonic() + 0.1
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.autopilot,
                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.custom_mode, mavlink.MAV_STATE_ACTIVE)

    def send(self, name: str, *args) -> None:
        getattr(self.conn.mav, f"{name}_send")(*args)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
        self.conn.close()


@pytest.fixture
def autopilot_port() -> int:
    return free_udp_port()


@pytest.fixture
def scripted_autopilot(autopilot_port):
    ap = ScriptedAutopilot(autopilot_port)
    yield ap
    ap.close()
