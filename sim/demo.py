"""``tland demo`` (and ``make demo``): the whole system on simulated hardware, one command.

Separate processes on loopback, as on a real vehicle and pad:

    tland pad --sim      padfw-sim (the pad firmware on its Peltier plant model) + the pad service,
                         dashboard on HTTP, Zenoh on tcp/127.0.0.1:PORT; the plant runs --pad-time-scale
                         times faster so the warm-up takes seconds, not minutes
    tland sim-fc         the flight controller (PX4-like by default) flying the vehicle model, rendering
                         the thermal camera from the pad's true marker temperatures
    tland onboard        the landing system: handshake with the pad, takeoff to 15 m, hover, landing

Progress is printed as it happens (warm-up, handshake, takeoff, hover, landing, touchdown); the
end is a summary (touchdown error, largest horizontal deviation, phase durations in simulated
seconds, wall-clock times apart, latency, the pad's markers by name) and a report directory,
named at the start, with the logs, the events, ``pad-status.jsonl`` (the pad's status, polled
every second), ``summary.json`` and ``report.html`` with its plots (:mod:`sim.report`). Every
option is checked before anything starts. Ctrl-C stops every process cleanly; if any part fails
the demo stops everything and says which part and why.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from sim.report import contrast_text, marker_names, num

REPO = Path(__file__).resolve().parents[1]
PAD_READY_RE = re.compile(r"^tland-pad ready http=(\S+) zenoh=(\S+) pad_id=(\S+)")


def _free_port(kind: int = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tland() -> list[str]:
    exe = Path(sys.executable).with_name("tland")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "tland"]


class DemoFailure(RuntimeError):
    pass


@dataclass
class Part:
    name: str
    proc: subprocess.Popen
    log_path: Path
    lines: list[str] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    expected_exit: bool = False

    def tail(self, n: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


class Demo:
    def __init__(self, args: argparse.Namespace) -> None:
        self.a = args
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.out = Path(args.out or (REPO / "out" / f"demo-{stamp}")).resolve()
        self.out.mkdir(parents=True, exist_ok=True)
        self.parts: list[Part] = []
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self.t0 = time.monotonic()
        self.marks: dict[str, float] = {}
        self.pad_http = ""
        self.pad_zenoh = ""
        self.pad_info: dict | None = None
        self.marker_names: dict[int, str] = {}
        self.pad_polls: list[dict] = []
        self._stop_polling = threading.Event()

    # ------------------------------------------------------------------ processes
    def say(self, text: str) -> None:
        print(f"[{time.monotonic() - self.t0:6.1f}s] {text}", flush=True)

    def start(self, name: str, cmd: list[str], events: bool = True) -> Part:
        log_path = self.out / f"{name}.log"
        log = open(log_path, "w")  # noqa: SIM115 - the child owns it
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True, cwd=str(self.out),
                                env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)
        log.close()
        part = Part(name, proc, log_path)
        self.parts.append(part)
        ev_file = open(self.out / f"{name}.events.jsonl", "w")  # noqa: SIM115

        def reader() -> None:
            for line in proc.stdout:
                with self._new:
                    part.lines.append(line.rstrip("\n"))
                    if events and line.startswith("{"):
                        try:
                            part.events.append(json.loads(line))
                            ev_file.write(line)
                            ev_file.flush()
                        except ValueError:
                            pass
                    self._new.notify_all()
            ev_file.close()
            with self._new:
                self._new.notify_all()

        threading.Thread(target=reader, name=f"{name}-out", daemon=True).start()
        return part

    def check_alive(self) -> None:
        for p in self.parts:
            rc = p.proc.poll()
            if rc is not None and not p.expected_exit:
                raise DemoFailure(f"{p.name} exited with code {rc}:\n{p.tail()}")

    def stop_all(self) -> None:
        self._stop_polling.set()
        for p in reversed(self.parts):
            if p.proc.poll() is None:
                try:
                    os.killpg(p.proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    continue
        deadline = time.monotonic() + 10.0
        for p in reversed(self.parts):
            try:
                p.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.proc.wait(5)

    # ------------------------------------------------------------------ steps
    def start_pad(self) -> None:
        a = self.a
        zport = _free_port()
        http = a.http or f"127.0.0.1:{_free_port()}"
        from sim.testing.fleet import make_fleet

        self.fleet = make_fleet(self.out / "fleet", pads=[a.pad_id], vehicles=[a.vehicle_id])
        self.say(f"generated a throw-away fleet (root, trust store, keys of {a.pad_id} and {a.vehicle_id}) in {self.fleet.dir}")
        self.say("starting the pad: padfw-sim (firmware on the plant model) + pad service")
        pad = self.start("pad", [*_tland(), "pad", "--sim", "--pad-id", a.pad_id, *self.fleet.args(a.pad_id),
                                 "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
                                 "--http", http, "--data-dir", str(self.out / "pad-data"), "--time-scale", f"{a.pad_time_scale:g}",
                                 "--ambient-c", f"{a.ambient_c:g}"], events=False)
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            for line in list(pad.lines):
                m = PAD_READY_RE.match(line)
                if m:
                    self.pad_http, self.pad_zenoh = m.group(1), m.group(2)
                    self.marks["pad_up"] = time.monotonic()
                    self.say(f"pad service up   dashboard: {self.pad_http}/   zenoh: {self.pad_zenoh}")
                    self._start_pad_polling()
                    return
            self.check_alive()
            time.sleep(0.1)
        raise DemoFailure(f"the pad service did not come up within 120 s:\n{pad.tail()}")

    def warm_up(self) -> None:
        """Show the pad warming its markers up to contrast (the plant runs --pad-time-scale x faster)."""
        self.say(f"warm-up: the pad heats its markers (plant time x{self.a.pad_time_scale:g})")
        deadline = time.monotonic() + 300.0
        off_since = None
        last = ""
        while time.monotonic() < deadline:
            self.check_alive()
            st = self._pad_status()
            if st:
                state = st.get("state")
                if state == "READY":
                    self.marks["pad_ready"] = time.monotonic()
                    self.say("warm-up done: pad READY, every marker at contrast")
                    return
                if state == "FAULT":
                    raise DemoFailure(f"the pad reports FAULT: {', '.join(st.get('faults') or st.get('reasons') or [])}")
                ttr = st.get("time_to_ready_s")
                line = (f"  warm-up: pad {state}, contrast {contrast_text(st, self.marker_names)}"
                        + (f", READY in about {num(ttr, 0)} s" if ttr and ttr >= 1.0 else ", READY in under 1 s" if ttr else "")
                        + f", {num(st.get('total_power_w', 0.0), 1)} W")
                if line != last:
                    self.say(line)
                    last = line
                if state == "OFF":
                    off_since = off_since or time.monotonic()
                    if time.monotonic() - off_since > 5.0:
                        self.say("  the pad heats only for a session: the vehicle's request will start it")
                        return
                else:
                    off_since = None
            time.sleep(1.0)
        raise DemoFailure("the pad did not become READY within 300 s")

    def start_vehicle(self) -> tuple[Part, Part]:
        a = self.a
        port = _free_port(socket.SOCK_DGRAM)
        self.say(f"starting the flight-controller simulator ({a.autopilot}-like) and the onboard system")
        fc = self.start("sim-fc", [*_tland(), "sim-fc", "--autopilot", a.autopilot, "--speed", f"{a.speed:g}",
                                   "--mavlink", f"udpin:127.0.0.1:{port}", "--pad-id", a.pad_id, "--vehicle-id", a.vehicle_id,
                                   "--zenoh-connect", self.pad_zenoh, "--truth-log", str(self.out / "truth.jsonl"),
                                   "--seed", str(a.seed), "--wind", f"{a.wind[0]:g},{a.wind[1]:g}", "--gust-std", f"{a.gust_std:g}",
                                   "--ffc-every-s", "30"])
        deadline = time.monotonic() + 60.0
        while not any(line.startswith("tland-sim-fc ready") for line in fc.lines):
            self.check_alive()
            if time.monotonic() > deadline:
                raise DemoFailure(f"sim-fc did not start:\n{fc.tail()}")
            time.sleep(0.05)
        ob = self.start("onboard", [*_tland(), "onboard", "--mavlink", f"udpout:127.0.0.1:{port}", "--pad", a.pad_id,
                                    "--vehicle-id", a.vehicle_id, "--camera", f"sim:{a.vehicle_id}", "--radar", "mavlink",
                                    "--zenoh-connect", self.pad_zenoh, *self.fleet.args(a.vehicle_id, "vehicle"),
                                    "--speed", f"{a.speed:g}",
                                    "--mode", a.mode, "--mission", "takeoff-land", "--takeoff-height", f"{a.height:g}", "--hover-s", f"{a.hover_s:g}",
                                    "--no-status-line"])
        return fc, ob

    def _pad_get(self, what: str) -> dict | None:
        import httpx

        try:
            return httpx.get(f"{self.pad_http}/api/{what}", timeout=1.0).json()
        except (httpx.HTTPError, ValueError):
            return None

    def _pad_status(self) -> dict | None:
        """The newest status the poller read (about once a second), else one read now."""
        with self._lock:
            if self.pad_polls and time.monotonic() - self.t0 - self.pad_polls[-1]["wall_s"] < 2.0:
                return self.pad_polls[-1]
        return self._pad_get("status")

    def _start_pad_polling(self) -> None:
        """Read the pad's info once and its status every second until the end, for the warm-up
        lines and the report's contrast and power plot (``pad-status.jsonl``)."""
        self.pad_info = self._pad_get("info")
        self.marker_names = marker_names((self.pad_info or {}).get("markers", []))
        if self.pad_info:
            (self.out / "pad-info.json").write_text(json.dumps(self.pad_info, indent=1))

        def poll() -> None:
            with open(self.out / "pad-status.jsonl", "w") as f:
                while True:
                    st = self._pad_get("status")
                    if st is not None:
                        st = {"wall_s": round(time.monotonic() - self.t0, 3), **st}
                        with self._lock:
                            self.pad_polls.append(st)
                        f.write(json.dumps(st) + "\n")
                        f.flush()
                    if self._stop_polling.wait(1.0):
                        return

        threading.Thread(target=poll, name="pad-status", daemon=True).start()

    def follow(self, fc: Part, ob: Part) -> None:
        """Print progress from the onboard's and the simulator's events until the onboard finishes."""
        seen_ob = seen_fc = 0
        last_warm = 0.0
        last_h_print = 0.0
        warming = False
        while True:
            with self._new:
                self._new.wait(0.5)
                new_ob, seen_ob = ob.events[seen_ob:], len(ob.events)
                new_fc, seen_fc = fc.events[seen_fc:], len(fc.events)
            for e in new_ob:
                self._on_onboard(e)
                if e["event"] == "pad_waiting":
                    warming = True
                elif e["event"] == "pad_ready":
                    warming = False
            for e in new_fc:
                self._on_fc(e)
            now = time.monotonic()
            if warming and now - last_warm > 2.0:
                last_warm = now
                st = self._pad_status()
                if st:
                    ttr = st.get("time_to_ready_s")
                    self.say(f"  warm-up: pad {st.get('state')}, contrast {contrast_text(st, self.marker_names)}"
                             + (f", READY in about {num(ttr, 0)} s" if ttr and ttr >= 1.0 else ""))
            if now - last_h_print > 3.0 and "takeoff" in self.marks and "touchdown" not in self.marks:
                last_h_print = now
                row = _last_truth(self.out / "truth.jsonl")
                if row:
                    self.say(f"  {row['mode']:<12s} height {-row['z_m']:5.1f} m   offset from the pad centre "
                             f"{100 * math.hypot(row['x_m'], row['y_m']):5.1f} cm")
            if ob.proc.poll() is not None:
                ob.expected_exit = True
                time.sleep(0.3)
                with self._new:
                    for e in ob.events[seen_ob:]:
                        self._on_onboard(e)
                return
            self.check_alive()

    def _on_onboard(self, e: dict) -> None:
        ev = e["event"]
        now = time.monotonic()
        if ev == "pad_info":
            self.say(f"handshake: pad {e['pad_id']} answered its info ({e['markers']} markers)")
        elif ev == "link" and e.get("state") == "up":
            self.say(f"MAVLink up: {e.get('autopilot')} in {e.get('mode')}")
        elif ev == "session":
            if e.get("granted"):
                self.marks.setdefault(f"session_{e['intent']}", now)
                self.say(f"handshake: {e['intent']} session {e['session_id']} granted (lease {e['lease_s']:.0f} s)")
            elif e.get("released"):
                self.say(f"session for {e['intent']} released")
            else:
                self.say(f"handshake: session REFUSED: {e.get('reason')}")
        elif ev == "pad_waiting":
            self.marks.setdefault("warmup_start", now)
            self.say(f"waiting for the pad: {e['reason']}")
        elif ev == "pad_ready":
            self.marks.setdefault("pad_ready", now)
            self.say("pad READY: markers at contrast")
        elif ev == "command":
            self.say(f"  flight controller: {e['command']} -> {e['result']}" + (f" ({e['detail']})" if e.get("detail") else ""))
            if e["command"] == "arm" and e["result"] == "accepted":
                self.marks.setdefault("takeoff", now)
        elif ev == "phase":
            self.say(f"phase {e['from']} -> {e['to']}: {e['reason']}")
        elif ev == "takeoff_done":
            self.marks.setdefault("top", now)
            self.say(f"takeoff complete at {e['height_m']:.1f} m")
        elif ev == "hover":
            self.say(f"hovering {e['seconds']:g} s")
        elif ev == "landing_start":
            self.marks.setdefault("landing", now)
            self.say(f"landing ({e['mode']} guidance)")
        elif ev == "ground_contact":
            self.marks.setdefault("ground", now)
        elif ev in ("error", "control_error", "camera_error"):
            self.say(f"onboard {ev}: {e.get('message')}")
        elif ev == "gate" and not e["ok"] and "landing" in self.marks:
            self.say(f"approach gate closed: {e['reason']}")

    def _on_fc(self, e: dict) -> None:
        if e["event"] == "touchdown":
            self.marks.setdefault("touchdown", time.monotonic())
            self.say(f"TOUCHDOWN {100 * e['error_m']:.1f} cm from the landing point at {e['speed_mps']:.2f} m/s")
        elif e["event"] == "mode":
            self.say(f"  autopilot: {e['mode']} {'armed' if e['armed'] else 'disarmed'}")

    # ------------------------------------------------------------------ report
    def report(self, fc: Part, ob: Part) -> dict:
        from sim.report import FlightLog, read_jsonl, write_report

        self._stop_polling.set()
        with self._lock:
            polls = list(self.pad_polls)
        log = FlightLog(truth=read_jsonl(self.out / "truth.jsonl"), ob_events=list(ob.events), fc_events=list(fc.events),
                        pad_status=polls, pad_info=self.pad_info, marks={k: v - self.t0 for k, v in self.marks.items()},
                        speed=self.a.speed, mode=self.a.mode, wall_s=time.monotonic() - self.t0)
        return write_report(self.out, log)

    def run(self) -> int:
        fc = ob = None
        try:
            self.start_pad()
            self.warm_up()
            fc, ob = self.start_vehicle()
            self.follow(fc, ob)
            res = [e for e in ob.events if e["event"] == "result"]
            outcome = res[-1] if res else {"outcome": "error", "reason": f"onboard exited {ob.proc.returncode}"}
            fc.expected_exit = True
            self.stop_all()
            summary = self.report(fc, ob)
            print_summary(summary, self.out)
            if outcome["outcome"] != "landed":
                print(f"\nDEMO FAILED: the onboard system ended with {outcome['outcome']}: {outcome.get('reason')}", flush=True)
                return 1
            return 0
        except KeyboardInterrupt:
            print("\ninterrupted: stopping every process ...", flush=True)
            for p in self.parts:
                p.expected_exit = True
            self.stop_all()
            print(f"stopped. logs in {self.out}", flush=True)
            return 130
        except DemoFailure as exc:
            print(f"\nDEMO FAILED: {exc}", flush=True)
            for p in self.parts:
                p.expected_exit = True
            self.stop_all()
            if fc is not None and ob is not None:  # the flight had started: what it got to, for the post-mortem
                self.report(fc, ob)
                print(f"report of the flight so far: {self.out / 'report.html'}", flush=True)
            print(f"logs in {self.out}", flush=True)
            return 1
        finally:
            for p in self.parts:
                p.expected_exit = True
            self.stop_all()


