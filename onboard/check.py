"""``tland onboard check``: is this autopilot set up for tland? Read-only, nothing is armed or changed.

    tland onboard check --mavlink tcp:127.0.0.1:5762 --mode autopilot
    tland onboard check --mavlink udpin:0.0.0.0:14540 --mode own --gnss-denied --json

1. opens the MAVLink URL (the same forms as ``tland onboard --mavlink``) and waits for the
   autopilot's HEARTBEAT (``--timeout``), which says whether it is PX4 or ArduPilot;
2. asks its firmware version (AUTOPILOT_VERSION) and reads, one name at a time with timeouts
   (PARAM_REQUEST_READ), the parameters of :mod:`onboard.autopilot_setup` for that autopilot, mode,
   ``--gnss-denied`` and ``--radar``;
3. asks for ATTITUDE (and, with ``--radar mavlink``, DISTANCE_SENSOR) with
   MAV_CMD_SET_MESSAGE_INTERVAL and checks they come, as ``tland onboard`` will;
4. prints one row per parameter, ``NAME  current  needed  STATUS  why``, and the ``param set``
   lines for what must change (``--json``: one JSON object instead).

Exit code 0 when everything needed is as needed, 1 when something must be set, is missing or the
autopilot did not answer, 2 for bad input (a malformed URL, a missing serial device, a port in use). The only things sent besides requests are the
companion's HEARTBEAT and the two message intervals.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from collections.abc import Sequence
from dataclasses import dataclass

from onboard.autopilot_setup import ParamResult, Profile, Status, evaluate_all, fmt_value, select
from onboard.link.errors import LinkConnectError
from onboard.link.modes import Autopilot, autopilot_of
from onboard.link.params import read_params
from onboard.link.url import parse_url, probe_url
from onboard.mission.config import DEFAULT_MAVLINK_URL
from protocol import clikit

MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MSG_ATTITUDE = 30
MSG_DISTANCE_SENSOR = 132
MSG_AUTOPILOT_VERSION = 148
MAV_SENSOR_ROTATION_PITCH_270 = 25  # facing down
DEFAULT_STREAM_WAIT_S = 5.0
EXIT_OK, EXIT_NOT_READY, EXIT_BAD_INPUT = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tland onboard check", formatter_class=clikit.HelpFormatter,
        description=textwrap.fill(
            "Read the autopilot's parameters and say what to set for tland (read-only: nothing is armed, "
            "commanded or written). Exit code 0: ready; 1: something to set, or no answer; 2: bad input. "
            "See onboard/README.md for the set-up of each autopilot and mode.", 100),
        epilog="examples:\n"
               "  PX4 (its companion link sends to UDP 14540):\n"
               "    tland onboard check --mavlink udpin:0.0.0.0:14540 --mode autopilot\n"
               "  ArduCopter SITL (SERIAL1 on TCP 5762; SITL starts once 5760 is connected):\n"
               "    tland onboard check --mavlink tcp:127.0.0.1:5762 --mode own\n"
               "  a flight controller on USB, without GNSS:\n"
               "    tland onboard check --mavlink /dev/ttyACM0,57600 --gnss-denied")
    p.add_argument("--mavlink", default=DEFAULT_MAVLINK_URL, metavar="URL",
                   help="the autopilot's companion link, as for tland onboard --mavlink")
    p.add_argument("--mode", choices=[Profile.OWN.value, Profile.AUTOPILOT.value], default=Profile.OWN.value,
                   help="own: tland's guidance via OFFBOARD/GUIDED setpoints; autopilot: the autopilot's precision "
                        "landing on tland's LANDING_TARGET")
    p.add_argument("--gnss-denied", action="store_true",
                   help="also check the estimator set-up for flying on tland's VISION_POSITION_ESTIMATE instead of GNSS")
    p.add_argument("--radar", default="mavlink", metavar="mavlink|DEVICE",
                   help="as for tland onboard --radar: 'mavlink' checks the autopilot's downward rangefinder, a "
                        "device path means tland reads its own radar")
    p.add_argument("--timeout", type=clikit.positive_float, default=10.0, metavar="S",
                   help="seconds to wait for the autopilot's HEARTBEAT")
    p.add_argument("--param-timeout", type=clikit.positive_float, default=0.7, metavar="S",
                   help="seconds to wait for each round of parameter answers (3 rounds)")
    p.add_argument("--stream-timeout", type=clikit.positive_float, default=DEFAULT_STREAM_WAIT_S, metavar="S",
                   help="seconds for each requested message to arrive (PX4 SIH sends ATTITUDE only ~30 s after boot)")
    clikit.add_json(p, "the report (instead of the table)")
    return p


@dataclass(frozen=True)
class StreamResult:
    message: str
    ok: bool
    detail: str

    def as_dict(self) -> dict:
        return {"message": self.message, "ok": self.ok, "detail": self.detail}


@dataclass
class CheckReport:
    url: str
    mode: str
    gnss_denied: bool
    radar_mavlink: bool
    autopilot: Autopilot | None = None
    firmware: str | None = None
    system: tuple[int, int] | None = None
    params: list[ParamResult] | None = None
    streams: list[StreamResult] | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return (self.error is None and self.params is not None and not any(r.status.fails for r in self.params)
                and all(s.ok for s in self.streams or ()))

    def to_set(self) -> dict[str, float]:
        return {r.rule.name: r.rule.set_to for r in self.params or () if r.status.fails and r.rule.set_to is not None}

    def as_dict(self) -> dict:
        return {"ok": self.ok, "url": self.url, "mode": self.mode, "gnss_denied": self.gnss_denied,
                "radar": "mavlink" if self.radar_mavlink else "own",
                "autopilot": self.autopilot.value if self.autopilot else None, "firmware": self.firmware,
                "system": list(self.system) if self.system else None, "error": self.error,
                "params": [r.as_dict() for r in self.params or ()],
                "streams": [s.as_dict() for s in self.streams or ()], "to_set": self.to_set()}


def _wait_autopilot_heartbeat(conn, timeout_s: float):
    t_end = time.monotonic() + timeout_s
    next_hb = 0.0
    while time.monotonic() < t_end:
        now = time.monotonic()
        if now >= next_hb:  # our own heartbeat: a udpin listener is answered, a router learns us
            next_hb = now + 1.0
            _send_heartbeat(conn)
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.type in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER) or msg.autopilot == MAV_AUTOPILOT_INVALID:
            continue
        return msg
    return None


def _send_heartbeat(conn) -> None:
    try:
        conn.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 4)
    except OSError:
        pass  # a udpin listener has nobody to send to before the autopilot's first packet


def _firmware_version(conn, target: tuple[int, int], wait_s: float = 1.5) -> str | None:
    conn.mav.command_long_send(target[0], target[1], MAV_CMD_REQUEST_MESSAGE, 0, MSG_AUTOPILOT_VERSION,
                               0, 0, 0, 0, 0, 0)
    msg = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=wait_s)
    if msg is None or not msg.flight_sw_version:
        return None
    v = msg.flight_sw_version
    return f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"


def _check_stream(conn, target: tuple[int, int], msg_id: int, name: str, rate_hz: float, wait_s: float,
                  accept=lambda m: (True, "")) -> StreamResult:
    conn.mav.command_long_send(target[0], target[1], MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                               1e6 / rate_hz, 0, 0, 0, 0, 0)
    t0 = time.monotonic()
    last_detail = f"no {name} within {wait_s:g} s of asking for it at {rate_hz:g} Hz"
    while time.monotonic() - t0 < wait_s:
        m = conn.recv_match(type=name, blocking=True, timeout=0.2)
        if m is None:
            continue
        ok, why = accept(m)
        if ok:
            return StreamResult(name, True, f"arrives on request ({time.monotonic() - t0:.2f} s)")
        last_detail = why
    return StreamResult(name, False, last_detail)


def _distance_ok(m) -> tuple[bool, str]:
    if m.orientation != MAV_SENSOR_ROTATION_PITCH_270:
        return False, f"DISTANCE_SENSOR comes with orientation {m.orientation}, not 25 (down)"
    return True, ""


def run_check(url: str, *, mode: str, gnss_denied: bool, radar_mavlink: bool, timeout_s: float,
              param_timeout_s: float = 0.7, stream_timeout_s: float = DEFAULT_STREAM_WAIT_S) -> CheckReport:
    """Everything ``tland onboard check`` does, as a report (the URL must already be valid)."""
    from onboard.link._mav import mavutil

    rep = CheckReport(url=url, mode=mode, gnss_denied=gnss_denied, radar_mavlink=radar_mavlink)
    u = parse_url(url)
    probe_url(u)
    try:
        conn = mavutil.mavlink_connection(u.pymavlink, source_system=1, source_component=MAV_COMP_ID_ONBOARD_COMPUTER)
    except (OSError, ValueError) as exc:
        rep.error = f"cannot open MAVLink {url}: {exc}"
        return rep
    try:
        hb = _wait_autopilot_heartbeat(conn, timeout_s)
        if hb is None:
            rep.error = (f"no HEARTBEAT from an autopilot on {url} within {timeout_s:g} s (is it running, and is "
                         f"this its companion link?)")
            return rep
        rep.system = (hb.get_srcSystem(), hb.get_srcComponent())
        rep.autopilot = autopilot_of(hb.autopilot)
        if rep.autopilot is None:
            rep.error = f"the autopilot on {url} is neither PX4 nor ArduPilot (MAV_AUTOPILOT {hb.autopilot})"
            return rep
        rep.firmware = _firmware_version(conn, rep.system)
        profiles = {Profile(mode)} | ({Profile.GNSS_DENIED} if gnss_denied else set())
        rules = select(rep.autopilot, profiles, radar_mavlink=radar_mavlink)
        values = read_params(conn, [r.name for r in rules], target=rep.system,
                             bytewise=rep.autopilot is Autopilot.PX4, timeout_s=param_timeout_s)
        rep.params = evaluate_all(rules, values)
        rep.streams = [_check_stream(conn, rep.system, MSG_ATTITUDE, "ATTITUDE", 10.0, stream_timeout_s)]
        if radar_mavlink:
            rep.streams.append(_check_stream(conn, rep.system, MSG_DISTANCE_SENSOR, "DISTANCE_SENSOR", 10.0,
                                             stream_timeout_s, _distance_ok))
        return rep
    finally:
        conn.close()


def format_report(rep: CheckReport) -> str:
    name = {Autopilot.PX4: "PX4", Autopilot.ARDUPILOT: "ArduPilot"}.get(rep.autopilot, "?")
    head = (f"tland onboard check: {name}{' ' + rep.firmware if rep.firmware else ''} on {rep.url}"
            f"{f' (system {rep.system[0]})' if rep.system else ''}; mode {rep.mode}"
            f"{', GNSS-denied' if rep.gnss_denied else ''}, radar {'mavlink' if rep.radar_mavlink else 'own'}")
    if rep.error:
        return f"{head}\nerror: {rep.error}"
    rows = [("PARAMETER", "CURRENT", "NEEDED", "STATUS", "WHY")]
    for r in rep.params or ():
        current = fmt_value(r.value, r.rule.meanings) if r.value is not None else "(absent)"
        rows.append((r.rule.name, current, r.rule.needed_text(), r.status.value, r.rule.why))
    w = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = [head, ""]
    lines += ["  ".join(row[i].ljust(w[i]) for i in range(4)) + "  " + row[4] for row in rows]
    lines.append("")
    for s in rep.streams or ():
        lines.append(f"stream {s.message}: {'OK' if s.ok else 'FAIL'} ({s.detail})")
    missing = [r.rule.name for r in rep.params or () if r.status is Status.MISSING]
    if missing:
        lines.append(f"missing on this autopilot: {', '.join(missing)} (firmware without the feature, or "
                     f"another autopilot's name)")
    to_set = rep.to_set()
    unsettled = [r for r in rep.params or () if r.status is Status.SET and r.rule.set_to is None]
    if to_set or unsettled:
        lines.append("to set (e.g. MAVProxy or the PX4 shell: param set NAME VALUE; some need a reboot):")
        lines += [f"  param set {n} {v:g}" for n, v in to_set.items()]
        lines += [f"  {r.rule.name}: {r.rule.needed_text()} ({r.rule.why})" for r in unsettled]
    lines.append("ready for tland" if rep.ok else "NOT ready for tland")
    return "\n".join(lines)


def main(argv: Sequence[str]) -> int:
    parser = build_parser()
    a = parser.parse_args(list(argv))
    try:
        parse_url(a.mavlink)
    except LinkConnectError as exc:
        print(f"tland onboard check: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        rep = run_check(a.mavlink, mode=a.mode, gnss_denied=a.gnss_denied, radar_mavlink=a.radar == "mavlink",
                        timeout_s=a.timeout, param_timeout_s=a.param_timeout, stream_timeout_s=a.stream_timeout)
    except LinkConnectError as exc:  # the port is taken, the device is missing: found before anything is sent
        print(f"tland onboard check: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("tland onboard check: interrupted", file=sys.stderr)
        return 130
    if a.json:
        print(clikit.dumps(rep.as_dict()))
    else:
        print(format_report(rep))
    if rep.error:
        print(f"tland onboard check: {rep.error}", file=sys.stderr)
    return EXIT_OK if rep.ok else EXIT_NOT_READY
