"""Landed, armed and ready-to-arm from what the autopilot reports; every wait times out saying what it
waited for and the last value seen (scripted autopilot over real UDP)."""

from __future__ import annotations

import threading
import time

import pytest

from onboard.link import (
    CommandRejectedError,
    DisarmTimeoutError,
    LandedState,
    LandedTimeoutError,
    MavLink,
    NotArmableError,
    ScaledClock,
)
from onboard.link._mav import mavlink

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
FAILED, ACCEPTED = mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_ACCEPTED


def wait_until(pred, timeout_s=3.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def link(scripted_ardupilot, autopilot_port):
    lk = MavLink(f"udpout:127.0.0.1:{autopilot_port}", clock=ScaledClock(1.0), heartbeat_timeout_s=0.5,
                 timesync_period_s=0.2)
    lk.start()
    lk.wait_heartbeat(timeout_s=5.0)
    yield lk
    lk.close()


def landed(ap, state):
    ap.conn.mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_MC, state)


def sys_status(ap, *, present=PREARM, health=0):
    ap.conn.mav.sys_status_send(present, present, health, 0, 12600, 0, 100, 0, 0, 0, 0, 0, 0)


def keep_sending(fn, period_s=0.05):
    stop = threading.Event()

    def run():
        while not stop.is_set():
            fn()
            stop.wait(period_s)

    threading.Thread(target=run, daemon=True).start()
    return stop


# ---------------------------------------------------------------------- landed

def test_wait_landed_returns_on_ground_from_extended_sys_state(link, scripted_ardupilot):
    landed(scripted_ardupilot, mavlink.MAV_LANDED_STATE_IN_AIR)
    assert wait_until(lambda: link.telemetry().landed is LandedState.IN_AIR)
    threading.Timer(0.2, landed, (scripted_ardupilot, mavlink.MAV_LANDED_STATE_ON_GROUND)).start()
    tel = link.wait_landed(timeout_s=3.0)
    assert tel.landed is LandedState.ON_GROUND


def test_wait_landed_times_out_with_the_last_landed_state_mode_and_armed(link, scripted_ardupilot):
    scripted_ardupilot.armed = True
    scripted_ardupilot.custom_mode = 9  # LAND
    stop = keep_sending(lambda: landed(scripted_ardupilot, mavlink.MAV_LANDED_STATE_LANDING))
    try:
        with pytest.raises(LandedTimeoutError, match=r"waited 0.5 s for landed state ON_GROUND; last landed LANDING "
                                                     r"\(EXTENDED_SYS_STATE 0.\d s ago\), mode LAND, armed"):
            link.wait_landed(timeout_s=0.5)
    finally:
        stop.set()


def test_wait_landed_without_extended_sys_state_says_it_never_came(link):
    with pytest.raises(LandedTimeoutError, match="no EXTENDED_SYS_STATE; was it asked for"):
        link.wait_landed(timeout_s=0.3)


def test_a_stale_on_ground_is_not_a_landing(link, scripted_ardupilot):
    landed(scripted_ardupilot, mavlink.MAV_LANDED_STATE_ON_GROUND)  # once, long ago
    assert wait_until(lambda: link.telemetry().landed is LandedState.ON_GROUND)
    time.sleep(0.3)
    with pytest.raises(LandedTimeoutError, match="last landed ON_GROUND"):
        link.wait_landed(timeout_s=0.3, fresh_s=0.2)


# ---------------------------------------------------------------------- disarm

def test_disarm_is_retried_until_the_land_detector_agrees(link, scripted_ardupilot):
    scripted_ardupilot.armed = True
    scripted_ardupilot.result_seq[ARM] = [FAILED, FAILED, ACCEPTED]
    assert wait_until(lambda: link.telemetry().armed)
    out = link.disarm_when_landed(timeout_s=5.0, retry_s=0.1)
    assert not out.by_autopilot and out.attempts == 3
    assert out.results == ("MAV_RESULT_FAILED", "MAV_RESULT_FAILED", "MAV_RESULT_ACCEPTED")
    assert [m.param1 for m in scripted_ardupilot.commands(ARM)] == [0.0, 0.0, 0.0]  # never forced
    assert all(m.param2 == 0.0 for m in scripted_ardupilot.commands(ARM))


def test_disarm_ends_when_the_autopilot_disarms_by_itself(link, scripted_ardupilot):
    """ArduCopter's LAND disarms on its own: the refusals stop mattering once HEARTBEAT says disarmed."""
    scripted_ardupilot.armed = True
    scripted_ardupilot.results[ARM] = FAILED
    assert wait_until(lambda: link.telemetry().armed)
    threading.Timer(0.4, setattr, (scripted_ardupilot, "armed", False)).start()
    out = link.disarm_when_landed(timeout_s=5.0, retry_s=0.1)
    assert out.by_autopilot and out.attempts >= 1 and set(out.results) == {"MAV_RESULT_FAILED"}


def test_disarm_times_out_with_the_last_result_and_landed_state(link, scripted_ardupilot):
    scripted_ardupilot.armed = True
    scripted_ardupilot.results[ARM] = FAILED
    stop = keep_sending(lambda: landed(scripted_ardupilot, mavlink.MAV_LANDED_STATE_IN_AIR))
    try:
        assert wait_until(lambda: link.telemetry().armed and link.telemetry().landed is LandedState.IN_AIR)
        with pytest.raises(DisarmTimeoutError) as ei:
            link.disarm_when_landed(timeout_s=0.6, retry_s=0.1)
    finally:
        stop.set()
    assert ei.value.last_result == "MAV_RESULT_FAILED" and ei.value.attempts >= 3
    assert "disarm not accepted within 0.6 s" in str(ei.value)
    assert "last MAV_RESULT_FAILED" in str(ei.value) and "landed IN_AIR" in str(ei.value) and "armed" in str(ei.value)


