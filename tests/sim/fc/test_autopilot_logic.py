"""sim.fc.AutopilotLogic: the PX4-like and ArduPilot-like behaviour, message by message (no I/O)."""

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
DISARM = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
F = mavlink.MAV_RESULT_FAILED


def logic(flavour, **cfg):
    """Pre-arm checks passed at once unless a test says otherwise."""
    cfg.setdefault("prearm_s", 0.0)
    return AutopilotLogic(flavour, FcConfig(**cfg))


def texts(lg):
    return [t for _, t in lg.take_texts()]


def test_px4_refuses_offboard_without_a_setpoint_stream_then_accepts():
    lg = logic(Autopilot.PX4)
    lg.step(view(0.0))
    ack = lg.on_command(0.1, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and lg.mode is FlightMode.POSITION
    t = stream(lg, 0.2, 1.2)
    assert lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD)).result == A
    assert lg.mode is FlightMode.OFFBOARD
    assert lg.on_command(t, cmd(*ARM)).result == A and lg.armed
    out = lg.step(view(t))
    assert out.velocity_ned_mps[2] == pytest.approx(-1.0) and not out.motors_off


def test_px4_flies_each_axis_on_its_own_setpoint_and_its_velocity_bias_only_on_velocity_axes():
    # mavlink_receiver.cpp / PositionControl: horizontal acceleration with a vertical velocity; the
    # velocity estimate's bias moves the vehicle only on the axes its velocity loop flies
    lg = logic(Autopilot.PX4, velocity_estimate_bias_mps=(0.2, -0.1))
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    lg.on_command(t, cmd(*ARM))
    lg.on_setpoint(t, messages.acceleration_setpoint(time_boot_ms=0, target_system=1, target_component=1,
                                                     accel_ne_mps2=(0.5, -0.3), velocity_down_mps=0.4))
    out = lg.step(view(t + 0.05, z=-2.0, on_ground=False))
    assert out.acceleration_ned_mps2[:2] == pytest.approx((0.5, -0.3)) and math.isnan(out.acceleration_ned_mps2[2])
    assert out.velocity_ned_mps == pytest.approx((0.0, 0.0, 0.4))  # no bias added on the acceleration axes
    lg.on_setpoint(t + 0.1, sp((0.1, 0.0, 0.0)))
    out = lg.step(view(t + 0.15, z=-2.0, on_ground=False))
    assert out.acceleration_ned_mps2 is None
    assert out.velocity_ned_mps == pytest.approx((0.3, -0.1, 0.0))  # a velocity setpoint: flown off by the bias


@pytest.mark.parametrize("action, expected", [(LossAction.HOLD, FlightMode.HOLD), (LossAction.LAND, FlightMode.LAND)])
def test_px4_offboard_stream_loss_falls_back_per_policy(action, expected):
    lg = logic(Autopilot.PX4, loss_action=action, offboard_loss_s=1.0)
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
    lg = logic(Autopilot.PX4)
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
        lg = logic(Autopilot.PX4)
        lg.step(view(0.0))
        lg.on_command(0.0, cmd(*ARM))
        assert lg.on_command(0.1, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, param7)).result == A
        assert lg.mode is FlightMode.TAKEOFF
        assert lg._takeoff_alt_m == pytest.approx(expected_alt)
        texts = [t for _, t in lg.take_texts()]
        assert any("below home" in t for t in texts) == (param7 == 3.0)


def test_px4_arming_in_offboard_needs_the_stream():
    lg = logic(Autopilot.PX4)
    lg.step(view(0.0))
    t = stream(lg, 0.0, 1.0)
    lg.on_command(t, set_mode(Autopilot.PX4, FlightMode.OFFBOARD))
    ack = lg.on_command(t + 5.0, cmd(*ARM))  # stream stopped 5 s ago
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and not lg.armed


