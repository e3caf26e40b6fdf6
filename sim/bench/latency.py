"""``tland bench latency``: the onboard real-time path, frame to setpoint.

Runs a real flight on loopback - ``tland pad --sim`` and ``tland sim-fc`` as processes, the onboard
runtime (:class:`onboard.mission.OnboardApp`) in this process - and measures, in wall time:

    frame -> measurement   exposure stamp (the simulator's clock mapped through TIMESYNC) until
                           perception's PoseMeasurement is queued for the EKF
    frame -> setpoint      exposure stamp until the first SET_POSITION_TARGET_LOCAL_NED sent after
                           the EKF fused that fix (what the flight controller acts on)
    setpoint rate          SET_POSITION_TARGET_LOCAL_NED per second of the autopilot's clock

Prints a table; with ``--json`` stdout is one JSON object (the table goes to stderr).
"""

from __future__ import annotations

import argparse
import io
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

from protocol import clikit


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(*, speed: float, height_m: float, autopilot: str, hover_s: float) -> dict:
    from onboard.mission import Mission, OnboardApp, OnboardConfig
    from sim.testing.pad import start_sim_pad, tland_command

    tmp = Path(tempfile.mkdtemp(prefix="tland-bench-latency-"))
    with start_sim_pad(tmp, pad_id="pad-bench", time_scale=60.0) as pad:
        port = _free_udp_port()
        fc = subprocess.Popen([*tland_command(), "sim-fc", "--autopilot", autopilot, "--speed", f"{speed:g}",
                               "--mavlink", f"udpin:127.0.0.1:{port}", "--pad-id", pad.pad_id,
                               "--zenoh-connect", pad.zenoh_endpoint], stdout=subprocess.DEVNULL,
                              stderr=open(tmp / "sim-fc.log", "w"))
        try:
            time.sleep(2.0)
            cfg = OnboardConfig(mavlink_url=f"udpout:127.0.0.1:{port}", camera="sim:uav-01", pad_id=pad.pad_id,
                                zenoh_connect=(pad.zenoh_endpoint,), fleet_key=pad.vehicle("uav-01"), speed=speed,
                                takeoff_height_m=height_m, hover_s=hover_s, mission=Mission.TAKEOFF_LAND,
                                status_line=False)
            events = io.StringIO()
            app = OnboardApp(cfg, out=events, err=io.StringIO())
            t0 = time.monotonic()
            rc = app.run()
            wall = time.monotonic() - t0
        finally:
            fc.send_signal(signal.SIGINT)
            try:
                fc.wait(10)
            except subprocess.TimeoutExpired:
                fc.kill()
    lat = app.latency.summary(speed)
    return {
        "outcome": app.outcome.value if app.outcome else "error", "rc": rc, "speed": speed, "autopilot": autopilot,
        "height_m": height_m, "flight_wall_s": round(wall, 1), "frames": app.frames, "fixes": app.fixes,
        **{k: (round(v, 2) if v == v else None) for k, v in lat.items()},
    }


def main(argv: list[str]) -> int:
    p = clikit.parser("tland bench latency", description=__doc__.split("\n\n")[0] + ": frame-to-setpoint "
                                "latency p50/p99 and the setpoint rate on a real flight over loopback.")
    p.add_argument("--speed", type=clikit.positive_float, default=1.0, metavar="X",
                   help="simulation speed (1 = real time, the honest figure)")
    p.add_argument("--height", type=clikit.positive_float, default=5.0, metavar="M", help="takeoff height in metres")
    p.add_argument("--hover-s", type=clikit.nonneg_float, default=3.0, metavar="S",
                   help="hover time at the top, simulated seconds")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4", help="the sim-fc flavour to fly")
    clikit.add_json(p, "the figures")
    a = p.parse_args(argv)
    with clikit.JsonOutput(a.json) as out:
        return _main_body(a, out)


def _main_body(a: argparse.Namespace, out: clikit.JsonOutput) -> int:
    r = run(speed=a.speed, height_m=a.height, autopilot=a.autopilot, hover_s=a.hover_s)
    rows = [
        ("outcome", r["outcome"]),
        ("flight (wall)", f"{r['flight_wall_s']} s at speed {r['speed']:g}"),
        ("frames / fixes", f"{r['frames']} / {r['fixes']}"),
        ("frame -> measurement p50 / p99", f"{r['frame_to_measurement_p50_ms']} / {r['frame_to_measurement_p99_ms']} ms"),
        ("frame -> setpoint p50 / p99", f"{r['frame_to_setpoint_p50_ms']} / {r['frame_to_setpoint_p99_ms']} ms"),
        ("setpoint rate (autopilot clock)", f"{r['setpoint_rate_sim_hz']} Hz (target >= 10 Hz)"),
    ]
    w = max(len(k) for k, _ in rows)
    print(f"tland bench latency ({r['autopilot']}-like sim-fc, own guidance)")
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")
    out.emit(r)
    return 0 if r["outcome"] == "landed" else 1
