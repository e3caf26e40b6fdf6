"""``tland sim-fc`` as a process, driven by onboard.link.MavLink over real UDP."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from onboard.link import Autopilot, CommandRejectedError, FlightMode, LinkState, MavLink, ScaledClock

SPEED = 2.0


def wait_until(pred, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.02)
    return False


def stream(link, clock, seconds, v=(0.0, 0.0, 0.0)):
    t_end = clock() + seconds
    while clock() < t_end:
        link.send_velocity_ned(v, yaw_rad=0.0)
        clock.sleep(0.05)


@pytest.fixture
def px4(start_sim_fc):
    fc = start_sim_fc("--autopilot", "px4", "--speed", str(SPEED), "--no-camera", "--loss-action", "hold")
    clock = ScaledClock(SPEED)
    link = MavLink(fc.url, clock=clock).start()
    link.wait_heartbeat(10 * SPEED)
    link.request_streams()
    link.wait_streams(("ATTITUDE", "IMU", "LOCAL_POSITION_NED", "DISTANCE_SENSOR", "EXTENDED_SYS_STATE"), timeout_s=5.0)
    link.wait_armable(timeout_s=10.0, stable_s=0.2)
    yield fc, link, clock
    link.close()


def test_px4_like_offboard_takeoff_and_failsafe_hold_on_stream_loss(px4):
    fc, link, clock = px4
    assert link.autopilot is Autopilot.PX4 and link.imu_source == "HIGHRES_IMU"
    with pytest.raises(CommandRejectedError, match="TEMPORARILY_REJECTED"):
        link.set_mode(FlightMode.OFFBOARD)
    stream(link, clock, 1.0)
    link.set_mode(FlightMode.OFFBOARD)
    link.arm()
    stream(link, clock, 4.0, v=(0.0, 0.0, -1.0))
    tel = link.telemetry()
    assert tel.mode is FlightMode.OFFBOARD and tel.armed
    h = -tel.local_position.position_ned_m[2]
    assert 2.0 < h < 5.0
    assert tel.distance is not None and tel.distance.distance_m == pytest.approx(h + 0.15, abs=0.3)
    # stop streaming: PX4 falls back to hold after COM_OF_LOSS_T, says so, and holds the height
    assert wait_until(lambda: link.telemetry().mode is FlightMode.HOLD, 3.0 / SPEED * 4)
    h_hold = -link.telemetry().local_position.position_ned_m[2]
    assert h_hold < h + 1.6  # the last setpoint flew on for at most COM_OF_LOSS_T plus a heartbeat
    clock.sleep(3.0)
    h2 = -link.telemetry().local_position.position_ned_m[2]
    assert abs(h2 - h_hold) < 0.5  # holding, neither climbing on nor descending
    assert any(e.get("message", "").startswith("Failsafe: offboard lost") for e in fc.events)
    assert link.state is LinkState.OK


def test_px4_takeoff_adds_home_altitude_from_home_position(px4):
    fc, link, clock = px4
    assert wait_until(lambda: link.telemetry().home_amsl_m is not None, 2.0 / SPEED + 2.0)  # 0.5 Hz
    home = link.telemetry().home_amsl_m
    assert home == pytest.approx(488.0)
    link.arm()
    sent = link.takeoff(3.0)
    assert sent == pytest.approx(home + 3.0)  # AMSL, as PX4 reads param7
    assert wait_until(lambda: link.telemetry().local_position is not None
                      and -link.telemetry().local_position.position_ned_m[2] > 2.8, 10.0)
    clock.sleep(2.0)
    assert -link.telemetry().local_position.position_ned_m[2] == pytest.approx(3.0, abs=0.3)


def test_ardupilot_like_guided_takeoff_then_velocity_control_and_land(start_sim_fc):
    fc = start_sim_fc("--autopilot", "ardupilot", "--speed", str(SPEED), "--no-camera")
    clock = ScaledClock(SPEED)
    with MavLink(fc.url, clock=clock) as link:
        link.wait_heartbeat(10 * SPEED)
        assert link.autopilot is Autopilot.ARDUPILOT
        link.request_streams()
        link.wait_streams(("ATTITUDE", "IMU", "LOCAL_POSITION_NED", "EXTENDED_SYS_STATE", "SYS_STATUS"), timeout_s=5.0)
        assert link.imu_source == "RAW_IMU"
        link.set_mode(FlightMode.OFFBOARD)  # GUIDED: no stream needed
        link.wait_armable(timeout_s=10.0, stable_s=0.2)
        link.arm()
        link.takeoff(2.0)
        assert wait_until(lambda: link.telemetry().local_position is not None
                          and -link.telemetry().local_position.position_ned_m[2] > 1.9, 8.0)
        stream(link, clock, 2.0, v=(0.5, 0.0, 0.0))
        assert link.telemetry().local_position.velocity_ned_mps[0] > 0.3
        link.land()
        out = link.disarm_when_landed(timeout_s=30.0)  # LAND disarms by itself once its land detector agrees
        assert out.by_autopilot
        # The heartbeat that says disarmed and the EXTENDED_SYS_STATE that says ON_GROUND are two
        # streams; the disarmed one can arrive first, so wait for the next landed state.
        assert wait_until(lambda: link.telemetry().landed.name == "ON_GROUND", 2.0), link.telemetry().landed
    td = [e for e in fc.events if e["event"] == "touchdown"]
    assert td and td[0]["error_m"] < 3.0


def test_radar_pty_speaks_the_ti_demo_format_with_the_true_height(start_sim_fc):
    from onboard.radar import SerialRadar

    fc = start_sim_fc("--autopilot", "px4", "--speed", str(SPEED), "--no-camera", "--radar-pty")
    ready = [line for line in fc.lines if line.startswith("tland-sim-fc ready")][0]
    pty = ready.split("radar=")[1].split()[0]
    clock = ScaledClock(SPEED)
    with MavLink(fc.url, clock=clock) as link, SerialRadar(pty, clock=clock) as radar:
        link.wait_heartbeat(10 * SPEED)
        link.request_streams(distance=False)
        link.wait_armable(timeout_s=10.0, stable_s=0.2)
        readings = []
        t_end = time.monotonic() + 3.0
        while len(readings) < 10 and time.monotonic() < t_end:
            readings += [r for r in radar.poll() if r.valid]
            time.sleep(0.02)
        assert len(readings) >= 10 and radar.stream.counters.corrupt == 0
        on_ground = np.median([r.height_m for r in readings])
        assert on_ground == pytest.approx(0.15, abs=0.05)  # the landing gear holds the body origin 15 cm up
        # read the port continuously while flying, as tland onboard does (a UART delivers frames as they come)
        readings.clear()
        stop = threading.Event()

        def reader():
            while not stop.is_set():
                readings.extend(radar.poll())
                time.sleep(0.01)

        th = threading.Thread(target=reader, daemon=True)
        th.start()
        try:
            stream(link, clock, 1.0)
            link.set_mode(FlightMode.OFFBOARD)
            link.arm()
            stream(link, clock, 3.0, v=(0.0, 0.0, -1.0))
            stream(link, clock, 2.5)  # settle into a hover before comparing
        finally:
            stop.set()
            th.join(2)
        valid = [r for r in readings if r.valid]
        assert len(valid) > 0.9 * len(readings)  # the plausibility filter followed the climb
        h_radar = np.median([r.height_m for r in valid[-5:]])
        h_fc = -link.telemetry().local_position.position_ned_m[2] + 0.15
        assert h_radar == pytest.approx(h_fc, abs=0.25) and h_radar > 2.0
