"""``tland onboard check`` against a scripted autopilot on a real UDP socket (the real ones: tests/sitl)."""

from __future__ import annotations

import json
import socket
import struct
import threading
import time

import pytest

from onboard import check
from onboard.autopilot_setup import RULES, Need, Profile, Status, evaluate_all, select
from onboard.link._mav import mavlink, mavutil
from onboard.link.modes import Autopilot
from onboard.link.params import decode_value

# what a vehicle set up for tland answers (own mode and autopilot mode, --radar mavlink)
PX4_READY = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5, "COM_RC_IN_MODE": 4, "MAV_1_MODE": 2, "PLD_BTOUT": 5.0,
             "PLD_HACC_RAD": 0.2, "PLD_SRCH_ALT": 10.0, "PLD_SRCH_TOUT": 10.0, "PLD_MAX_SRCH": 3,
             "EKF2_EV_CTRL": 15, "EKF2_HGT_REF": 1, "EKF2_GPS_CTRL": 7, "EKF2_RNG_CTRL": 1,
             "EKF2_NOAID_TOUT": 5000000}  # PX4's default dead-reckoning limit, 5 s
PX4_INT = {"COM_OBL_RC_ACT", "COM_RC_IN_MODE", "MAV_1_MODE", "PLD_MAX_SRCH", "EKF2_EV_CTRL", "EKF2_HGT_REF",
           "EKF2_GPS_CTRL", "EKF2_RNG_CTRL", "EKF2_NOAID_TOUT"}
AP_READY = {"GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0, "RNGFND1_TYPE": 100, "RNGFND1_ORIENT": 25,
            "RNGFND1_MIN_CM": 20, "RNGFND1_MAX_CM": 4000, "PLND_ENABLED": 1, "PLND_TYPE": 1, "PLND_EST_TYPE": 1,
            "PLND_ORIENT": 25, "SERIAL2_PROTOCOL": 2}


class FakeAutopilot:
    """Answers PARAM_REQUEST_READ from ``params`` (PX4 integers bytewise, as PX4 does), starts a message
    stream on SET_MESSAGE_INTERVAL, sends AUTOPILOT_VERSION on request; silent for unknown names."""

    def __init__(self, autopilot: int, params: dict[str, float], int_params: set[str] = frozenset(),
                 distance_orientation: int = 25, heartbeat: bool = True) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1, source_component=1)
        self.autopilot, self.params, self.int_params = autopilot, params, int_params
        self.distance_orientation = distance_orientation
        self.heartbeat = heartbeat
        self.streams: set[int] = set()
        self.requests: list[str] = []
        self.written = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def _value(self, name: str) -> tuple[float, int]:
        v = self.params[name]
        if name in self.int_params and self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
            return struct.unpack("<f", struct.pack("<i", int(v)))[0], mavlink.MAV_PARAM_TYPE_INT32
        return float(v), (mavlink.MAV_PARAM_TYPE_REAL32 if isinstance(v, float) else mavlink.MAV_PARAM_TYPE_INT8)

    def _loop(self) -> None:
        peer = False
        next_send = 0.0
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.01)
            if m is not None:
                peer = True
                t = m.get_type()
                if t == "PARAM_REQUEST_READ":
                    name = m.param_id
                    self.requests.append(name)
                    if name in self.params:
                        v, ty = self._value(name)
                        self.conn.mav.param_value_send(name.encode(), v, ty, len(self.params), 0)
                elif t == "PARAM_SET":
                    self.written += 1
                elif t == "COMMAND_LONG":
                    if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                        self.streams.add(int(m.param1))
                    elif m.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == 148:
                        self.conn.mav.autopilot_version_send(0, (1 << 24) | (15 << 16) | (4 << 8), 0, 0, 0,
                                                             b"\0" * 8, b"\0" * 8, b"\0" * 8, 0, 0, 0)
                    self.conn.mav.command_ack_send(m.command, mavlink.MAV_RESULT_ACCEPTED)
            if peer and time.monotonic() >= next_send:
                next_send = time.monotonic() + 0.05
                if self.heartbeat:
                    self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.autopilot, 0, 0, mavlink.MAV_STATE_STANDBY)
                if 30 in self.streams:
                    self.conn.mav.attitude_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                if 132 in self.streams:
                    self.conn.mav.distance_sensor_send(0, 10, 4000, 150, 0, 0, self.distance_orientation, 0)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
        self.conn.close()


