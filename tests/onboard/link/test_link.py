"""MavLink against a scripted autopilot over real UDP on loopback."""

from __future__ import annotations

import time

import numpy as np
import pytest

from onboard.link import (
    Autopilot,
    CommandRejectedError,
    CommandTimeoutError,
    FlightMode,
    LinkConnectError,
    LinkState,
    MavLink,
    ScaledClock,
    check_url,
)
from onboard.link._mav import mavlink


@pytest.fixture
def link(scripted_autopilot, autopilot_port):
    lk = MavLink(f"udpout:127.0.0.1:{autopilot_port}", clock=ScaledClock(1.0), heartbeat_timeout_s=0.5,
                 timesync_period_s=0.2)
    lk.start()
    lk.wait_heartbeat(timeout_s=5.0)
    yield lk
    lk.close()


def wait_until(pred, timeout_s=3.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_url_validation_names_the_expected_forms():
    assert check_url("udpout:127.0.0.1:14550") == "udpout:127.0.0.1:14550"
    assert check_url("/dev/ttyACM0") == "/dev/ttyACM0"
    with pytest.raises(LinkConnectError, match="expected"):
        check_url("http://example")
    with pytest.raises(LinkConnectError, match="HOST:PORT"):
        check_url("udp:127.0.0.1")


def test_heartbeat_gives_flavour_mode_and_companion_heartbeat_is_sent(link, scripted_autopilot):
    tel = link.telemetry()
    assert tel.autopilot is Autopilot.PX4 and tel.mode is FlightMode.POSITION and not tel.armed
    assert link.state is LinkState.OK
    assert wait_until(lambda: any(m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER
                                  for m in scripted_autopilot.received))


def test_rejected_command_raises_with_result_and_is_reported(link, scripted_autopilot):
    scripted_autopilot.results[mavlink.MAV_CMD_DO_SET_MODE] = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    with pytest.raises(CommandRejectedError) as ei:
        link.set_mode(FlightMode.OFFBOARD)
    assert ei.value.result == "MAV_RESULT_TEMPORARILY_REJECTED"
    assert any(e.kind == "command" and "rejected" in e.message for e in link.drain_events())
    sent = [m for m in scripted_autopilot.received if m.get_type() == "COMMAND_LONG"]
    assert sent[-1].param2 == 6.0  # PX4 main mode OFFBOARD


def test_unacknowledged_command_times_out_after_retries(link, scripted_autopilot):
    scripted_autopilot.silent_commands.add(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    t0 = time.monotonic()
    with pytest.raises(CommandTimeoutError):
        link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], timeout_s=0.2, retries=3)
    arms = [m for m in scripted_autopilot.received if m.get_type() == "COMMAND_LONG"]
    assert len(arms) == 3 and [m.confirmation for m in arms] == [0, 1, 2]
    assert time.monotonic() - t0 >= 0.55


def test_link_loss_and_restore_are_reported(link, scripted_autopilot):
    link.drain_events()
    scripted_autopilot.beating = False
    assert wait_until(lambda: link.state is LinkState.LOST, 3.0)
    scripted_autopilot.beating = True
    assert wait_until(lambda: link.state is LinkState.OK, 3.0)
    msgs = [e.message for e in link.drain_events() if e.kind == "link"]
    assert any("lost" in m for m in msgs) and any("restored" in m for m in msgs)


def test_timesync_maps_autopilot_time_to_local(link, scripted_autopilot):
    assert wait_until(lambda: link.timesync.synced, 3.0)
    off_s = link.timesync.offset_ns * 1e-9
    # our clock started near 0, the autopilot's is monotonic + 1000 s: the offset is their difference
    expected = scripted_autopilot.now_s() - link._clock()
    assert off_s == pytest.approx(expected, abs=0.02)
    assert link.timesync.rtt_ns < 50e6


