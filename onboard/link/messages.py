"""MAVLink messages tland sends, as pure functions (field meanings from common.xml).

SET_POSITION_TARGET_LOCAL_NED (velocity control, own guidance):
    coordinate_frame = MAV_FRAME_LOCAL_NED; vx, vy, vz in m/s (north, east, down of the
    autopilot's local frame); yaw in rad or yaw_rate in rad/s; type_mask ignores position and
    acceleration (and whichever of yaw / yaw rate is unused). PX4 and ArduPilot both accept it.

SET_POSITION_TARGET_LOCAL_NED (horizontal acceleration, PX4 only, :mod:`onboard.guidance.acceleration`):
    afx, afy in m/s^2 and vz in m/s (local NED); type_mask ignores position, vx, vy, afz and the
    yaw rate (and the yaw without one). PX4 takes each axis on its own (mavlink_receiver.cpp:
    NaN where the bit is set). ArduCopter's GUIDED reads position, velocity and acceleration as
    whole groups (GCS_Mavlink.cpp: a group is ignored only when all three of its bits are set), so
    it would fly vx = vy = 0 with the acceleration as a feed-forward: never sent to ArduPilot.

LANDING_TARGET (the autopilot's own precision landing), in the form each autopilot reads:
    ArduPilot (AC_PrecLand_Companion): frame = MAV_FRAME_BODY_FRD, position_valid = 1, x, y, z =
        target position relative to the vehicle in body FRD metres, distance = |(x, y, z)| > 0;
        angle_x = atan2(y, z), angle_y = atan2(-x, z) (rad; ArduPilot reads the line of sight as
        (-tan angle_y, tan angle_x, 1)) filled as well for older firmware.
    PX4 (landing_target_estimator): frame = MAV_FRAME_LOCAL_NED, position_valid = 1, x, y, z =
        absolute target position in the local NED frame, metres.
    time_usec is the autopilot's clock (after TIMESYNC) at the frame's exposure.

VISION_POSITION_ESTIMATE (optional): usec, x, y, z (m) and roll, pitch, yaw (rad) in the
    vision frame, covariance of the 6x6 upper triangle (NaN first element = unknown).

Telemetry requests (what tland asks each autopilot for, :func:`stream_plan`):
    MAV_CMD_SET_MESSAGE_INTERVAL: param1 = message id, param2 = interval in microseconds
        (-1 stops the message, 0 restores the autopilot's default rate). ArduPilot answers
        MAV_RESULT_DENIED for a message it cannot send (measured with ArduCopter 4.5.7 SITL:
        HIGHRES_IMU, TIMESYNC) and streams nothing on its TCP/serial links until asked.
    REQUEST_DATA_STREAM (deprecated, no COMMAND_ACK): a stream group at one rate in Hz. Used only
        when SET_MESSAGE_INTERVAL is refused or unanswered; ArduCopter's groups are
        :data:`ARDUPILOT_DATA_STREAM` (ArduCopter/GCS_Mavlink.cpp, STREAM_*_msgs).
    The IMU: PX4 sends HIGHRES_IMU (SI units); ArduPilot never does and sends RAW_IMU (IMU 0,
        scaled like SCALED_IMU: mG and mrad/s, time_usec since boot; GCS_Common.cpp
        send_raw_imu) and SCALED_IMU2/3 for its other IMUs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from onboard.link._mav import mavlink
from onboard.link.modes import Autopilot

_ENC = mavlink.MAVLink(None)

TYPEMASK_POSITION = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
TYPEMASK_VELOCITY = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                     | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
TYPEMASK_ACCEL = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                  | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)


def velocity_setpoint(*, time_boot_ms: int, target_system: int, target_component: int,
                      velocity_ned_mps: Sequence[float], yaw_rad: float | None = None,
                      yaw_rate_rps: float | None = None) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """A velocity setpoint in the local NED frame with either a yaw or a yaw-rate target (or neither)."""
    vx, vy, vz = (float(v) for v in velocity_ned_mps)
    if not all(math.isfinite(v) for v in (vx, vy, vz)):
        raise ValueError(f"velocity setpoint must be finite, got {(vx, vy, vz)}")
    mask = TYPEMASK_POSITION | TYPEMASK_ACCEL
    if yaw_rad is None:
        mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    if yaw_rate_rps is None:
        mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    return _ENC.set_position_target_local_ned_encode(
        int(time_boot_ms) & 0xFFFFFFFF, target_system, target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
        0.0, 0.0, 0.0, vx, vy, vz, 0.0, 0.0, 0.0,
        float(yaw_rad or 0.0), float(yaw_rate_rps or 0.0))


def acceleration_setpoint(*, time_boot_ms: int, target_system: int, target_component: int,
                          accel_ne_mps2: Sequence[float], velocity_down_mps: float, yaw_rad: float | None = None,
                          ) -> mavlink.MAVLink_set_position_target_local_ned_message:
    """A horizontal acceleration and a vertical velocity setpoint in the local NED frame, with a yaw
    target or none (PX4 only: see the module's docstring)."""
    ax, ay = (float(v) for v in accel_ne_mps2)
    vz = float(velocity_down_mps)
    if not all(math.isfinite(v) for v in (ax, ay, vz)):
        raise ValueError(f"acceleration setpoint must be finite, got a = {(ax, ay)}, vz = {vz}")
    mask = (TYPEMASK_POSITION | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    if yaw_rad is None:
        mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    return _ENC.set_position_target_local_ned_encode(
        int(time_boot_ms) & 0xFFFFFFFF, target_system, target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
        0.0, 0.0, 0.0, 0.0, 0.0, vz, ax, ay, 0.0, float(yaw_rad or 0.0), 0.0)


def landing_target(autopilot: Autopilot, *, time_usec: int, target_rel_body_frd_m: Sequence[float] | None = None,
                   target_local_ned_m: Sequence[float] | None = None, vehicle_local_ned_m: Sequence[float] | None = None,
                   size_rad: tuple[float, float] = (0.0, 0.0)) -> mavlink.MAVLink_landing_target_message:
    """LANDING_TARGET for ``autopilot``.

    ArduPilot needs ``target_rel_body_frd_m``; PX4 needs ``target_local_ned_m`` (and uses
    ``vehicle_local_ned_m`` only to fill ``distance``).
    """
    q = [1.0, 0.0, 0.0, 0.0]
    ttype = mavlink.LANDING_TARGET_TYPE_VISION_FIDUCIAL
    if autopilot is Autopilot.ARDUPILOT:
        if target_rel_body_frd_m is None:
            raise ValueError("ArduPilot's LANDING_TARGET needs the target relative to the body (FRD)")
        x, y, z = (float(v) for v in target_rel_body_frd_m)
        dist = math.sqrt(x * x + y * y + z * z)
        if not dist > 0.0:
            raise ValueError("ArduPilot ignores LANDING_TARGET with distance <= 0")
        zc = max(z, 1e-6)
        return _ENC.landing_target_encode(int(time_usec), 0, mavlink.MAV_FRAME_BODY_FRD,
                                          math.atan2(y, zc), math.atan2(-x, zc), dist, size_rad[0], size_rad[1],
                                          x, y, z, q, ttype, 1)
    if target_local_ned_m is None:
        raise ValueError("PX4's LANDING_TARGET needs the absolute target position in local NED")
    x, y, z = (float(v) for v in target_local_ned_m)
    dist = 0.0
    if vehicle_local_ned_m is not None:
        dist = float(np.linalg.norm(np.subtract((x, y, z), vehicle_local_ned_m)))
    return _ENC.landing_target_encode(int(time_usec), 0, mavlink.MAV_FRAME_LOCAL_NED, 0.0, 0.0, dist,
                                      size_rad[0], size_rad[1], x, y, z, q, ttype, 1)


def vision_position_estimate(*, usec: int, position_m: Sequence[float], roll_rad: float, pitch_rad: float,
                             yaw_rad: float, cov6: np.ndarray | None = None,
                             reset_counter: int = 0) -> mavlink.MAVLink_vision_position_estimate_message:
    cov = [float("nan")] + [0.0] * 20
    if cov6 is not None:
        c = np.asarray(cov6, dtype=float)
        cov = [float(c[i, j]) for i in range(6) for j in range(i, 6)]
    x, y, z = (float(v) for v in position_m)
    return _ENC.vision_position_estimate_encode(int(usec), x, y, z, float(roll_rad), float(pitch_rad), float(yaw_rad),
                                                cov, reset_counter & 0xFF)


def companion_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    """What a companion computer sends: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID."""
    return _ENC.heartbeat_encode(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                 mavlink.MAV_STATE_ACTIVE)


def command_long(*, target_system: int, target_component: int, command: int, params: Sequence[float],
                 confirmation: int = 0) -> mavlink.MAVLink_command_long_message:
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    return _ENC.command_long_encode(target_system, target_component, command, confirmation, *p[:7])


def command_name(command: int) -> str:
    e = mavlink.enums["MAV_CMD"].get(command)
    return e.name if e is not None else f"MAV_CMD {command}"


def result_name(result: int) -> str:
    e = mavlink.enums["MAV_RESULT"].get(result)
    return e.name if e is not None else f"MAV_RESULT {result}"


# ---------------------------------------------------------------------- telemetry requests

@dataclass(frozen=True)
class StreamRequest:
    """One message tland needs, at the rate it needs it; ``alternate`` is asked for instead when the
    autopilot refuses ``message`` (e.g. ArduPilot's SCALED_IMU2 for its RAW_IMU)."""

    message: str
    rate_hz: float
    alternate: str | None = None


PX4_STREAMS: tuple[StreamRequest, ...] = (
    StreamRequest("ATTITUDE", 50.0),
    StreamRequest("HIGHRES_IMU", 100.0, alternate="SCALED_IMU"),
    StreamRequest("DISTANCE_SENSOR", 20.0),
    StreamRequest("LOCAL_POSITION_NED", 30.0),
    StreamRequest("GLOBAL_POSITION_INT", 5.0),
    StreamRequest("EXTENDED_SYS_STATE", 5.0),
    StreamRequest("SYS_STATUS", 2.0),
    StreamRequest("HOME_POSITION", 1.0),
)
ARDUPILOT_STREAMS: tuple[StreamRequest, ...] = (
    StreamRequest("ATTITUDE", 50.0),
    StreamRequest("RAW_IMU", 50.0, alternate="SCALED_IMU2"),
    StreamRequest("DISTANCE_SENSOR", 20.0),
    StreamRequest("LOCAL_POSITION_NED", 30.0),
    StreamRequest("GLOBAL_POSITION_INT", 5.0),
    StreamRequest("EXTENDED_SYS_STATE", 5.0),  # not in any stream group: ArduPilot sends it only when asked by id
    StreamRequest("SYS_STATUS", 2.0),
    StreamRequest("HOME_POSITION", 1.0),
)

ARDUPILOT_DATA_STREAM: dict[str, int] = {
    "RAW_IMU": mavlink.MAV_DATA_STREAM_RAW_SENSORS,
    "SCALED_IMU2": mavlink.MAV_DATA_STREAM_RAW_SENSORS,
    "SCALED_IMU3": mavlink.MAV_DATA_STREAM_RAW_SENSORS,
    "SYS_STATUS": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    "GLOBAL_POSITION_INT": mavlink.MAV_DATA_STREAM_POSITION,
    "LOCAL_POSITION_NED": mavlink.MAV_DATA_STREAM_POSITION,
    "ATTITUDE": mavlink.MAV_DATA_STREAM_EXTRA1,
    "VFR_HUD": mavlink.MAV_DATA_STREAM_EXTRA2,
    "DISTANCE_SENSOR": mavlink.MAV_DATA_STREAM_EXTRA3,
    "SYSTEM_TIME": mavlink.MAV_DATA_STREAM_EXTRA3,
}
"""Message -> the REQUEST_DATA_STREAM group that carries it on ArduCopter (messages in no group,
such as EXTENDED_SYS_STATE and HOME_POSITION, can only be asked for by id)."""


def stream_plan(autopilot: Autopilot, *, distance: bool = True,
                rates_hz: Mapping[str, float] | None = None) -> tuple[StreamRequest, ...]:
    """What tland asks ``autopilot`` for; ``distance=False`` leaves DISTANCE_SENSOR out (the radar is
    not the autopilot's rangefinder); ``rates_hz`` changes or adds messages by name."""
    base = PX4_STREAMS if autopilot is Autopilot.PX4 else ARDUPILOT_STREAMS
    plan = {r.message: r for r in base if distance or r.message != "DISTANCE_SENSOR"}
    for name, hz in (rates_hz or {}).items():
        message_id(name)  # validates the name
        if not (math.isfinite(hz) and hz > 0):
            raise ValueError(f"rate for {name} must be > 0 Hz, got {hz}")
        old = plan.get(name)
        plan[name] = StreamRequest(name, float(hz), old.alternate if old else None)
    return tuple(plan.values())


def message_id(name: str) -> int:
    """The common-dialect id of a message name (``"ATTITUDE"`` -> 30)."""
    mid = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
    if mid is None:
        raise ValueError(f"unknown MAVLink message {name!r} (common dialect)")
    return int(mid)


def message_name(mid: int) -> str:
    cls = mavlink.mavlink_map.get(int(mid))
    return cls.msgname if cls is not None else f"message {mid}"


def interval_us(rate_hz: float) -> float:
    """SET_MESSAGE_INTERVAL's param2 for a rate: microseconds, -1 (stop) for rate <= 0."""
    return 1e6 / rate_hz if rate_hz > 0 else -1.0


def request_data_stream(*, target_system: int, target_component: int, stream_id: int, rate_hz: float,
                        start: bool = True) -> mavlink.MAVLink_request_data_stream_message:
    return _ENC.request_data_stream_encode(target_system, target_component, stream_id,
                                           max(1, min(0xFFFF, round(rate_hz))), 1 if start else 0)


def data_stream_name(stream_id: int) -> str:
    e = mavlink.enums["MAV_DATA_STREAM"].get(stream_id)
    return e.name.removeprefix("MAV_DATA_STREAM_") if e is not None else f"stream {stream_id}"


def severity_name(severity: int) -> str:
    e = mavlink.enums["MAV_SEVERITY"].get(severity)
    return e.name.removeprefix("MAV_SEVERITY_") if e is not None else str(severity)