def test_an_unsupported_disarm_is_not_retried(link, scripted_ardupilot):
    scripted_ardupilot.armed = True
    scripted_ardupilot.results[ARM] = mavlink.MAV_RESULT_UNSUPPORTED
    assert wait_until(lambda: link.telemetry().armed)
    with pytest.raises(CommandRejectedError, match="UNSUPPORTED"):
        link.disarm_when_landed(timeout_s=3.0, retry_s=0.1)
    assert len(scripted_ardupilot.commands(ARM)) == 1


# ---------------------------------------------------------------------- ready to arm

def test_wait_armable_waits_for_the_prearm_bit_to_hold(link, scripted_ardupilot):
    ap = scripted_ardupilot
    state = {"health": 0}
    stop = keep_sending(lambda: sys_status(ap, health=state["health"]), 0.05)
    try:
        assert wait_until(lambda: link.telemetry().sys_status is not None)
        assert link.telemetry().sys_status.prearm_ok is False
        threading.Timer(0.3, state.update, kwargs={"health": PREARM}).start()
        t0 = time.monotonic()
        tel = link.wait_armable(timeout_s=3.0, stable_s=0.3)
        assert tel.sys_status.prearm_ok and time.monotonic() - t0 >= 0.55
    finally:
        stop.set()
    assert any(e.message == "pre-arm checks passed" for e in link.drain_events())


def test_wait_armable_times_out_with_the_autopilots_prearm_reasons(link, scripted_ardupilot):
    ap = scripted_ardupilot
    stop = keep_sending(lambda: sys_status(ap, health=0), 0.1)
    try:
        ap.conn.mav.statustext_send(mavlink.MAV_SEVERITY_CRITICAL, b"PreArm: Need Position Estimate")
        ap.conn.mav.statustext_send(mavlink.MAV_SEVERITY_INFO, b"EKF3 IMU0 initialised")
        with pytest.raises(NotArmableError) as ei:
            link.wait_armable(timeout_s=0.5)
    finally:
        stop.set()
    assert ei.value.reasons == ("PreArm: Need Position Estimate",)
    assert "last not passed; the autopilot said: PreArm: Need Position Estimate" in str(ei.value)


def test_wait_armable_does_not_block_when_the_bit_is_not_reported(link, scripted_ardupilot):
    sys_status(scripted_ardupilot, present=0)
    assert wait_until(lambda: link.telemetry().sys_status is not None)
    t0 = time.monotonic()
    link.wait_armable(timeout_s=5.0)
    assert time.monotonic() - t0 < 0.5
    assert any("does not report its pre-arm check" in e.message for e in link.drain_events())


def test_wait_armable_without_sys_status_says_so(link):
    with pytest.raises(NotArmableError, match="no SYS_STATUS came"):
        link.wait_armable(timeout_s=0.3)


# ---------------------------------------------------------------------- STATUSTEXT

def test_every_statustext_is_kept_with_its_severity_and_chunks_are_joined(link, scripted_ardupilot):
    ap = scripted_ardupilot
    ap.conn.mav.statustext_send(mavlink.MAV_SEVERITY_INFO, b"PrecLand: Target Found")
    long = "Arming denied: Resolve system health failures first"  # 51 characters: PX4 sends two chunks
    ap.conn.mav.statustext_send(mavlink.MAV_SEVERITY_CRITICAL, long[:50].encode(), 7, 0)
    ap.conn.mav.statustext_send(mavlink.MAV_SEVERITY_CRITICAL, long[50:].encode(), 7, 1)
    assert wait_until(lambda: len(link.statustexts()) == 2)
    texts = link.statustexts()
    assert [t.text for t in texts] == ["PrecLand: Target Found", long]
    assert [t.severity_name for t in texts] == ["INFO", "CRITICAL"]
    assert texts[0].t_s <= texts[1].t_s
    events = [e for e in link.drain_events() if e.kind == "statustext"]
    assert [(e.message, e.severity) for e in events] == [("PrecLand: Target Found", 6), (long, 2)]


def test_px4_reports_the_prearm_bit_in_health_only_and_is_waited_for(scripted_autopilot, autopilot_port):
    """PX4 v1.15 (SIH, measured) never sets MAV_SYS_STATUS_PREARM_CHECK in present or enabled."""
    lk = MavLink(f"udpout:127.0.0.1:{autopilot_port}", clock=ScaledClock(1.0), heartbeat_timeout_s=0.5)
    lk.start()
    try:
        lk.wait_heartbeat(timeout_s=5.0)
        state = {"health": 0}
        stop = keep_sending(lambda: sys_status(scripted_autopilot, present=0, health=state["health"]), 0.05)
        try:
            assert wait_until(lambda: lk.telemetry().sys_status is not None)
            assert lk.telemetry().sys_status.prearm_ok is False
            with pytest.raises(NotArmableError, match="last not passed"):
                lk.wait_armable(timeout_s=0.3)
            state["health"] = PREARM
            assert lk.wait_armable(timeout_s=3.0, stable_s=0.2).sys_status.prearm_ok
        finally:
            stop.set()
    finally:
        lk.close()
