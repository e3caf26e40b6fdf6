"""One whole flight of ``tland onboard`` against an autopilot, ending in one JSON report.

    python -m sim.sitl.flight --autopilot arducopter-sitl --mode own --wind 3 --start 3,1.5 --json
    report = fly(FlightSpec(...), workdir)           # in a private network namespace

The parts, each a real process or connection: ``tland pad --sim`` (the pad), the autopilot
(ArduCopter SITL, or ``tland sim-fc`` as its stand-in), :class:`sim.sitl.bridge.SitlBridge`
(truth -> rendered camera frames; SITL only), and ``tland onboard --mission takeoff-land``. Scripted
events, each on the truth or on tland's own events:

- ``cut_link_below_m``: once the landing has begun and the true height is below it, tland's
  MAVLink link goes silent both ways for ``cut_link_for_s`` (a radio out of range);
- ``pad_off_in_approach``: when the approach starts (own: guidance phase ``approach``; autopilot:
  the switch to its landing mode) the pad's heating is switched off through its HTTP API;
- ``interrupt_above_m``: SIGINT to tland once the true height passes it during the climb;
- ``gnss`` ``denied`` / ``offset``: once the true height passes ``gnss_fault_at_m`` on the climb
  (or, with ``gnss_fault_in_descent``, falls below it once the landing has begun), the simulated
  GNSS is switched off (ArduCopter ``SIM_GPS_DISABLE 1``; PX4 SIH ``SIM_GPS_USED 0``, its GNSS
  simulator then reports no fix) or made wrong by a constant ``gnss_offset_north_east_m``
  (ArduCopter ``SIM_GPS_GLITCH_X``/``_Y``, degrees of latitude and longitude; PX4 1.15's GNSS
  simulator has no offset, so SIH's is switched off and a second receiver, HIL_GPS from the truth
  bridge with ``MAV_USEHILGPS 1``, reports the moved position with a 3D fix at 0.5 m,
  :meth:`sim.sitl.px4_bridge.Px4Bridge.spoof_gnss`); the report then has the largest horizontal
  distance from the pad centre (truth) after it.

The report: tland's exit code, outcome and reason; touchdown error from the simulator's truth
(horizontal distance of the vehicle from the pad centre once disarmed on the ground); landing
duration and the largest descent speed (truth); the autopilot's STATUSTEXT and mode sequence with
its times; tland's commands and events; frame-to-command latency; the autopilot's real speed-up.

Under ``unshare -n`` (as root) everything runs inside its own network namespace: SITL binds its
ports on every interface, and parallel runs must not meet. :func:`main` re-executes itself there.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from protocol import clikit

NETNS_ENV = "TLAND_IN_NETNS"
BACKENDS = ("arducopter-sitl", "px4-sitl", "sim-fc-ardupilot", "sim-fc-px4")
GNSS_STATES = ("on", "denied", "offset")
GNSS_FAULT_TAKEOFF_M = 14.0
GNSS_FAULT_AT_M = 13.0
"""The GNSS-fault flights: take-off to 14 m, the fault at 13 m on the climb (the issue's 12-15 m)."""
OFF_PAD_START_M = (3.0, 1.5)
"""The flights from off the pad start 3.35 m from its centre, north-east of it."""
COMPANION_PROXY_PORT = 15762
SETTLE_AFTER_EXIT_S = 3.0


def off_pad_search_height_m(autopilot: str) -> float:
    """``--search-height`` of a flight from OFF_PAD_START_M: 10 m, 12 m on PX4 SIH, whose AUTO.TAKEOFF
    and blind climb on EKF2's velocity carried the vehicle to 4.2 m off the pad, where at 10 m the
    camera saw at most 2 of its 3 blobs (measured, 2 flights; from 12 m, 4 flights landed 0-3.9 cm off)."""
    return 12.0 if autopilot == "px4-sitl" else 10.0


@dataclass(frozen=True, kw_only=True)
class FlightSpec:
    autopilot: str = "arducopter-sitl"
    mode: str = "own"
    takeoff_height_m: float = 5.0
    hover_s: float = 2.0
    start_north_east_m: tuple[float, float] = (0.0, 0.0)
    """Where the vehicle stands at the start, relative to the pad centre."""
    start_yaw_deg: float = 20.0
    wind_mps: float = 0.0
    wind_from_deg: float = 90.0
    wind_turbulence: float = 0.0
    speed: float = 1.0
    """tland's clock and the autopilot's simulation run this much faster than real time."""
    boot_speedup: float = 5.0
    """The autopilot boots (sensors, EKF, pre-arm checks) this much faster before the flight."""
    cut_link_below_m: float | None = None
    cut_link_for_s: float = 30.0
    pad_off_in_approach: bool = False
    interrupt_above_m: float | None = None
    camera_off_in_approach: bool = False
    """The camera stops delivering frames when the approach starts (real autopilots only)."""
    stop_after_pad_off_s: float | None = None
    """SIGINT to tland this many simulated seconds after the pad was switched off."""
    gnss: str = "on"
    """``on``, ``denied`` (switched off) or ``offset`` (wrong by ``gnss_offset_north_east_m``)."""
    gnss_fault_at_m: float = GNSS_FAULT_AT_M
    gnss_fault_in_descent: bool = False
    gnss_offset_north_east_m: tuple[float, float] = (20.0, 0.0)
    onboard_args: tuple[str, ...] = ()
    params: dict[str, float] = field(default_factory=dict)
    mission: str = "takeoff-land"
    """``takeoff-land`` (tland takes off from the pad and lands), or ``land``: the autopilot takes
    off by itself to ``takeoff_height_m`` (PX4 only, AUTO.TAKEOFF) and tland lands from the hover,
    as a vehicle arriving over the pad."""
    sim_fc_args: tuple[str, ...] = ()
    """Extra ``tland sim-fc`` options for the sim-fc backends (e.g. its estimate errors)."""
    timeout_s: float = 300.0
    """Wall seconds for the whole flight."""
    observe_after_exit_s: float = SETTLE_AFTER_EXIT_S

    def __post_init__(self) -> None:
        if self.autopilot not in BACKENDS:
            raise ValueError(f"autopilot must be one of {', '.join(BACKENDS)}, got {self.autopilot!r}")
        if self.mode not in ("own", "autopilot"):
            raise ValueError(f"mode must be own or autopilot, got {self.mode!r}")
        if not self.speed > 0 or not self.boot_speedup > 0:
            raise ValueError("speed and boot_speedup must be > 0")
        if self.mission not in ("takeoff-land", "land"):
            raise ValueError(f"mission must be takeoff-land or land, got {self.mission!r}")
        if self.mission == "land" and self.autopilot != "px4-sitl":
            raise ValueError(f"mission land (the autopilot's own takeoff first) is scripted for px4-sitl only")
        if self.gnss not in GNSS_STATES:
            raise ValueError(f"gnss must be one of {', '.join(GNSS_STATES)}, got {self.gnss!r}")
        if self.gnss == "denied" and self.autopilot not in ("arducopter-sitl", "px4-sitl"):
            raise ValueError(f"gnss denied is scripted for arducopter-sitl and px4-sitl only, not {self.autopilot}")
        if self.gnss == "offset" and self.autopilot not in ("arducopter-sitl", "px4-sitl"):
            raise ValueError(f"gnss offset is scripted for arducopter-sitl and px4-sitl only, not {self.autopilot}")


def _tland() -> list[str]:
    exe = Path(sys.executable).with_name("tland")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tland"]


def _free_port(kind: int) -> int:
    import socket

    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _truth_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue
    return rows


def _gnss_metrics(rows: list[dict], t_fault_s: float | None) -> dict:
    """After the GNSS fault (truth): the largest horizontal distance from the pad centre and from
    where the vehicle was when it happened."""
    after = [r for r in rows if t_fault_s is not None and r["t_s"] >= t_fault_s]
    if not after:
        return {}
    x0, y0 = after[0]["x_m"], after[0]["y_m"]
    return {"gnss_fault_height_m": round(-after[0]["z_m"], 2),
            "max_excursion_after_gnss_fault_m": round(max(math.hypot(r["x_m"], r["y_m"]) for r in after), 3),
            "max_drift_after_gnss_fault_m": round(max(math.hypot(r["x_m"] - x0, r["y_m"] - y0) for r in after), 3)}


def _metrics(rows: list[dict]) -> dict:
    """Touchdown error, landing duration and the largest descent speed from the truth rows."""
    if not rows:
        return {"truth_rows": 0}
    hs = [-r["z_m"] for r in rows]
    top_i = max(range(len(hs)), key=hs.__getitem__)
    out: dict = {"truth_rows": len(rows), "max_height_m": round(hs[top_i], 3)}
    dt = [(rows[i + 1]["t_s"] - rows[i]["t_s"]) for i in range(len(rows) - 1)]
    descent = [(hs[i] - hs[i + 1]) / d for i, d in enumerate(dt) if i >= top_i and d > 0]
    out["max_descent_mps"] = round(max(descent), 3) if descent else None
    # landed: the last rows disarmed and low (the body origin stands a few cm above the ground)
    rest = [r for r in rows[top_i:] if not r.get("armed", True) and -r["z_m"] < 0.4]
    if rest:
        last = rest[-5:]
        x = sum(r["x_m"] for r in last) / len(last)
        y = sum(r["y_m"] for r in last) / len(last)
        out["touchdown_xy_m"] = [round(x, 4), round(y, 4)]
        out["touchdown_error_m"] = round(math.hypot(x, y), 4)
        h_rest = sum(-r["z_m"] for r in last) / len(last)
        # the simulator's time of touchdown: first within 3 cm of the resting height after the top
        out["touchdown_t_s"] = next((r["t_s"] for r in rows[top_i:] if -r["z_m"] < h_rest + 0.03), None)
        below_top = next((r["t_s"] for r in rows[top_i:] if -r["z_m"] < hs[top_i] - 0.3), None)
        t_down = next((r["t_s"] for r in rows[top_i:] if -r["z_m"] < 0.3), None)
        if below_top is not None and t_down is not None:
            out["descent_s"] = round(t_down - below_top, 2)
    out["final"] = {k: rows[-1].get(k) for k in ("t_s", "x_m", "y_m", "z_m", "mode", "armed")}
    return out


class Flight:
    """The processes of one flight; :meth:`run` returns the report."""

    def __init__(self, spec: FlightSpec, workdir: Path) -> None:
        self.spec = spec
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.truth_path = self.dir / "truth.jsonl"
        self.parts: list = []
        self.bridge = None
        self.proxy = None
        self.sitl = None
        self.fc = None
        self.notes: list[str] = []
        self.marks: dict[str, float] = {}

    # ------------------------------------------------------------------ set-up
    def _start_pad(self):
        from sim.testing.pad import start_sim_pad

        self.pad = start_sim_pad(self.dir / "pad", pad_id="pad-01", time_scale=60.0)
        self.parts.append(self.pad)
        from onboard.pad.client import fetch_pad_info
        from onboard.pad.zsession import open_session

        self.zenoh = open_session(mode="peer", connect=(self.pad.zenoh_endpoint,), listen=("tcp/127.0.0.1:0",))
        self.pad_info = fetch_pad_info(self.zenoh, "pad-01", timeout_s=10.0)

    def _start_arducopter(self) -> str:
        from sim.sitl.arducopter import ArduCopterSitl
        from sim.sitl.bridge import SitlBridge, TcpCutProxy, offset_geodetic, pad_frame

        s = self.spec
        site = self.pad_info.site
        lat, lon = offset_geodetic(site, *s.start_north_east_m)
        params = {"SIM_WIND_SPD": s.wind_mps, "SIM_WIND_DIR": s.wind_from_deg, "SIM_WIND_TURB": s.wind_turbulence,
                  **s.params}
        self.sitl = ArduCopterSitl(self.dir / "sitl", home=(lat, lon, site.alt_m, s.start_yaw_deg), params=params,
                                   speedup=s.boot_speedup).start()
        x0, y0, _ = pad_frame(lat, lon, site.alt_m, site)
        self.bridge = SitlBridge(self.sitl.gcs_url, pad_info=self.pad_info, zenoh_session=self.zenoh,
                                 truth_log=self.truth_path, start_xy_m=(x0, y0)).start()
        self.bridge.wait_armable(120.0)
        self.bridge.set_param("SIM_SPEEDUP", s.speed)
        self.bridge.reset_speed_probe()
        self.proxy = TcpCutProxy(self.sitl.companion_port, COMPANION_PROXY_PORT)
        return self.proxy.url

    def _start_px4(self) -> str:
        """PX4 SIH at the start position (no wind, facing north: SIH 1.15 has neither), armable first."""
        from sim.sitl.bridge import offset_geodetic
        from sim.sitl.px4 import Px4Sitl
        from sim.sitl.px4_bridge import Px4Bridge

        s = self.spec
        if s.wind_mps:
            raise ValueError("PX4 SIH 1.15 simulates no wind (it has no SIH_WIND_* parameters)")
        site = self.pad_info.site
        lat, lon = offset_geodetic(site, *s.start_north_east_m)
        # PX4_SIM_SPEED_FACTOR holds from boot to the end: the whole run at the flight's speed
        params = dict(s.params)
        if s.gnss == "offset":
            params.setdefault("MAV_USEHILGPS", 1)  # the wrong receiver's HIL_GPS is taken (Px4Bridge.spoof_gnss)
        self.sitl = Px4Sitl(self.dir / "px4", home=(lat, lon, site.alt_m), params=params, speed=s.speed).start()
        self.notes.append(f"PX4 instance {self.sitl.instance}, speed factor {s.speed:g} from boot; SIH starts "
                          f"facing north (start_yaw_deg {s.start_yaw_deg:g} not applied)")
        self.bridge = Px4Bridge(self.sitl.gcs_url, pad_info=self.pad_info, zenoh_session=self.zenoh,
                                truth_log=self.truth_path).start()
        self.bridge.wait_armable(60.0 / s.speed + 60.0)
        self.bridge.reset_speed_probe()
        return self.sitl.offboard_url

    def _start_sim_fc(self) -> str:
        from sim.testing.proc import Proc

        s = self.spec
        flavour = self.spec.autopilot.rsplit("-", 1)[1]
        port = _free_port(2)  # SOCK_DGRAM
        wind = (-s.wind_mps * math.cos(math.radians(s.wind_from_deg)), -s.wind_mps * math.sin(math.radians(s.wind_from_deg)))
        h = math.radians(self.pad_info.site.heading_deg)
        n, e = s.start_north_east_m
        x, y = n * math.cos(h) + e * math.sin(h), -n * math.sin(h) + e * math.cos(h)
        cmd = [*_tland(), "sim-fc", "--autopilot", flavour, "--mavlink", f"udpin:127.0.0.1:{port}",
               "--speed", f"{s.speed:g}", "--pad-id", "pad-01", "--zenoh-connect", self.pad.zenoh_endpoint,
               "--truth-log", str(self.truth_path), f"--start={x:.3f},{y:.3f}", f"--start-yaw-deg={s.start_yaw_deg:g}",
               f"--wind={wind[0]:.3f},{wind[1]:.3f}"]
        cmd += list(s.sim_fc_args)
        if s.cut_link_below_m is not None:
            cmd += ["--drop-link-below-m", f"{s.cut_link_below_m:g}", "--drop-link-for-s", f"{s.cut_link_for_s:g}"]
        self.fc = Proc("sim-fc", cmd, self.dir)
        self.parts.append(self.fc)
        self.fc.wait_line("tland-sim-fc ready", 60)
        return f"udpout:127.0.0.1:{port}"

    def _arrive_px4(self) -> None:
        """PX4 arms and takes off by itself (AUTO.TAKEOFF to ``takeoff_height_m``, then AUTO.LOITER):
        the vehicle tland finds hovering over the pad."""
        from onboard.link._mav import mavlink

        s, b = self.spec, self.bridge
        b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        b.wait(lambda: b.armed, 10.0, "PX4 armed (MAV_CMD_COMPONENT_ARM_DISARM)")
        b.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                  self.pad_info.site.alt_m + s.takeoff_height_m)
        b.wait(lambda: b.truth is not None and b.truth.height_m > s.takeoff_height_m - 0.4 and b.mode == "AUTO.LOITER",
               60.0 / s.speed + 30.0, f"PX4's own takeoff to {s.takeoff_height_m:g} m")
        self.marks["arrived"] = self._sim_now()
        self.notes.append(f"PX4 took off by itself to {b.truth.height_m:.1f} m; tland lands from the hover")

    def _start_onboard(self, url: str):
        from sim.testing.proc import Proc

        s = self.spec
        cmd = [*_tland(), "onboard", "--mavlink", url, "--pad", "pad-01", "--vehicle-id", "uav-01",
               "--camera", "sim:uav-01", "--radar", "mavlink", "--zenoh-connect", self.pad.zenoh_endpoint,
               *self.pad.fleet.args("uav-01", "vehicle"), "--speed", f"{s.speed:g}", "--mode", s.mode, "--mission", s.mission,
               "--takeoff-height", f"{s.takeoff_height_m:g}", "--hover-s", f"{s.hover_s:g}", *s.onboard_args]
        self.onboard = Proc("onboard", cmd, self.dir)
        self.parts.append(self.onboard)

    # ------------------------------------------------------------------ the flight
    def _truth_height(self) -> float | None:
        if self.bridge is not None:
            t = self.bridge.truth
            return t.height_m if t is not None else None
        rows = _truth_rows(self.truth_path)[-1:]
        return -rows[0]["z_m"] if rows else None

    def _script(self) -> None:
        """The scripted events, checked every few tens of milliseconds."""
        s, ob = self.spec, self.onboard
        h = self._truth_height()
        if (s.cut_link_below_m is not None and self.proxy is not None and "cut" not in self.marks and h is not None
                and h < s.cut_link_below_m and ob.find(lambda e: e.get("event") == "landing_start")):
            self.proxy.cut(s.cut_link_for_s / s.speed)
            self.marks["cut"] = self._sim_now()
            self.notes.append(f"link cut at {h:.2f} m for {s.cut_link_for_s:g} s")
        if s.pad_off_in_approach and "pad_off" not in self.marks:
            started = ob.find(lambda e: (e.get("event") == "phase" and e.get("to") == "approach") or
                              (e.get("event") == "command" and e.get("command", "").startswith("mode ")
                               and e.get("result") == "accepted" and ob.find(lambda x: x.get("event") == "landing_start")
                               and e["_wall"] >= ob.find(lambda x: x.get("event") == "landing_start")["_wall"]))
            if started is not None and time.monotonic() - started["_wall"] > 1.0 / s.speed:
                import httpx

                r = httpx.post(f"{self.pad.http_url}/api/control/heating", json={"on": False},
                               headers={"Authorization": f"Bearer {self.pad.operator_token}"}, timeout=5)
                self.marks["pad_off"] = self._sim_now()
                self.notes.append(f"pad heating switched off at {h if h is not None else float('nan'):.2f} m "
                                  f"(HTTP {r.status_code})")
        if (s.camera_off_in_approach and self.bridge is not None and "camera_off" not in self.marks
                and ob.find(lambda e: e.get("event") == "phase" and e.get("to") == "approach")):
            self.bridge.camera_paused = True
            self.marks["camera_off"] = self._sim_now()
            self.notes.append(f"camera frames stopped at {h if h is not None else float('nan'):.2f} m")
        if (s.stop_after_pad_off_s is not None and "pad_off" in self.marks and "stop" not in self.marks
                and self._sim_now() - self.marks["pad_off"] >= s.stop_after_pad_off_s):
            ob.signal(signal.SIGINT)
            self.marks["stop"] = self._sim_now()
            self.notes.append(f"SIGINT to tland {s.stop_after_pad_off_s:g} s after the pad went off")
        if (s.interrupt_above_m is not None and "interrupt" not in self.marks and h is not None
                and h > s.interrupt_above_m and not ob.find(lambda e: e.get("event") == "takeoff_done")):
            ob.signal(signal.SIGINT)
            self.marks["interrupt"] = self._sim_now()
            self.marks["interrupt_height_m"] = h
            self.notes.append(f"SIGINT to tland at {h:.2f} m during the climb")

        if s.gnss != "on" and self.bridge is not None and "gnss_fault" not in self.marks and h is not None:
            if (h < s.gnss_fault_at_m and ob.find(lambda e: e.get("event") == "landing_start")) if s.gnss_fault_in_descent \
                    else h > s.gnss_fault_at_m:
                self._gnss_fault(h)

    def _gnss_fault(self, h: float) -> None:
        from sim.sitl.bridge import EARTH_RADIUS_M

        s = self.spec
        self.marks["gnss_fault"] = self._sim_now()
        if s.gnss == "denied" and s.autopilot == "px4-sitl":
            self.bridge.set_param("SIM_GPS_USED", 0)
            self.notes.append(f"GNSS switched off (SIM_GPS_USED 0: no fix) at {h:.2f} m")
        elif s.gnss == "offset" and s.autopilot == "px4-sitl":
            n, e = s.gnss_offset_north_east_m
            self.bridge.spoof_gnss(n, e)
            self.bridge.set_param("SIM_GPS_USED", 0)
            self.notes.append(f"GNSS wrong by {n:g} m north, {e:g} m east from {h:.2f} m (SIH's GNSS off, SIM_GPS_USED 0; "
                              f"a receiver on HIL_GPS reports the moved position)")
        elif s.gnss == "denied":
            self.bridge.set_param("SIM_GPS_DISABLE", 1)
            self.notes.append(f"GNSS switched off (SIM_GPS_DISABLE 1) at {h:.2f} m")
        else:
            n, e = s.gnss_offset_north_east_m
            lat0 = math.radians(self.pad_info.site.lat_deg)
            self.bridge.set_param("SIM_GPS_GLITCH_X", math.degrees(n / EARTH_RADIUS_M), tol=1e-9)
            self.bridge.set_param("SIM_GPS_GLITCH_Y", math.degrees(e / (EARTH_RADIUS_M * math.cos(lat0))), tol=1e-9)
            self.notes.append(f"GNSS wrong by {n:g} m north, {e:g} m east (SIM_GPS_GLITCH_X/Y) from {h:.2f} m")

    def _sim_now(self) -> float:
        if self.bridge is not None and self.bridge.t_boot_s is not None:
            return self.bridge.t_boot_s
        rows = _truth_rows(self.truth_path)[-1:]
        return rows[0]["t_s"] if rows else 0.0

    def run(self) -> dict:
        s = self.spec
        t0 = time.monotonic()
        try:
            self._start_pad()
            url = {"arducopter-sitl": self._start_arducopter, "px4-sitl": self._start_px4}.get(
                s.autopilot, self._start_sim_fc)()
            if s.mission == "land":
                self._arrive_px4()
            self._start_onboard(url)
            deadline = t0 + s.timeout_s
            while self.onboard.proc.poll() is None:
                self._script()
                if time.monotonic() > deadline:
                    self.notes.append(f"flight timed out after {s.timeout_s:g} s wall: tland stopped with SIGINT")
                    self.onboard.stop(20.0)
                    break
                time.sleep(0.03)
            self.onboard.wait_exit(30)
            t_exit = time.monotonic()
            while time.monotonic() - t_exit < s.observe_after_exit_s:
                time.sleep(0.1)
            return self._report(time.monotonic() - t0)
        finally:
            self.close()

    def _report(self, wall_s: float) -> dict:
        ob = self.onboard
        res = ob.find(lambda e: e.get("event") == "result") or {}
        rows = _truth_rows(self.truth_path)
        keep = ("command", "phase", "session", "exit_action", "safety", "warning", "error", "link", "hold",
                "ground_contact", "takeover", "landing_start", "takeoff_done", "divert", "armable", "estimate",
                "horizontal_control")
        events = [{k: v for k, v in e.items() if k != "_wall"} for e in ob.events if e.get("event") in keep]
        if self.bridge is not None:
            statustexts = [{"t_s": round(t, 2), "text": text} for t, _, text in self.bridge.statustexts]
            modes = [{"t_s": round(t, 2), "mode": m, "armed": a} for t, m, a in self.bridge.modes]
        else:
            statustexts = [{"t_s": e.get("t_s"), "text": e.get("message")} for e in self.fc.events if e.get("event") == "fc"]
            modes = [{"t_s": e.get("t_s"), "mode": e.get("mode"), "armed": e.get("armed")}
                     for e in self.fc.events if e.get("event") == "mode"]
        land = next((e for e in ob.events if e.get("event") == "landing_start"), None)
        end = next((e for e in ob.events if e.get("event") == "result"), None)
        report = {
            "spec": asdict(self.spec),
            "exit_code": ob.proc.returncode,
            "outcome": res.get("outcome"),
            "reason": res.get("reason"),
            "landed": res.get("outcome") == "landed",
            "landing_s": round(end["t_s"] - land["t_s"], 2) if land and end else None,
            **_metrics(rows),
            **_gnss_metrics(rows, self.marks.get("gnss_fault")),
            "latency": res.get("latency"),
            "frames": res.get("frames"), "fixes": res.get("fixes"), "vision_reasons": res.get("vision_reasons"),
            "sent": res.get("sent"),
            "statustexts": statustexts,
            "modes": modes,
            "events": events,
            "marks": self.marks,
            "notes": self.notes,
            "wall_s": round(wall_s, 1),
            "autopilot_speed": round(self.bridge.speed_ratio() or float("nan"), 3) if self.bridge else self.spec.speed,
            "gnss_spoofed_fixes": getattr(self.bridge, "spoofed_fixes", None),
            "pad_session_released": self._pad_session_free(),
            "onboard_stderr_tail": ob.stderr_tail(8),
            "truth_after_exit": self._after_exit(rows),
        }
        return report

    def _after_exit(self, rows: list[dict]) -> dict | None:
        end = next((e for e in self.onboard.events if e.get("event") == "result"), None)
        if not rows or end is None:
            return None
        tail = rows[-max(1, int(self.spec.observe_after_exit_s * 10 * self.spec.speed)):]
        hs = [-r["z_m"] for r in tail]
        return {"rows": len(tail), "min_height_m": round(min(hs), 3), "max_height_m": round(max(hs), 3),
                "mode": tail[-1].get("mode"), "armed": tail[-1].get("armed")}

    def _pad_session_free(self) -> bool | None:
        try:
            import httpx

            st = httpx.get(f"{self.pad.http_url}/api/status", timeout=5).json()
        except Exception:  # noqa: BLE001 - a report field, not a failure
            return None
        sess = st.get("session") if isinstance(st, dict) else None
        return not sess or not sess.get("vehicle_id") if isinstance(sess, dict) else sess is None

    def close(self) -> None:
        for p in reversed(self.parts):
            try:
                p.stop()
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        for obj in (self.bridge, self.proxy, self.sitl):
            if obj is not None:
                try:
                    (obj.close if hasattr(obj, "close") else obj.stop)()
                except Exception:  # noqa: BLE001
                    pass
        if getattr(self, "zenoh", None) is not None:
            try:
                self.zenoh.close()
            except Exception:  # noqa: BLE001
                pass


