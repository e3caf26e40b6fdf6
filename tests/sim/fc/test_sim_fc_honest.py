"""``tland sim-fc`` behaves like the real autopilots where tland depends on it: each behaviour over
real UDP/MAVLink against a fresh sim-fc process (what the real ones do: ``sim/fc/autopilot.py``,
``sim/fc/streams.py``)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from onboard.link import Autopilot, CommandRejectedError, FlightMode, MavLink, ScaledClock, messages
from onboard.link._mav import mavlink, mavutil
from onboard.link.messages import companion_heartbeat

SPEED = 4.0
WALL_S = 1.0 / SPEED  # wall seconds per simulated second


class Raw:
    """A bare MAVLink peer: shows exactly what sim-fc sends."""

    def __init__(self, url: str) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=1, source_component=191)
        self.conn.mav.send(companion_heartbeat())

    def collect(self, sim_s: float) -> dict[str, list]:
        out: dict[str, list] = {}
        t_end = time.monotonic() + sim_s * WALL_S
        next_hb = 0.0
        while time.monotonic() < t_end:
            if time.monotonic() >= next_hb:
                self.conn.mav.send(companion_heartbeat())
                next_hb = time.monotonic() + WALL_S
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is not None and msg.get_type() != "BAD_DATA":
                out.setdefault(msg.get_type(), []).append(msg)
        return out

    def command(self, command: int, *params: float) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, command, 0, *p)
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            m = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05)
            if m is not None and m.command == command:
                return m.result
        return None

    def interval(self, name: str, hz: float) -> int | None:
        iv = 1e6 / hz if hz > 0 else hz  # -1 stop, 0 default
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), iv)

    def close(self) -> None:
        self.conn.close()


def rate_hz(msgs: list, time_field: str = "time_boot_ms", scale: float = 1e-3) -> float:
    """Rate in simulated seconds from the messages' own time stamps."""
    if len(msgs) < 3:
        return 0.0
    t = [getattr(m, time_field) * scale for m in msgs]
    return (len(t) - 1) / (t[-1] - t[0])


@pytest.fixture
def raw_fc(start_sim_fc):
    peers = []

    def start(flavour: str, *extra: str) -> Raw:
        fc = start_sim_fc("--autopilot", flavour, "--speed", str(SPEED), "--no-camera", *extra)
        r = Raw(fc.url)
        peers.append(r)
        return r

    yield start
    for r in peers:
        r.close()


@pytest.fixture
def fc_link(start_sim_fc):
    links = []

    def start(flavour: str, *extra: str, prearm_s: float = 1.0):
        fc = start_sim_fc("--autopilot", flavour, "--speed", str(SPEED), "--no-camera", "--prearm-s", str(prearm_s), *extra)
        clock = ScaledClock(SPEED)
        link = MavLink(fc.url, clock=clock).start()
        links.append(link)
        link.wait_heartbeat(10 * SPEED)
        return fc, link, clock

    yield start
    for lk in links:
        lk.close()


def height(link) -> float:
    lp = link.telemetry().local_position
    return -lp.position_ned_m[2] if lp is not None else math.nan


def fly_until(link, clock, pred, timeout_s, v=None):
    t_end = clock() + timeout_s
    while clock() < t_end:
        if v is not None:
            link.send_velocity_ned(v, yaw_rad=0.0)
        if pred():
            return True
        clock.sleep(0.05)
    return False