def test_disarm_in_flight_refused_without_force():
    lg = logic(Autopilot.PX4)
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
    lg = logic(Autopilot.ARDUPILOT)
    assert lg.on_command(0.0, cmd(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500)).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_ardupilot_guided_ignores_setpoints_on_the_ground_until_takeoff():
    lg = logic(Autopilot.ARDUPILOT)
    lg.step(view(0.0))
    assert lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD)).result == A  # GUIDED, no stream needed
    assert lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)).result == mavlink.MAV_RESULT_DENIED
    lg.on_command(0.1, cmd(*ARM))
    stream(lg, 0.1, 0.5, v=(0.0, 0.0, -2.0))
    assert lg.step(view(0.5)).velocity_ned_mps[2] > 0  # still pressed on the ground
    assert lg.on_command(0.6, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)).result == A
    assert lg.step(view(0.7)).velocity_ned_mps[2] > 0  # arming delay and spool-up (3 s after arming)
    assert lg.step(view(3.2)).velocity_ned_mps[2] < 0  # climbing to 2 m
    out = lg.step(view(5.0, z=-2.0, on_ground=False))  # reached: hold there
    assert out.position_ned_m is not None
    stream(lg, 5.1, 5.5, v=(0.5, 0.0, 0.0))
    assert lg.step(view(5.5, z=-2.0, on_ground=False)).velocity_ned_mps[0] == pytest.approx(0.5)


def test_ardupilot_guided_timeout_stops_the_vehicle():
    lg = logic(Autopilot.ARDUPILOT, guided_timeout_s=3.0)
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


def body_target(rel=(1.0, -0.5, 8.0)):
    return messages.landing_target(Autopilot.ARDUPILOT, time_usec=0, target_rel_body_frd_m=rel)


def feed_targets(lg, t0, t1, z=-8.0, hz=10.0, rel=(1.0, -0.5, 8.0)):
    t = t0
    while t < t1:
        lg.on_landing_target(t, body_target(rel))
        lg.step(view(t, z=z, on_ground=False))
        t += 1.0 / hz
    return t


def test_ardupilot_precision_landing_steers_only_once_its_estimator_is_initialised():
    lg = logic(Autopilot.ARDUPILOT)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    lg.armed = True
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.LAND))
    assert texts(lg) == ["PrecLand: Failsafe Measures"]  # LAND without a target (measured)
    t = feed_targets(lg, 0.1, 1.0)
    assert texts(lg) == ["PrecLand: Target Found"]
    out = lg.step(view(t, z=-8.0, on_ground=False))
    assert out.velocity_ned_mps[:2] == pytest.approx([0.0, 0.0])  # initialising: descends vertically
    t = feed_targets(lg, t, 2.3)
    assert texts(lg) == ["PrecLand: Init Complete"]  # 2 s after Target Found
    out = lg.step(view(t, z=-8.0, on_ground=False))
    assert out.velocity_ned_mps[0] > 0 and out.velocity_ned_mps[1] < 0 and out.velocity_ned_mps[2] > 0
    assert lg.landing_target_local == pytest.approx([1.0, -0.5, 0.0])


def test_ardupilot_precision_landing_init_fails_on_a_gap_and_loses_the_target_after_2_s():
    lg = logic(Autopilot.ARDUPILOT)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    lg.armed = True
    t = feed_targets(lg, 0.0, 0.5)
    lg.step(view(t + 0.35, z=-8.0, on_ground=False))
    assert texts(lg) == ["PrecLand: Target Found"]  # a 0.45 s gap is allowed
    lg.step(view(t + 0.55, z=-8.0, on_ground=False))
    assert texts(lg) == ["PrecLand: Init Failed"]  # more than 0.5 s while initialising
    t = feed_targets(lg, t + 1.0, t + 3.5)
    assert texts(lg) == ["PrecLand: Target Found", "PrecLand: Init Complete"] and lg.precland_acquired
    lg.step(view(t + 1.8, z=-8.0, on_ground=False))
    assert lg.precland_acquired  # predicted on for up to 2 s
    lg.step(view(t + 2.0, z=-8.0, on_ground=False))
    assert texts(lg) == ["PrecLand: Target Lost"] and not lg.precland_acquired


def test_ardupilot_refuses_landing_targets_in_another_frame_saying_so():
    lg = logic(Autopilot.ARDUPILOT)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    wrong = messages.landing_target(Autopilot.PX4, time_usec=0, target_local_ned_m=(1.0, 0.0, 0.0))
    for i in range(5):
        lg.on_landing_target(0.1 * i, wrong)
    assert lg.landing_target_local is None and lg.landing_targets == 0
    assert texts(lg) == ["Plnd: Frame not supported"]  # once, not for every message


