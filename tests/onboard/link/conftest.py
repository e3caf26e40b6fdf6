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
    """Listens on udpin, sends HEARTBEAT at 10 Hz while ``beating``, answers commands with ``results``
    (or the next of ``result_seq[command]``), SET_MESSAGE_INTERVAL per message id with
    ``interval_results`` (silently for ``silent_intervals``), and streams each message in ``streams``
    (id -> sender) at the interval asked for it."""

    CLOCK_OFFSET_S = 1000.0  # the autopilot booted long before us

    def __init__(self, port: int, autopilot: int = mavlink.MAV_AUTOPILOT_PX4) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
        self.autopilot = autopilot
        self.beating = True
        self.armed = False
        self.results: dict[int, int] = {}
        self.result_seq: dict[int, list[int]] = {}
        self.silent_commands: set[int] = set()
        self.interval_results: dict[int, int] = {}
        self.silent_intervals: set[int] = set()
        self.intervals: dict[int, float] = {}
        self.streams: dict[int, object] = {}
        self.received: list = []
        self.custom_mode = 3 << 16
        self._next: dict[int, float] = {}
        self._stop = threading.Event()
        self._peer = False
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()

    def now_s(self) -> float:
        return time.monotonic() + self.CLOCK_OFFSET_S

    def ms(self) -> int:
        return int(self.now_s() * 1000)

    def commands(self, command: int) -> list:
        return [m for m in list(self.received) if m.get_type() == "COMMAND_LONG" and m.command == command]

    def _answer(self, msg) -> None:
        if msg.command in self.silent_commands:
            return
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid = int(msg.param1)
            if mid in self.silent_intervals:
                return
            result = self.interval_results.get(mid, mavlink.MAV_RESULT_ACCEPTED)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.intervals[mid] = msg.param2
            self.conn.mav.command_ack_send(msg.command, result)
            return
        seq = self.result_seq.get(msg.command)
        result = seq.pop(0) if seq else self.results.get(msg.command, mavlink.MAV_RESULT_ACCEPTED)
        self.conn.mav.command_ack_send(msg.command, result)

    def _loop(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.004)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._peer = True
                self.received.append(msg)
                t = msg.get_type()
                if t == "COMMAND_LONG":
                    self._answer(msg)
                elif t == "TIMESYNC" and msg.tc1 == 0:
                    time.sleep(0.002)
                    self.conn.mav.timesync_send(int(self.now_s() * 1e9), msg.ts1)
            now = time.monotonic()
            if self._peer and self.beating and now >= next_hb:
                next_hb = now + 0.1
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, base, self.custom_mode,
                                             mavlink.MAV_STATE_ACTIVE)
            for mid, iv in list(self.intervals.items()):
                sender = self.streams.get(mid)
                if sender is None or iv <= 0 or now < self._next.get(mid, 0.0):
                    continue
                self._next[mid] = now + iv * 1e-6
                sender(self)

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


@pytest.fixture
def scripted_ardupilot(autopilot_port):
    ap = ScriptedAutopilot(autopilot_port, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    ap.custom_mode = 4  # GUIDED
    yield ap
    ap.close()