def fly(spec: FlightSpec, workdir: Path) -> dict:
    return Flight(spec, workdir).run()


# ---------------------------------------------------------------------- namespace and CLI
def in_private_netns() -> bool:
    return os.environ.get(NETNS_ENV) == "1"


def netns_command(argv: list[str]) -> list[str]:
    """``argv`` run inside a fresh network namespace with loopback up (needs root and unshare)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        raise RuntimeError("running a SITL flight needs unshare(1) and ip(8) (util-linux, iproute2)")
    if os.geteuid() != 0:
        raise RuntimeError("running a SITL flight in its own network namespace needs root (unshare -n)")
    return ["unshare", "-n", "--", "sh", "-c", f'ip link set lo up && {NETNS_ENV}=1 exec "$@"', "sh", *argv]


def fly_isolated(spec: FlightSpec, workdir: Path, *, timeout_s: float | None = None) -> dict:
    """:func:`fly` in a child process inside its own network namespace; returns its report."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    spec_path = workdir / "spec.json"
    spec_path.write_text(json.dumps(asdict(spec)))
    out = workdir / "report.json"
    cmd = netns_command([sys.executable, "-m", "sim.sitl.flight", "--spec", str(spec_path), "--workdir", str(workdir),
                         "--report", str(out)])
    log = workdir / "flight.log"
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              timeout=timeout_s or spec.timeout_s + 120)
    if not out.exists():
        raise RuntimeError(f"the flight wrote no report (exit {proc.returncode}); log {log}:\n"
                           + "\n".join(log.read_text(errors="replace").splitlines()[-40:]))
    return json.loads(out.read_text())


