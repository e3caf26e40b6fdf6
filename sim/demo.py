"""``tland demo`` (and ``make demo``): the whole system on simulated hardware, one command.

Separate processes on loopback, as on a real vehicle and pad:

    tland pad --sim      padfw-sim (the pad firmware on its Peltier plant model) + the pad service,
                         dashboard on HTTP, Zenoh on tcp/127.0.0.1:PORT; the plant runs --pad-time-scale
                         times faster so the warm-up takes seconds, not minutes
    tland sim-fc         the flight controller (PX4-like by default) flying the vehicle model, rendering
                         the thermal camera from the pad's true marker temperatures
    tland onboard        the landing system: handshake with the pad, takeoff to 15 m, hover, landing

Progress is printed as it happens (warm-up, handshake, takeoff, hover, landing, touchdown); the
end is a summary (touchdown error, largest horizontal deviation, phase durations, latency) and a
report directory with the logs, ``summary.json`` and plots. Ctrl-C stops every process cleanly;
if any part fails the demo stops everything and says which part and why.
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
                contrasts = [m.get("contrast_k") for m in st.get("markers", []) if m.get("contrast_k") is not None]
                ttr = st.get("time_to_ready_s")
                line = (f"  warm-up: pad {state}, contrast " + ", ".join(f"{c:+.1f}" for c in contrasts) + " K"
                        + (f", about {ttr:.0f} s to READY" if ttr else "")
                        + f", {st.get('total_power_w', 0.0):.1f} W")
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
                                   "--seed", str(a.seed), "--wind", a.wind, "--gust-std", f"{a.gust_std:g}",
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

    def _pad_status(self) -> dict | None:
        import httpx

        try:
            return httpx.get(f"{self.pad_http}/api/status", timeout=1.0).json()
        except (httpx.HTTPError, ValueError):
            return None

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
                    faces = [m.get("contrast_k") for m in st.get("markers", []) if m.get("contrast_k") is not None]
                    ttr = st.get("time_to_ready_s")
                    self.say(f"  warm-up: pad {st.get('state')}, contrast "
                             + ", ".join(f"{c:+.1f}" for c in faces) + " K"
                             + (f", ready in ~{ttr:.0f} s" if ttr else ""))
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
        return write_report(self.out, fc_events=fc.events, ob_events=ob.events, marks=self.marks, t0=self.t0,
                            speed=self.a.speed)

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
            print(f"logs in {self.out}", flush=True)
            return 1
        finally:
            for p in self.parts:
                p.expected_exit = True
            self.stop_all()


def _phase_durations(ob_events: list[dict]) -> dict[str, float]:
    """Simulated seconds spent in each phase (summed over visits), in order of first visit: the
    guidance's phases, and the autopilot's precision landing when it flies the landing."""
    marks = []
    for e in ob_events:
        if e["event"] == "phase":
            marks.append((e["t_s"], "hover (handover)" if e["to"] == "handover" else e["to"]))
        elif e["event"] == "landing_start" and e.get("mode") == "autopilot":
            marks.append((e["t_s"], "precision landing (autopilot)"))
    end = next((e["t_s"] for e in ob_events if e["event"] in ("ground_contact", "result")), None)
    out: dict[str, float] = {}
    for i, (t, name) in enumerate(marks):
        t_next = marks[i + 1][0] if i + 1 < len(marks) else end
        if t_next is None:
            continue
        out[name] = out.get(name, 0.0) + max(0.0, t_next - t)
    return out


def write_report(out: Path, *, fc_events: list[dict], ob_events: list[dict], marks: dict[str, float], t0: float,
                 speed: float) -> dict:
    """summary.json and plots (height, track, offset) from the truth log and the events."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = []
    truth = out / "truth.jsonl"
    if truth.exists():
        for line in truth.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                pass
    td = next((e for e in fc_events if e["event"] == "touchdown"), None)
    res = next((e for e in reversed(ob_events) if e["event"] == "result"), {})
    summary: dict = {"outcome": res.get("outcome"), "reason": res.get("reason"),
                     "touchdown_error_cm": 100 * td["error_m"] if td else None,
                     "touchdown_speed_mps": td["speed_mps"] if td else None,
                     "max_height_m": 0.0, "max_horizontal_deviation_cm": float("nan"),
                     "takeoff_max_deviation_cm": float("nan"), "landing_max_deviation_cm": float("nan"),
                     "phase_durations_s": {}, "latency": res.get("latency", {}), "speed": speed}
    if rows:
        t = np.array([r["t_s"] for r in rows])
        h = -np.array([r["z_m"] for r in rows])
        x = np.array([r["x_m"] for r in rows])
        y = np.array([r["y_m"] for r in rows])
        e = np.hypot(x, y)
        air = h > 0.25
        top = float(h.max())
        i_top = int(np.argmax(h > top - 0.3))
        i_top_end = int(len(h) - 1 - np.argmax((h > top - 0.3)[::-1]))
        summary["max_height_m"] = top
        if air.any():
            summary["max_horizontal_deviation_cm"] = 100 * float(e[air].max())
            summary["takeoff_max_deviation_cm"] = 100 * float(e[: i_top + 1][air[: i_top + 1]].max()) if air[: i_top + 1].any() else float("nan")
            land = air.copy()
            land[:i_top_end] = False
            summary["landing_max_deviation_cm"] = 100 * float(e[land].max()) if land.any() else float("nan")
        fig, ax = plt.subplots(3, 1, figsize=(9, 10))
        ax[0].plot(t, h, lw=1.2)
        ax[0].set_ylabel("height [m]")
        ax[0].set_title("tland demo: flight (truth from the simulator)")
        modes = [r["mode"] for r in rows]
        for i in range(1, len(modes)):
            if modes[i] != modes[i - 1]:
                ax[0].axvline(t[i], color="grey", lw=0.6, ls=":")
                ax[0].text(t[i], top * 1.02, modes[i], fontsize=7, rotation=90, va="bottom")
        ax[1].plot(t, 100 * e, lw=1.0)
        ax[1].set_ylabel("horizontal offset [cm]")
        ax[1].set_xlabel("simulated time [s]")
        ax[2].plot(100 * y, 100 * x, lw=0.8)
        if td:
            ax[2].plot(100 * td["y_m"], 100 * td["x_m"], "rx", ms=10, label=f"touchdown {100 * td['error_m']:.1f} cm")
            ax[2].legend(loc="upper right")
        ax[2].add_patch(plt.Rectangle((-50, -50), 100, 100, fill=False, color="k", lw=0.8))
        ax[2].plot(0, 0, "k+", ms=12)
        ax[2].set_aspect("equal")
        ax[2].set_xlabel("pad y (right) [cm]")
        ax[2].set_ylabel("pad x (north) [cm]")
        lim = max(60.0, 110 * float(e.max()) if len(e) else 60.0)
        ax[2].set_xlim(-lim, lim)
        ax[2].set_ylim(-lim, lim)
        fig.tight_layout()
        fig.savefig(out / "flight.png", dpi=110)
        plt.close(fig)
    durations = {}
    if "pad_up" in marks and "pad_ready" in marks:
        durations["pad warm-up (wall)"] = marks["pad_ready"] - marks["pad_up"]
    durations.update({f"{k}": v for k, v in _phase_durations(ob_events).items()})
    summary["phase_durations_s"] = durations
    summary["wall_s"] = time.monotonic() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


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
    print("\n================ tland demo: summary ================")
    td = s.get("touchdown_error_cm")
    print(f"  outcome                     {s.get('outcome')}")
    print(f"  touchdown error             {td:.1f} cm" if td is not None else "  touchdown error             (no touchdown)")
    print(f"  touchdown speed             {s['touchdown_speed_mps']:.2f} m/s" if s.get("touchdown_speed_mps") else "", end="")
    print(f"\n  largest horizontal deviation {s['max_horizontal_deviation_cm']:.1f} cm (takeoff {s['takeoff_max_deviation_cm']:.1f} cm, "
          f"landing {s['landing_max_deviation_cm']:.1f} cm)")
    print(f"  top height                  {s['max_height_m']:.2f} m")
    print("  phase durations (simulated seconds):")
    for name, dur in s["phase_durations_s"].items():
        print(f"    {name:<24s} {dur:7.1f}")
    lat = s.get("latency", {})
    if lat:
        print(f"  frame-to-setpoint latency   p50 {lat.get('frame_to_setpoint_p50_ms', float('nan')):.1f} ms, "
              f"p99 {lat.get('frame_to_setpoint_p99_ms', float('nan')):.1f} ms (wall)")
        print(f"  setpoint rate               {lat.get('setpoint_rate_sim_hz', float('nan')):.1f} Hz")
    print(f"  report                      {out}")
    print("=====================================================")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tland demo", description=__doc__.split("\n\n")[0] + " See the module docstring "
                                "for what runs. Ctrl-C stops everything cleanly.")
    p.add_argument("--autopilot", default="px4", metavar="px4|ardupilot|arducopter-sitl|PATH",
                   help="px4 / ardupilot: tland sim-fc behaving like that autopilot; arducopter-sitl: the real "
                        "ArduCopter SITL from ../shared/sitl (or $TLAND_SITL_DIR); PATH: an arducopter SITL binary")
    p.add_argument("--mode", choices=["own", "autopilot"], default="own", help="own guidance or the autopilot's precision landing")
    p.add_argument("--height", type=float, default=15.0, help="takeoff height in metres (default 15)")
    p.add_argument("--hover-s", type=float, default=5.0)
    p.add_argument("--speed", type=float, default=1.0, help="vehicle simulation speed factor (default: real time)")
    p.add_argument("--pad-time-scale", type=float, default=4.0, help="pad plant speed-up so the warm-up takes seconds")
    p.add_argument("--ambient-c", type=float, default=12.0)
    p.add_argument("--wind", default="1.0,0.5", help="mean wind north,east m/s")
    p.add_argument("--gust-std", type=float, default=0.3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--pad-id", default="pad-01")
    p.add_argument("--vehicle-id", default="uav-01")
    p.add_argument("--http", help="pad dashboard HOST:PORT (default: a free port on 127.0.0.1)")
    p.add_argument("--out", help="report directory (default out/demo-TIMESTAMP)")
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
    north, east = (float(v) for v in args.wind.split(","))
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
    args = build_parser().parse_args(argv)
    if args.autopilot not in ("px4", "ardupilot"):
        if args.autopilot != "arducopter-sitl" and not Path(args.autopilot).is_file():
            print(f"tland demo: --autopilot {args.autopilot!r} is none of px4, ardupilot, arducopter-sitl, "
                  "nor an arducopter binary", file=sys.stderr)
            return 2
        return run_on_sitl(args)
    demo = Demo(args)
    print(f"tland demo: report directory {demo.out}", flush=True)
    return demo.run()