def test_px4_takes_landing_targets_only_in_local_ned():
    lg = logic(Autopilot.PX4)
    lg.step(view(0.0, z=-8.0, on_ground=False))
    lg.on_landing_target(0.1, body_target())
    assert lg.landing_targets == 0
    assert texts(lg) == [f"landing target: coordinate frame {mavlink.MAV_FRAME_BODY_FRD} unsupported"]
    lg.on_landing_target(0.2, messages.landing_target(Autopilot.PX4, time_usec=0, target_local_ned_m=(1.0, 2.0, 0.0)))
    assert lg.landing_targets == 1 and lg.landing_target_local == pytest.approx([1.0, 2.0, 0.0])


def ardupilot_taking_off(alt=4.0, delay_s=0.0):
    lg = logic(Autopilot.ARDUPILOT, takeoff_delay_s=delay_s)
    lg.step(view(0.0))
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD))
    assert lg.on_command(0.1, cmd(*ARM)).result == A
    assert lg.on_command(0.2, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)).result == A
    return lg


def test_ardupilot_guided_takeoff_climbs_only_after_the_arming_delay_and_spool_up():
    lg = ardupilot_taking_off(2.0, delay_s=3.0)  # armed at 0.1
    out = lg.step(view(2.9))
    assert out.velocity_ned_mps[2] > 0 and lg.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND
    out = lg.step(view(3.2))
    assert out.velocity_ned_mps[2] < 0 and lg.landed_state() == mavlink.MAV_LANDED_STATE_TAKEOFF


def test_ardupilot_guided_takeoff_is_ended_by_any_setpoint_in_the_air():
    lg = ardupilot_taking_off(4.0)
    lg.step(view(0.3))
    assert lg.landed_state() == mavlink.MAV_LANDED_STATE_TAKEOFF
    assert lg.step(view(1.0, z=-1.0, on_ground=False)).velocity_ned_mps[2] < 0  # climbing
    lg.on_setpoint(1.1, sp((0.0, 0.0, 0.0)))
    out = lg.step(view(1.2, z=-1.1, on_ground=False))
    assert out.velocity_ned_mps == pytest.approx([0.0, 0.0, 0.0])  # the setpoint rules, the takeoff is over
    assert lg.landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR
    lg.step(view(5.0, z=-1.1, on_ground=False))  # no more setpoints: GUID_TIMEOUT stops it, it never resumes the climb
    assert lg.step(view(5.1, z=-1.1, on_ground=False)).position_ned_m == pytest.approx([0.0, 0.0, -1.1])


def test_ardupilot_zero_velocity_setpoints_keep_a_landed_vehicle_down_until_it_disarms_itself():
    """Issue 13's cancelled takeoff: IDLE guidance streaming zeros during the GUIDED takeoff."""
    lg = ardupilot_taking_off(1.0)
    t = 0.2
    while t < 12.0 and lg.armed:
        lg.on_setpoint(t, sp((0.0, 0.0, 0.0)))
        out = lg.step(view(t))
        assert out.velocity_ned_mps[2] >= 0  # never told to climb
        t += 0.04
    assert not lg.armed and 10.0 <= t <= 11.5  # DISARM_DELAY after the land detector (1 s) and the arming
    assert "Disarming motors" in texts(lg)


def test_ardupilot_armed_on_the_ground_without_takeoff_disarms_after_10_s():
    lg = logic(Autopilot.ARDUPILOT)
    lg.step(view(0.0))
    lg.on_command(0.0, set_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD))
    lg.on_command(2.0, cmd(*ARM))
    lg.step(view(11.9))
    assert lg.armed
    lg.step(view(12.1))
    assert not lg.armed


def test_ardupilot_climb_setpoint_after_a_cancelled_takeoff_lifts_off():
    lg = ardupilot_taking_off(3.0)
    lg.on_setpoint(0.3, sp((0.0, 0.0, 0.0)))  # cancels the takeoff
    assert lg.step(view(0.4)).velocity_ned_mps[2] > 0
    lg.on_setpoint(0.5, sp((0.0, 0.0, -1.0)))  # auto-armed by the takeoff: a climb command flies
    assert lg.step(view(0.6)).velocity_ned_mps[2] == pytest.approx(-1.0)