def ready(link, *, distance=False):
    link.request_streams(distance=distance)
    link.wait_streams(("ATTITUDE", "IMU", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE", "SYS_STATUS"), timeout_s=5.0)


# ---------------------------------------------------------------------- streams

def test_ardupilot_streams_nothing_but_heartbeat_until_asked(raw_fc):
    got = raw_fc("ardupilot").collect(4.0)
    assert set(got) <= {"HEARTBEAT", "STATUSTEXT"}, sorted(got)
    assert len(got["HEARTBEAT"]) >= 2


def test_ardupilot_sends_what_set_message_interval_asks_at_that_rate(raw_fc):
    r = raw_fc("ardupilot")
    r.collect(0.5)
    assert r.interval("ATTITUDE", 50) == mavlink.MAV_RESULT_ACCEPTED
    assert r.interval("RAW_IMU", 20) == mavlink.MAV_RESULT_ACCEPTED
    assert r.interval("EXTENDED_SYS_STATE", 5) == mavlink.MAV_RESULT_ACCEPTED
    assert r.interval("HIGHRES_IMU", 100) == mavlink.MAV_RESULT_DENIED  # ArduPilot never sends it
    got = r.collect(3.0)
    assert rate_hz(got["ATTITUDE"]) == pytest.approx(50, rel=0.1)
    assert rate_hz(got["RAW_IMU"], "time_usec", 1e-6) == pytest.approx(20, rel=0.1)
    assert len(got["EXTENDED_SYS_STATE"]) >= 10
    assert "HIGHRES_IMU" not in got and "LOCAL_POSITION_NED" not in got and "SYS_STATUS" not in got
    # -1 stops a message; 0 restores its default, which on ArduPilot's links is off
    assert r.interval("ATTITUDE", -1) == mavlink.MAV_RESULT_ACCEPTED
    assert r.interval("RAW_IMU", 0) == mavlink.MAV_RESULT_ACCEPTED
    r.collect(0.3)
    got = r.collect(2.0)
    assert "ATTITUDE" not in got and "RAW_IMU" not in got and "EXTENDED_SYS_STATE" in got


def test_ardupilot_request_data_stream_sets_its_groups(raw_fc):
    r = raw_fc("ardupilot")
    r.collect(0.5)
    r.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_RAW_SENSORS, 10, 1)
    r.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 25, 1)
    r.collect(0.3)
    got = r.collect(3.0)
    assert rate_hz(got["RAW_IMU"], "time_usec", 1e-6) == pytest.approx(10, rel=0.15)
    assert rate_hz(got["SCALED_IMU2"]) == pytest.approx(10, rel=0.15) and "SCALED_IMU3" in got
    assert rate_hz(got["ATTITUDE"]) == pytest.approx(25, rel=0.15)
    assert "EXTENDED_SYS_STATE" not in got and "SCALED_IMU" not in got  # in no group: only asked for by id
    r.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_RAW_SENSORS, 0, 0)
    r.collect(0.3)
    assert "RAW_IMU" not in r.collect(1.5)


def test_ardupilot_imu_is_raw_imu_in_mg_and_a_zero_third_imu(raw_fc):
    r = raw_fc("ardupilot")
    r.collect(0.5)
    for name in ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        assert r.interval(name, 20) == mavlink.MAV_RESULT_ACCEPTED
    got = r.collect(1.5)
    zacc = np.median([m.zacc for m in got["RAW_IMU"]])
    assert zacc == pytest.approx(-1000, abs=30)  # mG at rest, like ArduCopter SITL (-1001)
    assert np.median([m.zacc for m in got["SCALED_IMU2"]]) == pytest.approx(-1000, abs=30)
    assert all(m.xacc == m.yacc == m.zacc == 0 for m in got["SCALED_IMU3"])


def test_px4_streams_its_default_set_and_attitude_only_when_asked(raw_fc):
    r = raw_fc("px4")
    got = r.collect(3.0)
    assert {"HIGHRES_IMU", "LOCAL_POSITION_NED", "DISTANCE_SENSOR", "EXTENDED_SYS_STATE", "SYS_STATUS",
            "HOME_POSITION", "TIMESYNC"} <= set(got)
    assert "ATTITUDE" not in got and "RAW_IMU" not in got
    assert rate_hz(got["HIGHRES_IMU"], "time_usec", 1e-6) == pytest.approx(50, rel=0.1)
    assert r.interval("ATTITUDE", 50) == mavlink.MAV_RESULT_ACCEPTED
    assert r.interval("HIGHRES_IMU", 100) == mavlink.MAV_RESULT_ACCEPTED
    got = r.collect(2.0)
    assert rate_hz(got["ATTITUDE"]) == pytest.approx(50, rel=0.1)
    assert rate_hz(got["HIGHRES_IMU"], "time_usec", 1e-6) == pytest.approx(100, rel=0.1)


def test_px4_attitude_comes_only_once_its_estimator_is_up(raw_fc):
    """PX4 SIH accepted ATTITUDE at 2 s and sent it from 31 s, 1 s before the pre-arm bit (measured)."""
    r = raw_fc("px4", "--prearm-s", "4")
    assert r.interval("ATTITUDE", 20) == mavlink.MAV_RESULT_ACCEPTED
    early = r.collect(1.5)
    assert "ATTITUDE" not in early and "HIGHRES_IMU" in early
    late = r.collect(3.0)
    assert late["ATTITUDE"][0].time_boot_ms >= 2900
    prearm = [bool(m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK) for m in late["SYS_STATUS"]]
    assert not prearm[0] and prearm[-1]
    assert not any(m.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK for m in late["SYS_STATUS"])