def _last_truth(path: Path) -> dict | None:
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 2000))
            lines = f.read().decode(errors="replace").splitlines()
        for line in reversed(lines):
            try:
                return json.loads(line)
            except ValueError:
                continue
    except OSError:
        return None
    return None


def print_summary(s: dict, out: Path) -> None:
    from sim.report import rows_text, summary_rows

    print("\n================ tland demo: summary ================")
    print(rows_text(summary_rows(s)))
    print(f"  report: {out / 'report.html'}")
    print("=====================================================", flush=True)


DESCRIPTION = """\
The whole system on simulated hardware, one command (make demo runs it with the defaults):
the pad (its firmware on the Peltier plant model, and the pad service with its dashboard), a
flight-controller simulator flying the vehicle model and rendering the thermal camera, and the
onboard landing system, as separate processes on loopback. It takes off from the pad, hovers and
lands on it, printing its progress, then a summary; the report directory (said first) holds the
logs, summary.json and report.html, one self-contained page with the plots. Every option is
checked before anything starts; Ctrl-C stops everything cleanly."""

AUTOPILOTS = ("px4", "ardupilot", "arducopter-sitl")
SPEED_MAX = 20.0
"""A bound for nonsense values, not a promise: on a shared 2-core machine (Dec 2026) 8x landed,
while at 10x and 20x the onboard fell behind the simulated clock and ended in failsafe ("no fix
within 10 s of lifting off")."""
HEIGHT_RANGE_M = (0.5, 100.0)  # the onboard's takeoff_height_m limits (onboard.mission.config)
PAD_TIME_SCALE_RANGE = (0.1, 1000.0)  # tland pad --time-scale
AMBIENT_RANGE_C = (-40.0, 60.0)  # tland pad --ambient-c


