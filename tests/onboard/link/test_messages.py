"""Message contents (frames, units, fields) checked against the MAVLink XML that pymavlink ships."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pymavlink
import pytest

from onboard.link import Autopilot, FlightMode, decode_mode, encode_mode, messages
from onboard.link._mav import mavlink

COMMON_XML = Path(pymavlink.__file__).parent / "dialects" / "v20" / "common.xml"


def _load(path: Path, into: ET.Element, seen: set[Path]) -> None:
    """common.xml with its <include>s (standard.xml, minimal.xml) merged in."""
    if path in seen:
        return
    seen.add(path)
    root = ET.parse(path).getroot()
    for inc in root.iter("include"):
        _load(path.parent / inc.text.strip(), into, seen)
    for tag in ("enums", "messages"):
        for block in root.iter(tag):
            into.append(block)


@pytest.fixture(scope="module")
def xml() -> ET.Element:
    assert COMMON_XML.exists(), f"pymavlink does not ship {COMMON_XML}"
    merged = ET.Element("mavlink")
    _load(COMMON_XML, merged, set())
    return merged


def enum_value(xml: ET.Element, enum: str, entry: str) -> int:
    for e in xml.iter("enum"):
        if e.get("name") == enum:
            for en in e.iter("entry"):
                if en.get("name") == entry:
                    return int(en.get("value"), 0)
    raise KeyError(f"{enum}.{entry}")


def message_fields(xml: ET.Element, name: str) -> tuple[dict[str, dict[str, str]], set[str]]:
    """Fields of a message with their attributes, and the names after <extensions/>."""
    for m in xml.iter("message"):
        if m.get("name") == name:
            fields, ext, after = {}, set(), False
            for child in m:
                if child.tag == "extensions":
                    after = True
                elif child.tag == "field":
                    fields[child.get("name")] = dict(child.attrib)
                    if after:
                        ext.add(child.get("name"))
            return fields, ext
    raise KeyError(name)


def roundtrip(msg):
    """Pack as MAVLink 2 and decode again, as the flight controller would."""
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    buf = msg.pack(enc)
    assert buf[0] == 0xFD, "must be a MAVLink 2 frame (extensions would be dropped in MAVLink 1)"
    dec = mavlink.MAVLink(None)
    return dec.parse_char(buf)


def assert_local_ned_mask(xml, msg, *, ignored: tuple[str, ...], used: tuple[str, ...]) -> None:
    """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED ignoring exactly ``ignored`` (of
    ``ignored + used``), with no force bit (common.xml's POSITION_TARGET_TYPEMASK)."""
    assert msg.coordinate_frame == enum_value(xml, "MAV_FRAME", "MAV_FRAME_LOCAL_NED")
    bit = lambda n: enum_value(xml, "POSITION_TARGET_TYPEMASK", f"POSITION_TARGET_TYPEMASK_{n}_IGNORE")  # noqa: E731
    for name in ignored:
        assert msg.type_mask & bit(name), f"{name} must be ignored"
    for name in used:
        assert not msg.type_mask & bit(name), f"{name} must be used"
    assert not msg.type_mask & enum_value(xml, "POSITION_TARGET_TYPEMASK", "POSITION_TARGET_TYPEMASK_FORCE_SET")


def test_velocity_setpoint_frame_mask_and_units(xml):
    msg = roundtrip(messages.velocity_setpoint(time_boot_ms=1234, target_system=1, target_component=1,
                                               velocity_ned_mps=(0.5, -0.25, 1.0), yaw_rad=0.3))
    fields, _ = message_fields(xml, "SET_POSITION_TARGET_LOCAL_NED")
    assert fields["vx"]["units"] == "m/s" and fields["yaw"]["units"] == "rad"
    assert_local_ned_mask(xml, msg, ignored=("X", "Y", "Z", "AX", "AY", "AZ", "YAW_RATE"), used=("VX", "VY", "VZ", "YAW"))
    assert (msg.vx, msg.vy, msg.vz) == pytest.approx((0.5, -0.25, 1.0))
    assert msg.yaw == pytest.approx(0.3) and msg.time_boot_ms == 1234


def test_velocity_setpoint_with_yaw_rate_ignores_yaw(xml):
    msg = roundtrip(messages.velocity_setpoint(time_boot_ms=1, target_system=1, target_component=1,
                                               velocity_ned_mps=(0, 0, 0), yaw_rate_rps=0.2))
    assert msg.type_mask & enum_value(xml, "POSITION_TARGET_TYPEMASK", "POSITION_TARGET_TYPEMASK_YAW_IGNORE")
    assert not msg.type_mask & enum_value(xml, "POSITION_TARGET_TYPEMASK", "POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE")
    assert msg.yaw_rate == pytest.approx(0.2)


def test_velocity_setpoint_refuses_nan():
    with pytest.raises(ValueError, match="finite"):
        messages.velocity_setpoint(time_boot_ms=1, target_system=1, target_component=1, velocity_ned_mps=(math.nan, 0, 0))


def test_acceleration_setpoint_flies_the_horizontal_on_acceleration_and_the_vertical_on_velocity(xml):
    msg = roundtrip(messages.acceleration_setpoint(time_boot_ms=99, target_system=1, target_component=1,
                                                   accel_ne_mps2=(0.8, -1.2), velocity_down_mps=0.4, yaw_rad=-0.5))
    fields, _ = message_fields(xml, "SET_POSITION_TARGET_LOCAL_NED")
    assert fields["afx"]["units"] == "m/s/s" and fields["vz"]["units"] == "m/s"
    assert_local_ned_mask(xml, msg, ignored=("X", "Y", "Z", "VX", "VY", "AZ", "YAW_RATE"), used=("VZ", "AX", "AY", "YAW"))
    assert (msg.afx, msg.afy, msg.vz) == pytest.approx((0.8, -1.2, 0.4))
    assert msg.yaw == pytest.approx(-0.5)
    no_yaw = messages.acceleration_setpoint(time_boot_ms=1, target_system=1, target_component=1,
                                            accel_ne_mps2=(0, 0), velocity_down_mps=0.0)
    assert_local_ned_mask(xml, no_yaw, ignored=("YAW", "YAW_RATE"), used=("VZ", "AX", "AY"))


def test_acceleration_setpoint_refuses_nan():
    with pytest.raises(ValueError, match="finite"):
        messages.acceleration_setpoint(time_boot_ms=1, target_system=1, target_component=1,
                                       accel_ne_mps2=(0.0, math.inf), velocity_down_mps=0.0)


def test_landing_target_ardupilot_body_frd_with_position_valid(xml):
    rel = (0.4, -0.3, 12.0)  # forward, right, down: the pad ahead-left below
    msg = roundtrip(messages.landing_target(Autopilot.ARDUPILOT, time_usec=5_000_000, target_rel_body_frd_m=rel))
    fields, ext = message_fields(xml, "LANDING_TARGET")
    assert {"x", "y", "z", "q", "type", "position_valid"} <= ext  # MAVLink 2 extensions
    assert fields["distance"]["units"] == "m" and fields["angle_x"]["units"] == "rad" and fields["x"]["units"] == "m"
    assert msg.frame == enum_value(xml, "MAV_FRAME", "MAV_FRAME_BODY_FRD")
    assert msg.position_valid == 1
    assert (msg.x, msg.y, msg.z) == pytest.approx(rel, abs=1e-5)
    assert msg.distance == pytest.approx(float(np.linalg.norm(rel)), rel=1e-6) and msg.distance > 0
    # ArduPilot reads the line of sight as (-tan(angle_y), tan(angle_x), 1)
    assert -math.tan(msg.angle_y) == pytest.approx(rel[0] / rel[2], rel=1e-5)
    assert math.tan(msg.angle_x) == pytest.approx(rel[1] / rel[2], rel=1e-5)
    assert msg.type == enum_value(xml, "LANDING_TARGET_TYPE", "LANDING_TARGET_TYPE_VISION_FIDUCIAL")
    assert msg.time_usec == 5_000_000


def test_landing_target_ardupilot_refuses_zero_distance():
    with pytest.raises(ValueError, match="distance"):
        messages.landing_target(Autopilot.ARDUPILOT, time_usec=1, target_rel_body_frd_m=(0, 0, 0))


def test_landing_target_px4_absolute_local_ned(xml):
    target = (3.0, -1.5, 0.1)
    msg = roundtrip(messages.landing_target(Autopilot.PX4, time_usec=7, target_local_ned_m=target,
                                            vehicle_local_ned_m=(3.0, -1.5, -9.9)))
    assert msg.frame == enum_value(xml, "MAV_FRAME", "MAV_FRAME_LOCAL_NED")
    assert msg.position_valid == 1
    assert (msg.x, msg.y, msg.z) == pytest.approx(target, abs=1e-5)
    assert msg.distance == pytest.approx(10.0, abs=1e-4)


def test_companion_heartbeat_identifies_an_onboard_controller(xml):
    msg = roundtrip(messages.companion_heartbeat())
    assert msg.type == enum_value(xml, "MAV_TYPE", "MAV_TYPE_ONBOARD_CONTROLLER")
    assert msg.autopilot == enum_value(xml, "MAV_AUTOPILOT", "MAV_AUTOPILOT_INVALID")


def test_arm_command_is_component_arm_disarm_param1(xml):
    msg = roundtrip(messages.command_long(target_system=1, target_component=1,
                                          command=mavlink.MAV_CMD_COMPONENT_ARM_DISARM, params=[1.0]))
    assert msg.command == enum_value(xml, "MAV_CMD", "MAV_CMD_COMPONENT_ARM_DISARM") == 400
    assert msg.param1 == 1.0 and msg.param7 == 0.0


def test_vision_position_estimate_unknown_covariance_marked_nan(xml):
    msg = roundtrip(messages.vision_position_estimate(usec=9, position_m=(1.0, 2.0, -3.0), roll_rad=0.01,
                                                      pitch_rad=-0.02, yaw_rad=1.0))
    fields, _ = message_fields(xml, "VISION_POSITION_ESTIMATE")
    assert fields["x"]["units"] == "m" and fields["yaw"]["units"] == "rad"
    assert math.isnan(msg.covariance[0]) and len(msg.covariance) == 21
    assert (msg.x, msg.y, msg.z) == pytest.approx((1.0, 2.0, -3.0))


def test_px4_custom_mode_layout_and_round_trip():
    custom, main, sub = encode_mode(Autopilot.PX4, FlightMode.OFFBOARD)
    assert (main, sub) == (6, 0) and custom == 6 << 16
    custom, main, sub = encode_mode(Autopilot.PX4, FlightMode.PRECLAND)
    assert custom == (4 << 16) | (9 << 24)
    for mode in (FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.LAND, FlightMode.PRECLAND, FlightMode.POSITION):
        assert decode_mode(Autopilot.PX4, encode_mode(Autopilot.PX4, mode)[0]) is mode


def test_ardupilot_mode_numbers():
    assert encode_mode(Autopilot.ARDUPILOT, FlightMode.OFFBOARD)[0] == 4  # GUIDED
    assert encode_mode(Autopilot.ARDUPILOT, FlightMode.LAND)[0] == 9
    assert decode_mode(Autopilot.ARDUPILOT, 4) is FlightMode.OFFBOARD
    with pytest.raises(ValueError):
        encode_mode(Autopilot.ARDUPILOT, FlightMode.TAKEOFF)


def test_stream_plans_ask_each_autopilot_for_the_imu_it_sends():
    from onboard.link.messages import stream_plan

    ap = {r.message: r for r in stream_plan(Autopilot.ARDUPILOT)}
    px4 = {r.message: r for r in stream_plan(Autopilot.PX4, distance=False)}
    assert "HIGHRES_IMU" not in ap and ap["RAW_IMU"].rate_hz == 50.0 and ap["RAW_IMU"].alternate == "SCALED_IMU2"
    assert px4["HIGHRES_IMU"].rate_hz == 100.0 and "DISTANCE_SENSOR" not in px4
    assert ap["EXTENDED_SYS_STATE"].rate_hz == 5.0 and ap["ATTITUDE"].rate_hz == 50.0


def test_stream_plan_overrides_are_validated():
    from onboard.link.messages import interval_us, stream_plan

    plan = {r.message: r.rate_hz for r in stream_plan(Autopilot.ARDUPILOT, rates_hz={"SYSTEM_TIME": 1.0, "ATTITUDE": 25.0})}
    assert plan["SYSTEM_TIME"] == 1.0 and plan["ATTITUDE"] == 25.0
    with pytest.raises(ValueError, match="unknown MAVLink message 'ATTITUDES'"):
        stream_plan(Autopilot.PX4, rates_hz={"ATTITUDES": 1.0})
    with pytest.raises(ValueError, match="rate for ATTITUDE must be > 0 Hz"):
        stream_plan(Autopilot.PX4, rates_hz={"ATTITUDE": 0.0})
    assert interval_us(50.0) == pytest.approx(20000.0) and interval_us(0.0) == -1.0
