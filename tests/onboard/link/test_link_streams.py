"""MavLink asks for its telemetry and takes the IMU each autopilot really sends (scripted autopilot, real UDP)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from onboard.link import MavLink, ScaledClock, StreamTimeoutError
from onboard.link._mav import mavlink

ACK_TIMEOUT_S = 0.2
MS = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL


def wait_until(pred, timeout_s=3.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def open_link(port: int) -> MavLink:
    lk = MavLink(f"udpout:127.0.0.1:{port}", clock=ScaledClock(1.0), heartbeat_timeout_s=0.5, timesync_period_s=0.2)
    lk.start()
    lk.wait_heartbeat(timeout_s=5.0)
    return lk


@pytest.fixture
def ap_link(scripted_ardupilot, autopilot_port):
    lk = open_link(autopilot_port)
    yield lk, scripted_ardupilot
    lk.close()


@pytest.fixture
def px4_link(scripted_autopilot, autopilot_port):
    lk = open_link(autopilot_port)
    yield lk, scripted_autopilot
    lk.close()


def attitude(ap):
    ap.conn.mav.attitude_send(ap.ms(), 0.1, -0.2, 1.5, 0.01, 0.02, 0.03)


def asked(ap) -> dict[int, float]:
    return {int(m.param1): m.param2 for m in ap.commands(MS)}


# ---------------------------------------------------------------------- requests

def test_ardupilot_is_asked_for_each_message_at_its_rate_and_never_for_highres_imu(ap_link):
    link, ap = ap_link
    out = link.request_streams(distance=True, ack_timeout_s=ACK_TIMEOUT_S)
    got = asked(ap)
    expected_hz = {"ATTITUDE": 50, "RAW_IMU": 50, "DISTANCE_SENSOR": 20, "LOCAL_POSITION_NED": 30,
                   "GLOBAL_POSITION_INT": 5, "EXTENDED_SYS_STATE": 5, "SYS_STATUS": 2, "HOME_POSITION": 1}
    for name, hz in expected_hz.items():
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
        assert got[mid] == pytest.approx(1e6 / hz), name
        assert out[name].accepted and out[name].how == "SET_MESSAGE_INTERVAL accepted"
    assert mavlink.MAVLINK_MSG_ID_HIGHRES_IMU not in got
    assert not [m for m in ap.received if m.get_type() == "REQUEST_DATA_STREAM"]  # nothing to fall back for


def test_px4_is_asked_for_highres_imu_and_distance_can_be_left_out(px4_link):
    link, ap = px4_link
    link.request_streams(distance=False, ack_timeout_s=ACK_TIMEOUT_S)
    got = asked(ap)
    assert got[mavlink.MAVLINK_MSG_ID_HIGHRES_IMU] == pytest.approx(1e4)  # 100 Hz
    assert got[mavlink.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(2e4)  # 50 Hz: PX4 does not stream it by default
    assert mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR not in got
    assert mavlink.MAVLINK_MSG_ID_RAW_IMU not in got


def test_a_refused_interval_falls_back_to_the_alternate_then_to_request_data_stream(ap_link):
    link, ap = ap_link
    ap.interval_results[mavlink.MAVLINK_MSG_ID_RAW_IMU] = mavlink.MAV_RESULT_DENIED
    ap.interval_results[mavlink.MAVLINK_MSG_ID_SCALED_IMU2] = mavlink.MAV_RESULT_DENIED
    ap.silent_intervals.add(mavlink.MAVLINK_MSG_ID_ATTITUDE)
    ap.interval_results[mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE] = mavlink.MAV_RESULT_UNSUPPORTED
    out = link.request_streams(ack_timeout_s=ACK_TIMEOUT_S)
    assert mavlink.MAVLINK_MSG_ID_SCALED_IMU2 in asked(ap)  # the alternate IMU was tried

    def rds():
        return {m.req_stream_id: m.req_message_rate for m in list(ap.received) if m.get_type() == "REQUEST_DATA_STREAM"}

    assert wait_until(lambda: len(rds()) == 2)
    assert rds() == {mavlink.MAV_DATA_STREAM_RAW_SENSORS: 50, mavlink.MAV_DATA_STREAM_EXTRA1: 50}
    assert "MAV_RESULT_DENIED" in out["RAW_IMU"].how and "REQUEST_DATA_STREAM RAW_SENSORS at 50 Hz" in out["RAW_IMU"].how
    assert out["ATTITUDE"].how == "SET_MESSAGE_INTERVAL unanswered; REQUEST_DATA_STREAM EXTRA1 at 50 Hz"
    assert "in no REQUEST_DATA_STREAM group" in out["EXTENDED_SYS_STATE"].how
    assert not out["ATTITUDE"].accepted and out["LOCAL_POSITION_NED"].accepted


def test_wait_streams_returns_once_each_required_message_came(ap_link):
    link, ap = ap_link
    ap.streams[mavlink.MAVLINK_MSG_ID_ATTITUDE] = attitude
    ap.streams[mavlink.MAVLINK_MSG_ID_RAW_IMU] = lambda a: a.conn.mav.raw_imu_send(a.ms() * 1000, 0, 0, -1000, 1, 2, 3, 0, 0, 0)
    ap.streams[mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE] = lambda a: a.conn.mav.extended_sys_state_send(
        mavlink.MAV_VTOL_STATE_MC, mavlink.MAV_LANDED_STATE_ON_GROUND)
    link.request_streams(ack_timeout_s=ACK_TIMEOUT_S)
    got = link.wait_streams(("ATTITUDE", "IMU", "EXTENDED_SYS_STATE"), timeout_s=3.0)
    assert set(got) == {"ATTITUDE", "IMU", "EXTENDED_SYS_STATE"}
    assert link.imu_source == "RAW_IMU"


def test_wait_streams_says_which_message_never_came_and_how_it_was_asked(ap_link):
    link, ap = ap_link
    ap.streams[mavlink.MAVLINK_MSG_ID_ATTITUDE] = attitude  # nothing else is ever sent
    link.request_streams(ack_timeout_s=ACK_TIMEOUT_S)
    with pytest.raises(StreamTimeoutError) as ei:
        link.wait_streams(("ATTITUDE", "IMU", "EXTENDED_SYS_STATE", "DISTANCE_SENSOR"), timeout_s=0.5)
    missing = ei.value.missing
    assert set(missing) == {"IMU", "EXTENDED_SYS_STATE", "DISTANCE_SENSOR"}
    assert "of asking for it at 5 Hz (SET_MESSAGE_INTERVAL accepted)" in missing["EXTENDED_SYS_STATE"]
    assert missing["EXTENDED_SYS_STATE"].startswith("no EXTENDED_SYS_STATE within ")
    assert "asking for RAW_IMU at 50 Hz" in missing["IMU"]
    assert "no DISTANCE_SENSOR within" in str(ei.value)


def test_wait_streams_names_a_message_that_was_never_asked_for(px4_link):
    link, _ = px4_link
    with pytest.raises(StreamTimeoutError, match="ATTITUDE within 0.2 s; it was never asked for"):
        link.wait_streams(("ATTITUDE",), timeout_s=0.2)


def test_streams_are_asked_for_again_after_the_link_came_back(ap_link):
    link, ap = ap_link
    link.request_streams(ack_timeout_s=ACK_TIMEOUT_S)
    n = len(ap.commands(MS))
    ap.beating = False
    assert wait_until(lambda: link.state.value == "lost", 3.0)
    ap.beating = True
    assert wait_until(lambda: len(ap.commands(MS)) >= 2 * n, 3.0)
    assert any(e.kind == "streams" and "asked again" in e.message for e in link.drain_events())


# ---------------------------------------------------------------------- IMU and attitude

def test_ardupilot_raw_imu_is_mg_and_mrad_per_s_on_the_boot_clock(ap_link):
    link, ap = ap_link
    got = []
    link.add_imu_listener(got.append)
    t_us = ap.ms() * 1000
    ap.conn.mav.raw_imu_send(t_us, 10, -20, -1001, 100, -50, 7, 212, 14, 436)
    assert wait_until(lambda: got)
    imu = got[0]
    assert imu.source == "RAW_IMU"
    assert imu.accel_b_mps2 == pytest.approx(np.array([10, -20, -1001]) * 9.80665e-3)
    assert imu.gyro_b_rps == pytest.approx([0.1, -0.05, 0.007])
    # the autopilot's boot clock runs 1000 s ahead of ours: the sample is mapped onto the local clock
    assert imu.t_s == pytest.approx(link._clock(), abs=0.2)


def test_raw_imu_from_px4_is_not_taken_for_scaled_units(px4_link):
    link, ap = px4_link
    ap.conn.mav.raw_imu_send(ap.ms() * 1000, 10, 20, 4096, 1, 2, 3, 0, 0, 0)
    time.sleep(0.3)
    assert link.telemetry().imu is None
    assert any("ignoring RAW_IMU" in e.message for e in link.drain_events())


def test_an_all_zero_scaled_imu3_is_no_imu(ap_link):
    """ArduCopter SITL sends SCALED_IMU3 with zeros when there is no third IMU (measured)."""
    link, ap = ap_link
    for _ in range(5):
        ap.conn.mav.scaled_imu3_send(ap.ms(), 0, 0, 0, 0, 0, 0, 212, 14, 436)
        time.sleep(0.01)
    time.sleep(0.2)
    assert link.telemetry().imu is None and link.imu_source is None


def test_one_imu_source_the_best_that_arrives_never_two_mixed(px4_link):
    link, ap = px4_link
    got = []
    link.add_imu_listener(got.append)
    ap.conn.mav.scaled_imu2_send(ap.ms(), 0, 0, -1000, 0, 0, 0, 0, 0, 0)
    assert wait_until(lambda: len(got) == 1)
    assert got[0].source == "SCALED_IMU2"
    # a better IMU shows up: from then on only its samples, the worse one is dropped
    for _ in range(10):
        ap.conn.mav.highres_imu_send(ap.ms() * 1000, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 0, 0, 1013.0, 0, 0, 25.0, 0x3F)
        ap.conn.mav.scaled_imu2_send(ap.ms(), 0, 0, -1000, 0, 0, 0, 0, 0, 0)
        time.sleep(0.01)
    assert wait_until(lambda: len(got) == 11)
    time.sleep(0.1)
    assert [i.source for i in got[1:]] == ["HIGHRES_IMU"] * 10
    assert link.telemetry().imu.source == "HIGHRES_IMU"


def test_a_silent_imu_source_is_replaced_by_the_one_still_arriving(px4_link):
    from onboard.link.mavlink import IMU_STALE_S

    link, ap = px4_link
    ap.conn.mav.highres_imu_send(ap.ms() * 1000, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 0, 0, 1013.0, 0, 0, 25.0, 0x3F)
    assert wait_until(lambda: link.imu_source == "HIGHRES_IMU")
    ap.conn.mav.scaled_imu_send(ap.ms(), 0, 0, -1000, 0, 0, 0, 0, 0, 0)
    time.sleep(0.1)
    assert link.imu_source == "HIGHRES_IMU"  # not stale yet: the worse one is ignored
    time.sleep(IMU_STALE_S)
    ap.conn.mav.scaled_imu_send(ap.ms(), 0, 0, -1000, 0, 0, 0, 0, 0, 0)
    assert wait_until(lambda: link.imu_source == "SCALED_IMU")
    assert any("IMU from SCALED_IMU (was HIGHRES_IMU)" in e.message for e in link.drain_events())


def test_attitude_listener_gets_the_decoded_sample_on_the_local_clock(ap_link):
    link, ap = ap_link
    got = []
    link.add_attitude_listener(got.append)
    attitude(ap)
    assert wait_until(lambda: got)
    a = got[0]
    assert (a.roll_rad, a.pitch_rad, a.yaw_rad) == pytest.approx((0.1, -0.2, 1.5))
    assert a.rates_rps == pytest.approx((0.01, 0.02, 0.03))
    assert a.t_s == pytest.approx(link._clock(), abs=0.2)


def test_a_failing_listener_is_reported_and_does_not_stop_reception(ap_link):
    link, ap = ap_link

    def broken(_):
        raise RuntimeError("boom")

    got = []
    link.add_attitude_listener(broken)
    link.add_attitude_listener(got.append)
    attitude(ap)
    attitude(ap)
    assert wait_until(lambda: len(got) == 2)
    assert any("failed: RuntimeError('boom')" in e.message for e in link.drain_events())



def test_landing_target_for_ardupilot_is_body_frd_position_valid_on_its_clock(ap_link):
    link, ap = ap_link
    assert wait_until(lambda: link.timesync.synced, 3.0)
    t_exposure = link._clock() - 0.05
    link.send_landing_target(t_exposure_s=t_exposure, target_rel_body_frd_m=(0.2, -0.1, 3.0))

    def got():
        return [m for m in list(ap.received) if m.get_type() == "LANDING_TARGET"]

    assert wait_until(lambda: got())
    m = got()[0]
    assert m.frame == mavlink.MAV_FRAME_BODY_FRD and m.position_valid == 1
    assert (m.x, m.y, m.z) == pytest.approx((0.2, -0.1, 3.0))
    # time_usec is the exposure on the autopilot's boot clock (1000 s ahead of ours)
    offset_s = ap.now_s() - link._clock()
    assert m.time_usec * 1e-6 == pytest.approx(t_exposure + offset_s, abs=0.02)
