"""Autopilot flavours and their flight modes, encoded as each autopilot puts them in HEARTBEAT.

PX4 packs ``custom_mode`` as ``main_mode << 16 | sub_mode << 24`` (px4_custom_mode.h):
main modes MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub modes
READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6, PRECLAND 9.
ArduCopter's ``custom_mode`` is the mode number: STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4,
LOITER 5, RTL 6, LAND 9, BRAKE 17, GUIDED_NOGPS 20.
"""

from __future__ import annotations

import enum


class Autopilot(enum.Enum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


# MAV_AUTOPILOT values (common.xml)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12


class FlightMode(enum.Enum):
    """The modes tland needs, named by what they do; each autopilot has its own name for them."""

    MANUAL = "manual"
    POSITION = "position"     # PX4 POSCTL, ArduPilot LOITER (pilot position hold)
    OFFBOARD = "offboard"     # PX4 OFFBOARD, ArduPilot GUIDED: follow the companion's setpoints
    HOLD = "hold"             # PX4 AUTO.LOITER, ArduPilot BRAKE: stop and hold
    TAKEOFF = "takeoff"       # PX4 AUTO.TAKEOFF (ArduPilot takes off inside GUIDED)
    LAND = "land"             # PX4 AUTO.LAND, ArduPilot LAND
    PRECLAND = "precland"     # PX4 AUTO.PRECLAND, ArduPilot LAND with PLND_ENABLED
    RTL = "rtl"
    OTHER = "other"


_PX4: dict[FlightMode, tuple[int, int]] = {
    FlightMode.MANUAL: (1, 0),
    FlightMode.POSITION: (3, 0),
    FlightMode.OFFBOARD: (6, 0),
    FlightMode.HOLD: (4, 3),
    FlightMode.TAKEOFF: (4, 2),
    FlightMode.LAND: (4, 6),
    FlightMode.PRECLAND: (4, 9),
    FlightMode.RTL: (4, 5),
}

_APM: dict[FlightMode, int] = {
    FlightMode.MANUAL: 0,
    FlightMode.POSITION: 5,
    FlightMode.OFFBOARD: 4,
    FlightMode.HOLD: 17,
    FlightMode.LAND: 9,
    FlightMode.PRECLAND: 9,  # ArduCopter precision landing runs inside LAND
    FlightMode.RTL: 6,
}

MODE_NAMES = {
    Autopilot.PX4: {
        FlightMode.MANUAL: "MANUAL", FlightMode.POSITION: "POSCTL", FlightMode.OFFBOARD: "OFFBOARD",
        FlightMode.HOLD: "AUTO.LOITER", FlightMode.TAKEOFF: "AUTO.TAKEOFF", FlightMode.LAND: "AUTO.LAND",
        FlightMode.PRECLAND: "AUTO.PRECLAND", FlightMode.RTL: "AUTO.RTL", FlightMode.OTHER: "OTHER",
    },
    Autopilot.ARDUPILOT: {
        FlightMode.MANUAL: "STABILIZE", FlightMode.POSITION: "LOITER", FlightMode.OFFBOARD: "GUIDED",
        FlightMode.HOLD: "BRAKE", FlightMode.TAKEOFF: "GUIDED", FlightMode.LAND: "LAND",
        FlightMode.PRECLAND: "LAND", FlightMode.RTL: "RTL", FlightMode.OTHER: "OTHER",
    },
}


def autopilot_of(mav_autopilot: int) -> Autopilot | None:
    if mav_autopilot == MAV_AUTOPILOT_PX4:
        return Autopilot.PX4
    if mav_autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Autopilot.ARDUPILOT
    return None


def mav_autopilot_of(ap: Autopilot) -> int:
    return MAV_AUTOPILOT_PX4 if ap is Autopilot.PX4 else MAV_AUTOPILOT_ARDUPILOTMEGA


def encode_mode(ap: Autopilot, mode: FlightMode) -> tuple[int, int, int]:
    """``(custom_mode, main, sub)``: custom_mode for HEARTBEAT, main/sub for MAV_CMD_DO_SET_MODE params 2/3."""
    if ap is Autopilot.PX4:
        if mode not in _PX4:
            raise ValueError(f"PX4 has no {mode.value} mode")
        main, sub = _PX4[mode]
        return (main << 16) | (sub << 24), main, sub
    if mode not in _APM:
        raise ValueError(f"ArduCopter has no {mode.value} mode (takeoff happens inside GUIDED)")
    n = _APM[mode]
    return n, n, 0


def decode_mode(ap: Autopilot, custom_mode: int) -> FlightMode:
    if ap is Autopilot.PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for mode, (m, s) in _PX4.items():
            if m == main and (s == sub or m != 4):
                return mode
        return FlightMode.OTHER
    for mode, n in _APM.items():
        if n == custom_mode and mode is not FlightMode.PRECLAND:
            return mode
    return FlightMode.OTHER


def mode_from_set_mode(ap: Autopilot, main: int, sub: int) -> FlightMode:
    """The mode a MAV_CMD_DO_SET_MODE (param2 = main/custom, param3 = sub) asks for."""
    if ap is Autopilot.PX4:
        return decode_mode(ap, (main << 16) | (sub << 24))
    return decode_mode(ap, main)


def mode_name(ap: Autopilot, mode: FlightMode) -> str:
    return MODE_NAMES[ap][mode]