def test_the_autopilots_timesync_requests_are_answered_on_its_own_clock(link, scripted_autopilot):
    # every stamp tland sends (LANDING_TARGET, VISION_POSITION_ESTIMATE) is on the autopilot's clock;
    # PX4 shifts such stamps by the offset it learns from our answers to its TIMESYNC requests. Once
    # its estimate had settled it moved tland's vision stamps 56 s into the future and EKF2 stopped
    # fusing them (PX4 v1.15.4 SIH, GNSS denied: failsafe). Answered on its own clock, the offset is 0.
    assert wait_until(lambda: link.timesync.synced, 3.0)
    n0 = len(scripted_autopilot.received)
    ts1 = int(scripted_autopilot.now_s() * 1e9)
    scripted_autopilot.send("timesync", 0, ts1)
    assert wait_until(lambda: any(m.get_type() == "TIMESYNC" and m.ts1 == ts1
                                  for m in list(scripted_autopilot.received)[n0:]), 3.0)
    reply = next(m for m in list(scripted_autopilot.received)[n0:] if m.get_type() == "TIMESYNC" and m.ts1 == ts1)
    assert reply.tc1 * 1e-9 == pytest.approx(ts1 * 1e-9, abs=0.05)  # not our own clock, ~1000 s behind


def test_telemetry_units_are_converted(link, scripted_autopilot):
    ap_ms = int(scripted_autopilot.now_s() * 1000)
    scripted_autopilot.send("distance_sensor", ap_ms, 5, 4000, 1234, mavlink.MAV_DISTANCE_SENSOR_RADAR, 0,
                            mavlink.MAV_SENSOR_ROTATION_PITCH_270, 255)
    scripted_autopilot.send("scaled_imu", ap_ms, 0, 0, -1000, 100, 0, 0, 0, 0, 0)
    scripted_autopilot.send("extended_sys_state", mavlink.MAV_VTOL_STATE_MC, mavlink.MAV_LANDED_STATE_IN_AIR)
    assert wait_until(lambda: link.telemetry().distance is not None and link.telemetry().imu is not None)
    tel = link.telemetry()
    assert tel.distance.distance_m == pytest.approx(12.34)
    assert tel.imu.accel_b_mps2[2] == pytest.approx(-9.80665)  # -1000 mG
    assert tel.imu.gyro_b_rps[0] == pytest.approx(0.1)  # 100 mrad/s
    assert wait_until(lambda: link.telemetry().landed.name == "IN_AIR")


def test_forward_rangefinder_is_not_taken_for_an_altimeter(link, scripted_autopilot):
    scripted_autopilot.send("distance_sensor", 1, 5, 4000, 300, mavlink.MAV_DISTANCE_SENSOR_LASER, 1,
                            mavlink.MAV_SENSOR_ROTATION_NONE, 255)
    time.sleep(0.3)
    assert link.telemetry().distance is None


def test_acceleration_setpoint_reaches_px4_and_is_refused_for_ardupilot(link, scripted_autopilot, autopilot_port):
    link.send_acceleration_ne((0.5, -0.25), 0.3, yaw_rad=0.1)
    sp = lambda: [m for m in scripted_autopilot.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]  # noqa: E731
    assert wait_until(lambda: sp())
    m = sp()[-1]
    assert (m.target_system, m.target_component) == (1, 1)
    assert (m.afx, m.afy, m.vz) == pytest.approx((0.5, -0.25, 0.3))
    assert m.type_mask & mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE and not m.type_mask & mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    # ArduCopter's GUIDED would fly it as vx = vy = 0 with a feed-forward: refused before anything is sent
    ap = MavLink(f"udpout:127.0.0.1:{autopilot_port}", clock=ScaledClock(1.0), autopilot=Autopilot.ARDUPILOT)
    try:
        with pytest.raises(ValueError, match="for PX4, not ardupilot"):
            ap.send_acceleration_ne((0.5, 0.0), 0.0)
    finally:
        ap.close()


def test_velocity_setpoint_arrives_addressed_to_the_autopilot(link, scripted_autopilot):
    link.send_velocity_ned(np.array([0.1, 0.2, -0.5]), yaw_rad=1.0)
    assert wait_until(lambda: any(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for m in scripted_autopilot.received))
    m = [m for m in scripted_autopilot.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"][-1]
    assert (m.target_system, m.target_component) == (1, 1)
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.1, 0.2, -0.5))
