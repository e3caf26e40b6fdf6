"""sim.fc.AutopilotLogic: the PX4-like and ArduPilot-like behaviour, message by message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.link import Autopilot, FlightMode, encode_mode, messages
from onboard.link._mav import mavlink
from sim.fc import AutopilotLogic, FcConfig, LossAction, VehicleView

A = mavlink.MAV_RESULT_ACCEPTED


def view(t, z=0.0, on_ground=True, xy=(0.0, 0.0)):
    return VehicleView(t_s=t, position_ned_m=np.array([xy[0], xy[1], z]), velocity_ned_mps=np.zeros(3), yaw_rad=0.0,
                       roll_rad=0.0, pitch_rad=0.0, on_ground=on_ground)


def cmd(command, *params):
    return messages.command_long(target_system=1, target_component=1, command=command, params=params)


def set_mode(flavour, mode):
    _, main, sub = encode_mode(flavour, mode)
    return cmd(mavlink.MAV_CMD_DO_SET_MODE, 1.0, float(main), float(sub))


def sp(v=(0.0, 0.0, -1.0)):
    return messages.velocity_setpoint(time_boot_ms=0, target_system=1, target_component=1, velocity_ned_mps=v, yaw_rad=0.0)


def stream(logic, t0, t1, hz=20.0, v=(0.0, 0.0, -1.0)):
    t = t0
    while t < t1:
        logic.on_setpoint(t, sp(v))
        t += 1.0 / hz
    return t


ARM = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)


def test_px4_refuses_offboard_without_a_setpoint_stream_then_accepts():
    lg = AutopilotLogic(Autopilot.PX4)
    lg.step(view(0.0))
    ack = lg.on_command(0.1, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and lg.mode is FlightMode.POSITION
    t = stream(lg, 0.2, 1.2)
    assert lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD)).result == A
    assert lg.mode is FlightMode.OFFBOARD
    assert lg.on_command(t, cmd(*ARM)).result == A and lg.armed
    out = lg.step(view(t))
    assert out.velocity_ned_mps[2] == pytest.approx(-1.0) and not out.motors_off


@pytest.mark.parametrize("action, expected", [(LossAction.HOLD, FlightMode.HOLD), (LossAction.LAND, FlightMode.LAND)])
def test_px4_offboard_stream_loss_falls_back_per_policy(action, expected):
    lg = AutopilotLogic(Autopilot.PX4, FcConfig(loss_action=action, offboard_loss_s=1.0))
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    lg.on_command(t, cmd(*ARM))
    lg.step(view(t + 0.9, z=-5.0, on_ground=False))
    assert lg.mode is FlightMode.OFFBOARD  # 0.9 s gap: still inside COM_OF_LOSS_T
    lg.step(view(t + 1.2, z=-5.0, on_ground=False))
    assert lg.mode is expected
    assert any("offboard lost" in text.lower() for _, text in lg.take_texts())
    stream(lg, t + 1.3, t + 2.0)  # the stream coming back does not re-enter OFFBOARD by itself
    lg.step(view(t + 2.0, z=-5.0, on_ground=False))
    assert lg.mode is expected


def test_px4_hold_keeps_the_position_where_the_failsafe_hit():
    lg = AutopilotLogic(Autopilot.PX4)
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    lg.on_command(t, cmd(*ARM))
    lg.step(view(t + 2.0, z=-7.0, on_ground=False, xy=(1.0, 2.0)))
    out = lg.step(view(t + 2.1, z=-6.9, on_ground=False, xy=(1.0, 2.0)))
    assert out.position_ned_m is not None
    assert out.position_ned_m == pytest.approx([1.0, 2.0, -7.0])


def test_px4_takeoff_altitude_is_above_mean_sea_level():
    home = FcConfig().home_amsl_m
    for param7, expected_alt in ((home + 4.0, 4.0), (math.nan, FcConfig().default_takeoff_alt_m),
                                 (3.0, FcConfig().default_takeoff_alt_m)):   # 3 m AMSL: below home
        lg = AutopilotLogic(Autopilot.PX4)
        lg.step(view(0.0))
        lg.on_command(0.0, cmd(*ARM))
        assert lg.on_command(0.1, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, param7)).result == A
        assert lg.mode is FlightMode.TAKEOFF
        assert lg._takeoff_alt_m == pytest.approx(expected_alt)
        texts = [t for _, t in lg.take_texts()]
        assert any("below home" in t for t in texts) == (param7 == 3.0)


def test_px4_arming_in_offboard_needs_the_stream():
    lg = AutopilotLogic(Autopilot.PX4)
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    ack = lg.on_command(t + 5.0, cmd(*ARM))  # stream stopped 5 s ago
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and not lg.armed


def test_disarm_in_flight_refused_without_force():
    lg = AutopilotLogic(Autopilot.PX4)
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    lg.on_command(t, cmd(*ARM))
    lg.step(view(t, z=-3.0, on_ground=False))
    assert lg.on_command(t, cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)).result == mavlink.MAV_RESULT_DENIED
    assert lg.armed
    assert lg.on_command(t, cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)).result == A
    assert not lg.armed


def test_unknown_command_is_unsupported_not_silent():
    lg = AutopilotLogic(Autopilot.ARDUPILOT)
    assert lg.on_command(0.0, cmd(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500)).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_ardupilot_guided_ignores_setpoints_on_the_ground_until_takeoff():
    lg = AutopilotLogic(Autopilot.ARDUPILOT)
    lg.step(view(0.0))
    assert lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD)).result == A  # GUIDED, no stream needed
    assert lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)).result == mavlink.MAV_RESULT_DENIED
    lg.on_command(0.1, cmd(*ARM))
    stream(lg, 0.1, 0.5, v=(0.0, 0.0, -2.0))
    assert lg.step(view(0.5)).velocity_ned_mps[2] > 0  # still pressed on the ground
    assert lg.on_command(0.6, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)).result == A
    assert lg.step(view(0.7)).velocity_ned_mps[2] < 0  # climbing to 2 m
    out = lg.step(view(3.0, z=-2.0, on_ground=False))  # reached: hold there
    assert out.position_ned_m is not None
    stream(lg, 3.1, 3.5, v=(0.5, 0.0, 0.0))
    assert lg.step(view(3.5, z=-2.0, on_ground=False)).velocity_ned_mps[0] == pytest.approx(0.5)


def test_ardupilot_guided_timeout_stops_the_vehicle():
    lg = AutopilotLogic(Autopilot.ARDUPILOT, FcConfig(guided_timeout_s=3.0))
    lg.step(view(0.0))
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD))
    lg.on_command(0.0, cmd(*ARM))
    lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0))
    lg.step(view(2.0, z=-1.0, on_ground=False))
    stream(lg, 2.0, 3.0, v=(0.0, 0.0, 0.5))
    assert lg.step(view(3.0, z=-1.0, on_ground=False)).velocity_ned_mps[2] == pytest.approx(0.5)
    out = lg.step(view(6.5, z=-2.0, on_ground=False, xy=(0.3, 0.0)))
    assert out.position_ned_m == pytest.approx([0.3, 0.0, -2.0])  # stopped where it was
    assert lg.mode is FlightMode.OFFBOARD


def test_ardupilot_precision_landing_steers_to_the_body_frd_target():
    lg = AutopilotLogic(Autopilot.ARDUPILOT)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    lg.armed = True
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.LAND))
    lt = messages.landing_target(Autopilot.ARDUPILOT, time_usec=0, target_rel_body_frd_m=(1.0, -0.5, 8.0))
    lg.on_landing_target(0.1, lt)
    out = lg.step(view(0.2, z=-8.0, on_ground=False))
    assert out.velocity_ned_mps[0] > 0 and out.velocity_ned_mps[1] < 0 and out.velocity_ned_mps[2] > 0
    assert lg.landing_target_local == pytest.approx([1.0, -0.5, 0.0])


def test_ardupilot_ignores_landing_target_in_the_wrong_frame():
    lg = AutopilotLogic(Autopilot.ARDUPILOT)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    wrong = messages.landing_target(Autopilot.PX4, time_usec=0, target_local_ned_m=(1.0, 0.0, 0.0))
    lg.on_landing_target(0.1, wrong)
    assert lg.landing_target_local is None and lg.landing_targets == 0


def test_land_then_auto_disarm_after_touchdown():
    lg = AutopilotLogic(Autopilot.PX4, FcConfig(disarm_after_land_s=1.0))
    lg.step(view(0.0, z=-1.0, on_ground=False))
    lg.armed = True
    lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_LAND))
    assert lg.mode is FlightMode.LAND
    lg.step(view(1.0, on_ground=True))
    assert lg.armed
    assert lg.step(view(2.1, on_ground=True)).motors_off and not lg.armed


def test_ardupilot_hover_after_takeoff_is_not_a_guided_timeout():
    lg = AutopilotLogic(Autopilot.ARDUPILOT, FcConfig(guided_timeout_s=3.0, loss_action=LossAction.LAND))
    lg.step(view(0.0))
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD))
    lg.on_command(0.0, cmd(*ARM))
    lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0))
    lg.step(view(2.0, z=-1.0, on_ground=False))  # takeoff done, no setpoint yet
    lg.step(view(9.0, z=-1.0, on_ground=False))
    assert lg.mode is FlightMode.OFFBOARD
    stream(lg, 9.0, 9.5, v=(0.0, 0.0, 0.2))
    lg.step(view(13.0, z=-1.0, on_ground=False))  # the stream stopped 3.5 s ago: now it is a timeout
    assert lg.mode is FlightMode.LAND
