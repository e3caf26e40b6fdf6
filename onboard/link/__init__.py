"""MAVLink link to PX4 / ArduPilot (pymavlink).

    MavLink(url, clock=...)     connect, heartbeat, telemetry requests and waits, setpoints, LANDING_TARGET, commands
    Autopilot, FlightMode       autopilot flavours and the modes tland uses
    ScaledClock(speed)          the clock everything runs on (simulation faster than real time)
    messages                    pure builders of the messages we send (see its docstring for the fields)
"""

from onboard.link import messages
from onboard.link.clock import Clock, ScaledClock
from onboard.link.errors import (
    CommandRejectedError,
    CommandTimeoutError,
    DisarmTimeoutError,
    LandedTimeoutError,
    LinkConnectError,
    LinkError,
    LinkLostError,
    NotArmableError,
    StreamTimeoutError,
    WaitTimeoutError,
)
from onboard.link.mavlink import (
    Attitude,
    Disarmed,
    Distance,
    GlobalPosition,
    Imu,
    LandedState,
    LinkEvent,
    LinkState,
    LocalPosition,
    MavLink,
    StatusText,
    StreamStatus,
    SysStatus,
    Telemetry,
    check_url,
)
from onboard.link.modes import Autopilot, FlightMode, decode_mode, encode_mode, mode_name
from onboard.link.timesync import TimeSync

__all__ = [
    "messages", "Clock", "ScaledClock", "CommandRejectedError", "CommandTimeoutError", "DisarmTimeoutError",
    "LandedTimeoutError", "LinkConnectError", "LinkError", "LinkLostError", "NotArmableError", "StreamTimeoutError",
    "WaitTimeoutError", "Attitude", "Disarmed", "Distance", "GlobalPosition", "Imu", "LandedState", "LinkEvent",
    "LinkState", "LocalPosition", "MavLink", "StatusText", "StreamStatus", "SysStatus", "Telemetry", "check_url",
    "Autopilot", "FlightMode", "decode_mode", "encode_mode", "mode_name", "TimeSync",
]