def test_link_against_each_flavour_takes_the_imu_it_really_sends(fc_link):
    for flavour, source in (("ardupilot", "RAW_IMU"), ("px4", "HIGHRES_IMU")):
        _, link, _ = fc_link(flavour)
        samples = []
        link.add_imu_listener(samples.append)
        out = link.request_streams(distance=True)
        assert all(st.accepted for st in out.values()), out
        link.wait_streams(("ATTITUDE", "IMU", "DISTANCE_SENSOR", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                           "EXTENDED_SYS_STATE", "SYS_STATUS", "HOME_POSITION"), timeout_s=5.0)
        assert link.imu_source == source
        assert samples and {s.source for s in samples} == {source}
        assert np.median([s.accel_b_mps2[2] for s in samples]) == pytest.approx(-9.81, abs=0.3)


# ---------------------------------------------------------------------- arming

def test_px4_refuses_arming_until_its_prearm_checks_pass(fc_link):
    _, link, clock = fc_link("px4", prearm_s=4.0)
    ready(link)
    assert link.telemetry().sys_status.prearm_ok is False
    with pytest.raises(CommandRejectedError, match="TEMPORARILY_REJECTED"):
        link.arm()
    # PX4's reason is 51 characters: two STATUSTEXT chunks, joined by the link
    reason = "Arming denied: Resolve system health failures first"
    assert fly_until(link, clock, lambda: reason in texts(link), 1.0)
    link.wait_armable(timeout_s=10.0, stable_s=0.5)
    link.arm()
    assert link.wait_for(lambda tel: tel.armed, 3.0).armed


def test_ardupilot_refuses_arming_with_failed_and_its_prearm_reason(fc_link):
    _, link, clock = fc_link("ardupilot", prearm_s=4.0)
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    with pytest.raises(CommandRejectedError, match="MAV_RESULT_FAILED"):
        link.arm()
    assert fly_until(link, clock, lambda: "Arm: Need Position Estimate" in texts(link), 1.0)
    link.wait_armable(timeout_s=10.0, stable_s=0.5)
    link.arm()


# ---------------------------------------------------------------------- ArduPilot GUIDED takeoff, disarm

def test_ardupilot_zero_setpoints_during_a_guided_takeoff_keep_it_down_and_it_disarms_itself(fc_link):
    fc, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    link.arm()
    t0 = clock()
    link.takeoff(1.0)
    link.wait_for(lambda tel: tel.armed, 2.0)  # the HEARTBEAT that says so
    h0 = max_h = height(link)

    def disarmed():
        nonlocal max_h
        max_h = max(max_h, height(link))
        return not link.telemetry().armed

    assert fly_until(link, clock, disarmed, 15.0, v=(0.0, 0.0, 0.0))
    assert max_h - h0 < 0.05  # the setpoint ended the takeoff before it lifted off
    assert 9.0 < clock() - t0 < 13.0  # DISARM_DELAY 10 s
    assert any("takeoff ended by SET_POSITION_TARGET_LOCAL_NED" in e.get("message", "") for e in fc.events)


def test_ardupilot_guided_takeoff_without_setpoints_reaches_its_height(fc_link):
    _, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    link.arm()
    link.takeoff(2.0)
    assert fly_until(link, clock, lambda: link.telemetry().landed.name == "TAKEOFF", 5.0)  # after 3 s arming delay + spool-up
    assert fly_until(link, clock, lambda: height(link) > 1.9, 10.0)
    assert fly_until(link, clock, lambda: link.telemetry().landed.name == "IN_AIR", 3.0)


def test_ardupilot_disarm_is_refused_until_its_land_detector_confirms_the_landing(fc_link):
    _, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    h_ground = height(link)
    link.arm()
    link.takeoff(2.0)
    assert fly_until(link, clock, lambda: height(link) > h_ground + 1.9, 10.0)
    with pytest.raises(CommandRejectedError, match="MAV_RESULT_FAILED"):
        link.disarm()
    # own landing at 0.5 m/s; the last setpoint carries it down (GUID_TIMEOUT 3 s) while the disarms go out
    assert fly_until(link, clock, lambda: height(link) < h_ground + 0.25, 15.0, v=(0.0, 0.0, 0.5))
    t0 = clock()
    out = link.disarm_when_landed(timeout_s=10.0, retry_s=0.2)
    assert not out.by_autopilot and out.results[0] == "MAV_RESULT_FAILED" and out.results[-1] == "MAV_RESULT_ACCEPTED"
    assert clock() - t0 >= 1.0  # to touchdown, then the land detector's second on the ground
    link.wait_for(lambda tel: not tel.armed, 3.0)
    assert link.wait_landed(timeout_s=3.0).landed.name == "ON_GROUND"