def _speed(text: str) -> float:
    from protocol.clikit import positive_float

    v = positive_float(text)
    if v > SPEED_MAX:
        raise argparse.ArgumentTypeError(f"must be at most {SPEED_MAX:g}, got {text}")
    return v


def _autopilot(text: str) -> str:
    if text in AUTOPILOTS or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(f"{text!r} is none of {', '.join(AUTOPILOTS)}, nor an arducopter binary")


def _host_port(text: str) -> str:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (port 1..65535), got {text!r}")
    return text


def _device_id(text: str) -> str:
    from protocol.keys import InvalidIdError, validate_id

    try:
        return validate_id(text)
    except InvalidIdError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _out_dir(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a directory")
    return path


def build_parser() -> argparse.ArgumentParser:
    from protocol import clikit

    p = clikit.parser("tland demo", DESCRIPTION)
    p.add_argument("--autopilot", type=_autopilot, default="px4", metavar="px4|ardupilot|arducopter-sitl|PATH",
                   help="px4 / ardupilot: tland sim-fc behaving like that autopilot; arducopter-sitl: the real "
                        "ArduCopter SITL from ../shared/sitl (or $TLAND_SITL_DIR); PATH: an arducopter SITL binary "
                        "(default: %(default)s)")
    p.add_argument("--mode", choices=["own", "autopilot"], default="own",
                   help="who flies the landing: tland's own guidance (velocity setpoints) or the autopilot's "
                        "precision landing (tland sends LANDING_TARGET) (default: %(default)s)")
    p.add_argument("--height", type=clikit.float_in(*HEIGHT_RANGE_M), default=15.0, metavar="M",
                   help="takeoff height [m], %g..%g (default: %%(default)g m)" % HEIGHT_RANGE_M)
    p.add_argument("--hover-s", type=clikit.nonneg_float, default=5.0, metavar="S",
                   help="hover at the top before landing [simulated s] (default: %(default)g s)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="X",
                   help=f"simulated seconds per wall second of the vehicle, flight controller and onboard, > 0 and at "
                        f"most {SPEED_MAX:g}; above a few times real time the processes may fall behind and the "
                        f"flight fail for lack of fixes (default: %(default)g, real time)")
    p.add_argument("--pad-time-scale", type=clikit.float_in(*PAD_TIME_SCALE_RANGE), default=4.0, metavar="X",
                   help="the pad plant's simulated seconds per wall second, so the warm-up takes seconds, %g..%g "
                        "(default: %%(default)g)" % PAD_TIME_SCALE_RANGE)
    p.add_argument("--ambient-c", type=clikit.float_in(*AMBIENT_RANGE_C), default=12.0, metavar="C",
                   help="air temperature of the pad's plant model [deg C], %g..%g (default: %%(default)g deg C)"
                        % AMBIENT_RANGE_C)
    p.add_argument("--wind", type=clikit.float_pair, default=(1.0, 0.5), metavar="N,E",
                   help="mean wind towards north, east [m/s] (default: 1,0.5 m/s)")
    p.add_argument("--gust-std", type=clikit.nonneg_float, default=0.3, metavar="MPS",
                   help="gust standard deviation [m/s] (default: %(default)g m/s)")
    p.add_argument("--seed", type=clikit.nonneg_int, default=1, help="seed of the simulator's random generators "
                   "(default: %(default)s)")
    p.add_argument("--pad-id", type=_device_id, default="pad-01", help="the pad's id (default: %(default)s)")
    p.add_argument("--vehicle-id", type=_device_id, default="uav-01", help="the vehicle's id (default: %(default)s)")
    p.add_argument("--http", type=_host_port, metavar="HOST:PORT",
                   help="pad dashboard address (default: a free port on 127.0.0.1)")
    p.add_argument("--out", type=_out_dir, metavar="DIR",
                   help="report directory: logs, events, summary.json, report.html and its plots "
                        "(default: out/demo-TIMESTAMP in the repository)")
    return p


def run_on_sitl(args: argparse.Namespace) -> int:
    """The demo's flight on the real ArduCopter SITL (:mod:`sim.sitl.flight`), in its own network
    namespace: the same pad, the same ``tland onboard``, the autopilot's own physics and controllers."""
    from sim.sitl.flight import FlightSpec, explain, fly_isolated, summary_line
    from sim.sitl.paths import ARDUCOPTER_ENV, SitlMissing, arducopter_binary

    if args.autopilot != "arducopter-sitl":
        os.environ[ARDUCOPTER_ENV] = str(Path(args.autopilot).resolve())
    try:
        exe = arducopter_binary()
    except SitlMissing as exc:
        print(f"tland demo: {exc}", file=sys.stderr)
        return 2
    north, east = args.wind
    spec = FlightSpec(autopilot="arducopter-sitl", mode=args.mode, takeoff_height_m=args.height, hover_s=args.hover_s,
                      wind_mps=math.hypot(north, east), wind_from_deg=math.degrees(math.atan2(-east, -north)) % 360.0,
                      speed=args.speed, timeout_s=max(300.0, 20.0 * args.height / args.speed + 200.0))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(args.out or (REPO / "out" / f"demo-sitl-{stamp}")).resolve()
    print(f"tland demo: ArduCopter SITL {exe}, mode {args.mode}, takeoff to {args.height:g} m; logs in {out}",
          flush=True)
    try:
        report = fly_isolated(spec, out)
    except RuntimeError as exc:
        print(f"\nDEMO FAILED: {exc}", flush=True)
        return 1
    (out / "summary.json").write_text(json.dumps(report, indent=1))
    print(explain(report), flush=True)
    print(summary_line(report), flush=True)
    return 0 if report.get("landed") else 1


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)  # exits 2 naming the option before anything starts
    if args.autopilot not in ("px4", "ardupilot"):
        return run_on_sitl(args)
    demo = Demo(args)
    print(f"tland demo: report directory {demo.out} (the page: {demo.out / 'report.html'})", flush=True)
    return demo.run()