def spec_from_json(text: str) -> FlightSpec:
    d = json.loads(text)
    for k in ("start_north_east_m", "onboard_args", "gnss_offset_north_east_m"):
        if k in d:
            d[k] = tuple(d[k])
    return FlightSpec(**d)


def summary_line(r: dict) -> str:
    s = r["spec"]
    err = r.get("touchdown_error_m")
    gnss = s.get("gnss", "on")
    exc = r.get("max_excursion_after_gnss_fault_m")
    tail = f"  GNSS {gnss}" + (f", max excursion after {100 * exc:.1f} cm" if exc is not None else "")
    return (f"{s['autopilot']:16s} {s['mode']:9s} wind {s['wind_mps']:3.1f} m/s start "
            f"({s['start_north_east_m'][0]:+.1f},{s['start_north_east_m'][1]:+.1f}) m: {r['outcome'] or 'no result':8s} "
            f"touchdown error {'%.1f cm' % (100 * err) if err is not None else '-':>8s}  landing "
            f"{r.get('landing_s') or '-'} s  max descent {r.get('max_descent_mps') or '-'} m/s  wall {r['wall_s']} s"
            + (tail if gnss != "on" else ""))


def explain(r: dict) -> str:
    """What a failing assertion shows: the outcome, the autopilot's words and tland's events."""
    lines = [summary_line(r), f"outcome {r['outcome']}: {r['reason']}", "autopilot STATUSTEXT:"]
    lines += [f"  {s['t_s']:>8} {s['text']}" for s in r["statustexts"][-25:]]
    lines += ["modes: " + ", ".join(f"{m['t_s']}:{m['mode']}{'*' if m['armed'] else ''}" for m in r["modes"])]
    lines += ["tland events:"] + [f"  {json.dumps(e)[:220]}" for e in r["events"][-30:]]
    lines += ["tland stderr:", r.get("onboard_stderr_tail") or ""]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = clikit.parser("python -m sim.sitl.flight", __doc__.split("\n\n")[0])
    p.add_argument("--spec", metavar="FILE", help="FlightSpec JSON file (overrides the options below)")
    p.add_argument("--autopilot", choices=BACKENDS, default="arducopter-sitl", help="the autopilot to fly against")
    p.add_argument("--mode", choices=("own", "autopilot"), default="own",
                   help="own: tland's guidance; autopilot: the autopilot's precision landing on LANDING_TARGET")
    p.add_argument("--mission", choices=("takeoff-land", "land"), default="takeoff-land",
                   help="land: the autopilot takes off by itself to --height first (px4-sitl), tland lands from the hover")
    p.add_argument("--height", type=clikit.positive_float, default=5.0, metavar="M", help="takeoff height [m]")
    p.add_argument("--wind", type=clikit.nonneg_float, default=0.0, metavar="MPS", help="wind speed [m/s], from --wind-from")
    p.add_argument("--wind-from", type=clikit.finite_float, default=90.0, metavar="DEG",
                   help="wind direction it blows from [deg]")
    p.add_argument("--start", type=clikit.float_pair, default="0,0", metavar="N,E",
                   help="start position north,east of the pad centre [m]")
    p.add_argument("--speed", type=clikit.positive_float, default=1.0, metavar="X",
                   help="simulation speed-up (tland and the autopilot)")
    p.add_argument("--gnss", choices=GNSS_STATES, default="on",
                   help="GNSS from --gnss-fault-above on: on, denied (SIM_GPS_DISABLE) or offset (20 m north)")
    p.add_argument("--gnss-fault-at", type=clikit.nonneg_float, default=GNSS_FAULT_AT_M, metavar="M",
                   help="true height of the GNSS fault [m] (on the climb)")
    p.add_argument("--gnss-fault-in-descent", action="store_true",
                   help="the GNSS fault comes once the landing has begun, below --gnss-fault-at")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="one more autopilot parameter at boot (repeatable), e.g. --param VISO_TYPE=1")
    p.add_argument("--onboard-arg", action="append", default=[], metavar="ARG",
                   help="one more argument for tland onboard (repeatable), e.g. --onboard-arg=--search-height=10")
    p.add_argument("--workdir", metavar="DIR", help="folder for logs, printed at start (default: a new temporary folder)")
    p.add_argument("--report", metavar="FILE", help="write the JSON report here (default: none)")
    clikit.add_json(p, "the report")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    with clikit.JsonOutput(a.json) as out:
        return _main_body(a, out)


