"""Whole-system fixtures: ``tland pad --sim``, ``tland sim-fc`` and ``tland onboard`` as separate
processes on loopback (MAVLink over UDP, Zenoh over TCP with multicast scouting off).

The flights run at ``SPEED`` x real time: sim-fc and onboard share the factor, so the autopilot's
timeouts (PX4 COM_OF_LOSS_T, ArduPilot's GUIDED timeout) and the setpoint rates agree in
simulated seconds. The pad runs its plant with ``--time-scale`` so it is READY within seconds.
"""

from __future__ import annotations

import json
import socket
import sys
from pathlib import Path

import pytest

from sim.testing.pad import start_sim_pad
from sim.testing.proc import Proc

TLAND = str(Path(sys.executable).with_name("tland"))
SPEED = 2.0
PAD_TIME_SCALE = 60.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]

class World:
    """One pad, and helpers to start a flight controller and an onboard client against it."""

    def __init__(self, tmp: Path, pad) -> None:
        self.tmp = tmp
        self.pad = pad
        self.procs: list[Proc] = []

    def sim_fc(self, autopilot: str, *extra: str) -> Proc:
        port = free_udp_port()
        p = Proc(f"sim-fc-{autopilot}", [TLAND, "sim-fc", "--autopilot", autopilot, "--speed", str(SPEED),
                                         "--mavlink", f"udpin:127.0.0.1:{port}", "--pad-id", self.pad.pad_id,
                                         "--zenoh-connect", self.pad.zenoh_endpoint,
                                         "--truth-log", str(self.tmp / f"truth-{port}.jsonl"), *extra], self.tmp)
        ready = p.wait_line("tland-sim-fc ready", 30)
        p.radar_pty = ready.split("radar=")[1].split()[0] if "radar=" in ready else None
        p.mavlink_out = f"udpout:127.0.0.1:{port}"
        p.truth_path = self.tmp / f"truth-{port}.jsonl"
        p.truth = lambda: truth_rows(p.truth_path)
        self.procs.append(p)
        return p

    def onboard(self, fc: Proc, *extra: str, vehicle_id: str = "uav-01") -> Proc:
        p = Proc(f"onboard-{vehicle_id}", [TLAND, "onboard", "--mavlink", fc.mavlink_out, "--pad", self.pad.pad_id,
                                           "--vehicle-id", vehicle_id, "--camera", f"sim:{vehicle_id}",
                                           "--zenoh-connect", self.pad.zenoh_endpoint,
                                           *self.pad.fleet.args(vehicle_id, "vehicle"),
                                           "--speed", str(SPEED), "--no-status-line",
                                           *(() if "--mission" in extra else ("--mission", "takeoff-land")), *extra],
                 self.tmp)
        self.procs.append(p)
        return p

    def stop_all(self) -> None:
        for p in reversed(self.procs):
            p.stop()


def truth_rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def sim_pad(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pad")
    with start_sim_pad(tmp, pad_id="pad-it", time_scale=PAD_TIME_SCALE) as pad:
        yield pad


@pytest.fixture
def world(sim_pad, tmp_path):
    w = World(tmp_path, sim_pad)
    yield w
    w.stop_all()


@pytest.fixture
def zenoh_peer(sim_pad):
    from onboard.pad import open_session

    s = open_session(mode="peer", connect=[sim_pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    yield s
    s.close()


@pytest.fixture
def fresh_world(tmp_path):
    """A world with its own pad: for tests that leave the pad reserved (a vehicle that lost its link
    keeps its session while the autopilot's failsafe flies it) or change the pad's state."""
    with start_sim_pad(tmp_path, pad_id="pad-fresh", time_scale=PAD_TIME_SCALE) as pad:
        w = World(tmp_path, pad)
        yield w
        w.stop_all()


@pytest.fixture
def make_world(tmp_path):
    """``make_world(pad)``: a World around a pad the test started itself (several pads, a registry)."""
    worlds: list[World] = []

    def make(pad) -> World:
        w = World(tmp_path, pad)
        worlds.append(w)
        return w

    yield make
    for w in worlds:
        w.stop_all()


@pytest.fixture
def pad_time_scale() -> float:
    return PAD_TIME_SCALE