@pytest.fixture
def fake(request):
    made = []

    def make(*args, **kw):
        f = FakeAutopilot(*args, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def row(out: str, name: str) -> list[str]:
    """The table row of one parameter, split into its columns (two spaces or more apart)."""
    import re

    (line,) = [ln for ln in out.splitlines() if ln.startswith(name + " ")]
    return re.split(r"\s{2,}", line.strip())


def run(capsys, *argv):
    rc = check.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_px4_integers_are_decoded_from_their_bytes():
    as_float = struct.unpack("<f", struct.pack("<i", 4))[0]
    assert as_float < 1e-40  # what PX4 puts in PARAM_VALUE for COM_RC_IN_MODE = 4
    assert decode_value(as_float, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == 4
    assert decode_value(4.0, mavlink.MAV_PARAM_TYPE_INT32, bytewise=False) == 4  # ArduPilot's cast
    assert decode_value(0.2, mavlink.MAV_PARAM_TYPE_REAL32, bytewise=True) == pytest.approx(0.2)


def test_px4_own_mode_ready_exits_0_and_prints_the_table(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_PX4, PX4_READY, PX4_INT)
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--mode", "own", "--timeout", "5")
    assert rc == 0, out
    assert "PX4 1.15.4" in out and "ready for tland" in out
    assert row(out, "COM_OBL_RC_ACT")[1:4] == ["5 (Hold)", "5 (Hold) or 4 (Land)", "OK"]
    assert row(out, "COM_RC_IN_MODE")[1:4] == ["4 (stick input disabled)", "-", "INFO"]
    assert "stream ATTITUDE: OK" in out and "stream DISTANCE_SENSOR: OK" in out
    assert ap.written == 0  # read-only


def test_px4_default_offboard_loss_action_must_be_set(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_PX4, {**PX4_READY, "COM_OBL_RC_ACT": 0}, PX4_INT)
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--timeout", "5")
    assert rc == 1
    assert row(out, "COM_OBL_RC_ACT")[1:4] == ["0 (Position)", "5 (Hold) or 4 (Land)", "SET"]
    assert "param set COM_OBL_RC_ACT 5" in out and "NOT ready for tland" in out


def test_px4_gnss_denied_json_lists_what_to_set(fake, capsys):
    # GNSS fusion of position and height but not velocity (3): neither GNSS while it lasts (7) nor none (0)
    ap = fake(mavlink.MAV_AUTOPILOT_PX4, {**PX4_READY, "EKF2_GPS_CTRL": 3}, PX4_INT)
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--mode", "autopilot", "--gnss-denied", "--json", "--timeout", "5")
    assert rc == 1
    rep = json.loads(out)  # one JSON object
    assert rep["autopilot"] == "px4" and rep["mode"] == "autopilot" and rep["gnss_denied"] is True
    status = {p["name"]: p["status"] for p in rep["params"]}
    assert status["EKF2_EV_CTRL"] == "OK"           # 15 has bit 0 (horizontal position)
    assert status["EKF2_GPS_CTRL"] == "SET" and status["EKF2_HGT_REF"] == "SET"
    assert status["PLD_HACC_RAD"] == "OK" and "COM_OBL_RC_ACT" not in status  # own-mode only
    assert status["EKF2_NOAID_TOUT"] == "SET"  # 5 s: EKF2 gave up its position 4 s into a vision gap
    assert rep["to_set"] == {"EKF2_HGT_REF": 2, "EKF2_GPS_CTRL": 7, "EKF2_NOAID_TOUT": 10000000}


def test_ardupilot_autopilot_mode_with_precland_off_and_4_6_names_absent(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, {**AP_READY, "PLND_ENABLED": 0})
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--mode", "autopilot", "--timeout", "5", "--param-timeout", "0.3")
    assert rc == 1
    assert row(out, "PLND_ENABLED")[1:4] == ["0 (disabled)", "1 (enabled)", "SET"] and "param set PLND_ENABLED 1" in out
    assert row(out, "RNGFND1_MAX")[1:4] == ["(absent)", ">= 20 m", "N/A"]  # 4.6's name, not on 4.5: not a failure
    assert "missing on this autopilot" not in out


def test_a_needed_parameter_the_autopilot_lacks_is_missing(fake, capsys):
    params = {k: v for k, v in AP_READY.items() if k != "PLND_TYPE"}
    ap = fake(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, params)
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--mode", "autopilot", "--timeout", "5", "--param-timeout", "0.3")
    assert rc == 1
    assert "missing on this autopilot: PLND_TYPE" in out
    assert ap.requests.count("PLND_TYPE") == 3  # asked again on every retry


def test_rangefinder_facing_the_wrong_way_fails_the_stream_check(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, AP_READY, distance_orientation=0)
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--mode", "own", "--timeout", "5", "--param-timeout", "0.3")
    assert rc == 1
    assert "stream DISTANCE_SENSOR: FAIL (DISTANCE_SENSOR comes with orientation 0, not 25 (down))" in out


def test_own_radar_skips_the_rangefinder(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, {"GUID_TIMEOUT": 3.0, "FS_GCS_ENABLE": 0, "SERIAL2_PROTOCOL": 2})
    rc, out, _ = run(capsys, "--mavlink", ap.url, "--radar", "/dev/ttyACM1", "--timeout", "5")
    assert rc == 0, out
    assert "RNGFND1" not in out and "DISTANCE_SENSOR" not in out


def test_no_heartbeat_is_an_error_within_the_timeout(fake, capsys):
    ap = fake(mavlink.MAV_AUTOPILOT_PX4, PX4_READY, heartbeat=False)
    t0 = time.monotonic()
    rc, out, err = run(capsys, "--mavlink", ap.url, "--timeout", "1")
    assert rc == 1 and time.monotonic() - t0 < 5
    assert f"no HEARTBEAT from an autopilot on {ap.url} within 1 s" in err


def test_bad_url_is_bad_input(capsys):
    rc, _, err = run(capsys, "--mavlink", "udp://10.0.0.1:14540")
    assert rc == 2 and "udpin://10.0.0.1:14540 or udpout://10.0.0.1:14540" in err


# ---------------------------------------------------------------- the table itself
def test_every_rule_says_why_and_needs_a_value_it_would_set():
    for r in RULES:
        assert r.why
        if r.need is not None and r.set_to is not None:
            assert r.need.ok(r.set_to), f"{r.name}: suggests {r.set_to}, which does not meet {r.needed_text()}"


def test_rule_selection_per_mode_and_radar():
    own = {r.name for r in select(Autopilot.ARDUPILOT, {Profile.OWN}, radar_mavlink=False)}
    auto = {r.name for r in select(Autopilot.ARDUPILOT, {Profile.AUTOPILOT}, radar_mavlink=True)}
    assert "GUID_TIMEOUT" in own and "PLND_ENABLED" not in own and "RNGFND1_TYPE" not in own
    assert {"PLND_ENABLED", "PLND_TYPE", "PLND_EST_TYPE", "RNGFND1_TYPE"} <= auto and "GUID_TIMEOUT" not in auto
    px4_denied = {r.name for r in select(Autopilot.PX4, {Profile.OWN, Profile.GNSS_DENIED}, radar_mavlink=True)}
    assert {"COM_OF_LOSS_T", "EKF2_EV_CTRL", "EKF2_HGT_REF", "EKF2_GPS_CTRL", "EKF2_RNG_CTRL"} <= px4_denied


def test_needs_and_groups():
    assert Need(bits_set=1).ok(15) and not Need(bits_set=1).ok(14)
    assert Need(not_value=0).ok(100) and not Need(not_value=0).ok(0)
    rules = select(Autopilot.ARDUPILOT, {Profile.OWN}, radar_mavlink=True)
    results = {r.rule.name: r.status for r in evaluate_all(rules, {"RNGFND1_MAX": 40.0})}
    assert results["RNGFND1_MAX"] is Status.OK and results["RNGFND1_MAX_CM"] is Status.NA
    results = {r.rule.name: r.status for r in evaluate_all(rules, {})}
    assert results["RNGFND1_MAX"] is Status.MISSING and results["FS_GCS_ENABLE"] is Status.NA