def test_ardupilot_land_disarms_by_itself_and_reports_the_landing(fc_link):
    _, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    link.arm()
    link.takeoff(1.5)
    assert fly_until(link, clock, lambda: height(link) > 1.4, 10.0)
    link.set_mode(FlightMode.LAND)
    assert fly_until(link, clock, lambda: link.telemetry().landed.name == "LANDING", 2.0)
    tel = link.wait_landed(timeout_s=20.0)
    assert tel.landed.name == "ON_GROUND"
    out = link.disarm_when_landed(timeout_s=5.0)  # LAND disarmed it at ON_GROUND: nothing to refuse any more
    assert "MAV_RESULT_FAILED" not in out.results
    assert link.wait_for(lambda tel: not tel.armed, 2.0)
    assert "Disarming motors" in texts(link)


# ---------------------------------------------------------------------- precision landing

def send_targets(link, clock, seconds, hz=10.0, *, frame=mavlink.MAV_FRAME_BODY_FRD):
    """LANDING_TARGET 0.3 m ahead of the vehicle on the ground, in ArduPilot's (BODY_FRD) or PX4's
    (LOCAL_NED) form, whichever autopilot is on the other end."""
    t_end = clock() + seconds
    while clock() < t_end:
        h = max(height(link), 0.3)
        usec = link.autopilot_usec(clock())
        if frame == mavlink.MAV_FRAME_BODY_FRD:
            msg = messages.landing_target(Autopilot.ARDUPILOT, time_usec=usec, target_rel_body_frd_m=(0.3, 0.0, h))
        else:
            msg = messages.landing_target(Autopilot.PX4, time_usec=usec, target_local_ned_m=(0.3, 0.0, 0.0))
        link._send(msg)
        clock.sleep(1.0 / hz)


def texts(link) -> list[str]:
    return [t.text for t in link.statustexts()]


def test_ardupilot_precision_landing_reports_its_target_like_arducopter(fc_link):
    _, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    link.arm()
    link.takeoff(6.0)
    assert fly_until(link, clock, lambda: height(link) > 5.9, 15.0)
    send_targets(link, clock, 0.5, frame=mavlink.MAV_FRAME_LOCAL_NED)  # ArduPilot cannot use it
    assert fly_until(link, clock, lambda: "Plnd: Frame not supported" in texts(link), 1.0)
    link.set_mode(FlightMode.LAND)
    send_targets(link, clock, 3.0)
    clock.sleep(0.3)
    t = texts(link)
    assert "PrecLand: Failsafe Measures" in t  # LAND entered with no target acquired
    assert t.index("PrecLand: Target Found") < t.index("PrecLand: Init Complete")
    assert fly_until(link, clock, lambda: "PrecLand: Target Lost" in texts(link), 3.0)  # 2 s after the last target
    assert "PrecLand: Init Failed" not in texts(link)


def test_ardupilot_precision_landing_init_fails_on_gaps_over_half_a_second(fc_link):
    _, link, clock = fc_link("ardupilot")
    ready(link)
    link.set_mode(FlightMode.OFFBOARD)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    link.arm()
    link.takeoff(6.0)
    assert fly_until(link, clock, lambda: height(link) > 5.9, 15.0)
    link.set_mode(FlightMode.LAND)
    send_targets(link, clock, 0.5, hz=1.0 / 0.8)  # every 0.8 s: too sparse while it initialises
    send_targets(link, clock, 1.6, hz=1.0 / 0.8)
    assert fly_until(link, clock, lambda: "PrecLand: Init Failed" in texts(link), 2.0)
    assert "PrecLand: Init Complete" not in texts(link)


def test_px4_refuses_landing_targets_that_are_not_local_ned(fc_link):
    _, link, clock = fc_link("px4")
    ready(link)
    send_targets(link, clock, 0.3)  # BODY_FRD, as for ArduPilot
    frame = mavlink.MAV_FRAME_BODY_FRD
    assert fly_until(link, clock, lambda: f"landing target: coordinate frame {frame} unsupported" in texts(link), 2.0)
    sev = [t.severity_name for t in link.statustexts() if "coordinate frame" in t.text]
    assert sev[0] == "CRITICAL"