def _main_body(a: argparse.Namespace, out: clikit.JsonOutput) -> int:
    if a.spec:
        spec = spec_from_json(Path(a.spec).read_text())
    else:
        n, e = a.start
        spec = FlightSpec(autopilot=a.autopilot, mode=a.mode, mission=a.mission, takeoff_height_m=a.height, wind_mps=a.wind,
                          wind_from_deg=a.wind_from, start_north_east_m=(n, e), speed=a.speed,
                          onboard_args=tuple(a.onboard_arg), gnss=a.gnss, gnss_fault_at_m=a.gnss_fault_at,
                          gnss_fault_in_descent=a.gnss_fault_in_descent,
                          params={k: float(v) for k, v in (kv.split("=", 1) for kv in a.param)})
    workdir = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="tland-flight-"))
    print(f"flight logs in {workdir}", file=sys.stderr)
    if in_private_netns() or spec.autopilot.startswith("sim-fc"):
        report = fly(spec, workdir)
    else:
        report = fly_isolated(spec, workdir)
    if a.report:
        Path(a.report).write_text(clikit.dumps(report, indent=1))
    print(summary_line(report), file=sys.stderr)
    out.emit(report)
    return 0 if report.get("landed") else 1


def gnss_fault_fields(autopilot: str, gnss: str, *, external_nav: bool = True) -> dict[str, object]:
    """A GNSS-fault flight's FlightSpec fields on a real autopilot (the paper's case): take-off on
    GNSS to 14 m, the fault (``denied`` or ``offset``) at 13 m on the climb, and, with
    ``external_nav``, the autopilot set up for tland's external navigation (onboard/README.md's
    GNSS-denied table) and fed it by ``--vision-position``."""
    if gnss not in ("denied", "offset"):
        raise ValueError(f"gnss must be denied or offset for a GNSS-fault flight, got {gnss!r}")
    if autopilot == "px4-sitl":
        from sim.sitl.px4 import gnss_denied_params
    elif autopilot == "arducopter-sitl":
        from sim.sitl.arducopter import gnss_denied_params
    else:
        raise ValueError(f"GNSS faults are flown on arducopter-sitl and px4-sitl, not {autopilot!r}")
    return {"autopilot": autopilot, "takeoff_height_m": GNSS_FAULT_TAKEOFF_M, "gnss": gnss,
            "gnss_fault_at_m": GNSS_FAULT_AT_M, "params": gnss_denied_params() if external_nav else {},
            "onboard_args": ("--vision-position",) if external_nav else ()}