def test_ardupilot_disarm_is_refused_until_the_land_detector_confirms():
    lg = ardupilot_taking_off(2.0)
    lg.step(view(3.0, z=-2.0, on_ground=False))
    assert lg.on_command(3.1, cmd(*DISARM)).result == F  # flying: MAV_RESULT_FAILED, no text
    lg.on_setpoint(3.2, sp((0.0, 0.0, 0.5)))
    lg.step(view(6.0, z=0.0, on_ground=True))  # touchdown
    lg.step(view(6.6, on_ground=True))
    assert lg.on_command(6.6, cmd(*DISARM)).result == F and lg.armed
    assert lg.landed_state() == mavlink.MAV_LANDED_STATE_IN_AIR  # what ArduCopter reports until land_complete
    lg.step(view(7.05, on_ground=True))
    assert lg.landed_state() == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert lg.on_command(7.1, cmd(*DISARM)).result == A and not lg.armed
    assert texts(lg)[-1] == "Disarming motors"


def test_ardupilot_land_disarms_by_itself_once_landed():
    lg = ardupilot_taking_off(2.0)
    lg.step(view(3.0, z=-2.0, on_ground=False))
    lg.on_command(3.1, set_mode(Autopilot.ARDUPILOT, FlightMode.LAND))
    assert lg.landed_state() == mavlink.MAV_LANDED_STATE_LANDING
    lg.step(view(7.0, on_ground=True))
    lg.step(view(7.9, on_ground=True))
    assert lg.armed
    assert lg.step(view(8.05, on_ground=True)).motors_off and not lg.armed


def test_px4_disarm_in_flight_is_denied_with_its_reason():
    lg = logic(Autopilot.PX4)
    lg.step(view(0.0))
    lg.on_command(0.0, cmd(*ARM))
    lg.step(view(1.0, z=-3.0, on_ground=False))
    assert lg.on_command(1.1, cmd(*DISARM)).result == mavlink.MAV_RESULT_DENIED
    assert "Disarming denied: not landed" in texts(lg)


def test_land_then_auto_disarm_after_the_land_detector_and_com_disarm_land():
    lg = logic(Autopilot.PX4, disarm_after_land_s=2.0)
    lg.step(view(0.0, z=-1.0, on_ground=False))
    lg.armed = True
    lg.on_command(0.0, cmd(mavlink.MAV_CMD_NAV_LAND))
    assert lg.mode is FlightMode.LAND
    lg.step(view(0.5, z=-1.0, on_ground=False))
    lg.step(view(1.0, on_ground=True))
    lg.step(view(2.0, on_ground=True))  # landed after 1 s on the ground
    assert "Landing detected" in texts(lg)
    lg.step(view(3.9, on_ground=True))
    assert lg.armed
    assert lg.step(view(4.05, on_ground=True)).motors_off and not lg.armed


def test_px4_armed_without_taking_off_disarms_after_com_disarm_prflt():
    lg = logic(Autopilot.PX4)
    lg.step(view(0.0))
    lg.on_command(1.0, cmd(*ARM))
    lg.step(view(10.9))
    assert lg.armed
    lg.step(view(11.1))
    assert not lg.armed and "Disarmed by auto preflight disarming" in texts(lg)


@pytest.mark.parametrize("flavour, result, text", [
    (Autopilot.PX4, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "Arming denied: Resolve system health failures first"),
    (Autopilot.ARDUPILOT, mavlink.MAV_RESULT_FAILED, "Arm: Need Position Estimate"),
])
def test_arming_is_refused_until_the_prearm_checks_pass(flavour, result, text):
    lg = logic(flavour, prearm_s=5.0)
    lg.step(view(0.0))
    assert not lg.prearm_ok(4.9) and lg.prearm_ok(5.0)
    assert lg.on_command(1.0, cmd(*ARM)).result == result and not lg.armed
    assert text in texts(lg)
    assert lg.on_command(5.0, cmd(*ARM)).result == A and lg.armed


def test_ardupilot_repeats_its_prearm_failure_every_30_s_and_force_arms():
    lg = logic(Autopilot.ARDUPILOT, prearm_s=100.0)
    for t in (0.0, 10.0, 29.0, 31.0):
        lg.step(view(t))
    assert texts(lg) == ["PreArm: Need Position Estimate"] * 2
    assert lg.on_command(32.0, cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0)).result == A


def test_ardupilot_hover_after_takeoff_is_not_a_guided_timeout():
    lg = logic(Autopilot.ARDUPILOT, guided_timeout_s=3.0, loss_action=LossAction.LAND)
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