def matrix_specs(autopilots: list[str]) -> list[FlightSpec]:
    """The landing flights of tests/sitl/ (test_flights.py, test_px4_flights.py, test_gnss_denied.py),
    for one table: per autopilot and flying mode, calm from the pad, from 3.35 m off it (in 3 m/s
    wind where the simulator has wind: not PX4 1.15 SIH), and on the real autopilots GNSS switched
    off and GNSS 20 m wrong from 13 m on the climb, with the autopilot set up for tland's external
    navigation (``--vision-position``)."""
    out = []
    for ap in autopilots:
        wind = 0.0 if ap == "px4-sitl" else 3.0
        for mode in ("own", "autopilot"):
            out.append(FlightSpec(autopilot=ap, mode=mode))
            out.append(FlightSpec(autopilot=ap, mode=mode, wind_mps=wind, wind_from_deg=60.0, start_north_east_m=OFF_PAD_START_M,
                                  takeoff_height_m=12.0,
                                  onboard_args=("--search-height", f"{off_pad_search_height_m(ap):g}")))
        if ap not in ("arducopter-sitl", "px4-sitl"):
            continue
        for gnss in ("denied", "offset"):
            for mode in ("own", "autopilot"):
                out.append(FlightSpec(mode=mode, **gnss_fault_fields(ap, gnss)))
    return out


def matrix_main(argv: list[str] | None = None) -> int:
    """``tland experiment sitl-flights``: the landing flights on each autopilot, one table."""
    p = clikit.parser("tland experiment sitl-flights", matrix_main.__doc__)
    p.add_argument("--autopilot", action="append", choices=BACKENDS,
                   help="an autopilot to fly against, repeatable (default: arducopter-sitl and sim-fc-ardupilot)")
    p.add_argument("--out", type=Path, default=clikit.default_out("experiments", "sitl-flights"), metavar="DIR",
                   help="folder for the logs and reports, printed at start")
    clikit.add_json(p, "the reports of every flight")
    a = p.parse_args(argv)
    clikit.announce(p.prog, "flight logs and reports", a.out)
    with clikit.JsonOutput(a.json) as json_out:
        return _matrix_body(a, json_out)


def _matrix_body(a: argparse.Namespace, json_out: clikit.JsonOutput) -> int:
    out = Path(a.out)
    reports = []
    specs = matrix_specs(a.autopilot or ["arducopter-sitl", "sim-fc-ardupilot"])
    for i, spec in enumerate(specs):
        print(f"[{i + 1}/{len(specs)}] {spec.autopilot} {spec.mode} GNSS {spec.gnss} wind {spec.wind_mps:g} m/s ...",
              file=sys.stderr, flush=True)
        try:
            r = fly(spec, out / f"flight{i}") if in_private_netns() or spec.autopilot.startswith("sim-fc") else \
                fly_isolated(spec, out / f"flight{i}")
        except RuntimeError as exc:  # a flight that could not run is a row of the table, not the end
            r = {"spec": asdict(spec), "landed": False, "outcome": f"not flown: {str(exc).splitlines()[0]}",
                 "reason": str(exc), "wall_s": 0.0}
            print(f"   not flown: {exc}", file=sys.stderr, flush=True)
        reports.append(r)
        print("   " + summary_line(r), file=sys.stderr, flush=True)
    rows = ["| autopilot | mode | GNSS | wind [m/s] | start [m] | landed | touchdown error [cm] | landing [s] "
            "| max excursion after GNSS fault [m] | max descent [m/s] | frame->LANDING_TARGET p50/p99 [ms] "
            "| frame->setpoint p50/p99 [ms] |", "|" + "---|" * 12]
    for r in reports:
        s = r["spec"]
        lat = r.get("latency") or {}

        def ms(k):
            v = lat.get(k)
            return f"{v:.1f}" if isinstance(v, (int, float)) and v == v else "-"

        err = r.get("touchdown_error_m")
        exc = r.get("max_excursion_after_gnss_fault_m")
        rows.append(f"| {s['autopilot']} | {s['mode']} | {s.get('gnss', 'on')} | {s['wind_mps']:g} | "
                    f"{math.hypot(*s['start_north_east_m']):.1f} | "
                    f"{'yes' if r['landed'] else 'no: ' + str(r['outcome'])} | {'%.1f' % (100 * err) if err is not None else '-'} | "
                    f"{r.get('landing_s') or '-'} | {'%.2f' % exc if exc is not None else '-'} | {r.get('max_descent_mps') or '-'} | "
                    f"{ms('frame_to_landing_target_p50_ms')}/{ms('frame_to_landing_target_p99_ms')} | "
                    f"{ms('frame_to_setpoint_p50_ms')}/{ms('frame_to_setpoint_p99_ms')} |")
    print("\n".join(rows), file=sys.stderr if a.json else sys.stdout)
    json_out.emit({"flights": reports})
    return 0 if all(r["landed"] for r in reports) else 1


if __name__ == "__main__":
    raise SystemExit(main())
