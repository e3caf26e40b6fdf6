"""The autopilot parameters tland depends on, per autopilot and mode: one table, used by
``tland onboard check`` (which reads them from the vehicle) and by onboard/README.md (whose
set-up tables are generated from it; a test fails when they differ).

    rules = select(Autopilot.ARDUPILOT, {Profile.AUTOPILOT}, radar_mavlink=True)
    result = evaluate(rule, value)                 # OK, SET, MISSING, ...
    markdown(Autopilot.PX4, Profile.OWN)           # the README's table for that case

Profiles: ``own`` (tland's guidance flies the vehicle with velocity setpoints: PX4 OFFBOARD,
ArduPilot GUIDED), ``autopilot`` (the autopilot's own precision landing on tland's
LANDING_TARGET), ``gnss-denied`` (on top of either: the autopilot's estimator runs on tland's
VISION_POSITION_ESTIMATE, ``--vision-position``, instead of GNSS). Rules marked ``radar_mavlink``
apply only with ``--radar mavlink`` (the autopilot's rangefinder as tland's height).

Values and their meanings are the autopilots' own parameter definitions: ArduCopter 4.5
(ArduCopter/Parameters.cpp, AC_PrecLand, AP_RangeFinder, AP_VisualOdom, AP_NavEKF_Source) and
PX4 v1.15 (the build's parameters.json). An advisory rule is reported, but does not fail the check.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from onboard.link.modes import Autopilot


class Profile(enum.Enum):
    OWN = "own"
    AUTOPILOT = "autopilot"
    GNSS_DENIED = "gnss-denied"


class Status(enum.Enum):
    OK = "OK"            # present and as needed
    SET = "SET"          # present, must be changed
    MISSING = "MISSING"  # the autopilot does not have it (wrong firmware or feature not built)
    ADVISE = "ADVISE"    # advisory rule not met: worth changing, not a failure
    INFO = "INFO"        # shown for the integrator, nothing is needed
    NA = "N/A"           # not on this autopilot, and not needed there (another version's name)

    @property
    def fails(self) -> bool:
        return self in (Status.SET, Status.MISSING)


def _same(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-6 * max(1.0, abs(b))


@dataclass(frozen=True)
class Need:
    """What a value must be: one of some values, within a range, certain bits set, or not a value."""

    one_of: tuple[float, ...] = ()
    lo: float | None = None
    hi: float | None = None
    bits_set: int = 0
    bits_clear: int = 0
    not_value: float | None = None

    def ok(self, value: float) -> bool:
        """Compared at float32's precision: PARAM_VALUE carries 0.2 as 0.20000000298."""
        if not math.isfinite(value):
            return False
        if self.one_of and not any(_same(value, v) for v in self.one_of):
            return False
        if self.lo is not None and value < self.lo and not _same(value, self.lo):
            return False
        if self.hi is not None and value > self.hi and not _same(value, self.hi):
            return False
        if self.bits_set and (int(value) & self.bits_set) != self.bits_set:
            return False
        if self.bits_clear and int(value) & self.bits_clear:
            return False
        if self.not_value is not None and _same(value, self.not_value):
            return False
        return True

    def text(self, meanings: Mapping[int, str] = {}, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        parts = []
        if self.one_of:
            parts.append(" or ".join(fmt_value(v, meanings) for v in self.one_of))
        if self.lo is not None and self.hi is not None:
            parts.append(f"{self.lo:g}..{self.hi:g}{u}")
        elif self.lo is not None:
            parts.append(f">= {self.lo:g}{u}")
        elif self.hi is not None:
            parts.append(f"<= {self.hi:g}{u}")
        if self.bits_set:
            bits = [str(i) for i in range(32) if self.bits_set >> i & 1]
            parts.append(f"bit {', '.join(bits)} set")
        if self.bits_clear:
            bits = [str(i) for i in range(32) if self.bits_clear >> i & 1]
            parts.append(f"bit {', '.join(bits)} clear")
        if self.not_value is not None:
            parts.append(f"not {fmt_value(self.not_value, meanings)}")
        return ", ".join(parts)


def fmt_value(value: float | None, meanings: Mapping[int, str] = {}) -> str:
    if value is None:
        return "-"
    if math.isfinite(value) and abs(value - round(value)) < 1e-6:
        v = int(round(value))
        return f"{v} ({meanings[v]})" if v in meanings else str(v)
    return f"{value:.4g}"


@dataclass(frozen=True)
class ParamRule:
    autopilot: Autopilot
    name: str
    need: Need | None
    """None: shown for information only."""
    set_to: float | None
    """The value ``tland onboard check`` suggests when the current one does not do."""
    profiles: frozenset[Profile]
    meanings: Mapping[int, str] = field(default_factory=dict)
    unit: str = ""
    radar_mavlink: bool = False
    required: bool = True
    group: str | None = None
    """Rules of one group are the same setting under the names of different firmware versions;
    one of them must exist, the others are N/A."""
    why: str = ""

    def __post_init__(self) -> None:
        if not self.why:
            raise ValueError(f"{self.name}: every rule says why")

    def needed_text(self) -> str:
        if self.need is None:
            return "-"
        return self.need.text(self.meanings, self.unit)


@dataclass(frozen=True)
class ParamResult:
    rule: ParamRule
    value: float | None
    status: Status

    def as_dict(self) -> dict:
        r = self.rule
        return {"name": r.name, "current": self.value, "current_text": fmt_value(self.value, r.meanings),
                "needed": r.needed_text(), "set_to": r.set_to, "status": self.status.value, "required": r.required,
                "why": r.why}


def evaluate(rule: ParamRule, value: float | None, *, group_present: bool = False) -> ParamResult:
    if value is None:
        if group_present or not rule.required or rule.need is None:
            return ParamResult(rule, None, Status.NA)
        return ParamResult(rule, None, Status.MISSING)
    if rule.need is None:
        return ParamResult(rule, value, Status.INFO)
    if rule.need.ok(value):
        return ParamResult(rule, value, Status.OK)
    return ParamResult(rule, value, Status.SET if rule.required else Status.ADVISE)


def evaluate_all(rules: Iterable[ParamRule], values: Mapping[str, float | None]) -> list[ParamResult]:
    rules = list(rules)
    present_groups = {r.group for r in rules if r.group and values.get(r.name) is not None}
    return [evaluate(r, values.get(r.name), group_present=r.group in present_groups) for r in rules]


ARMING_CHECK_VISION = 1 << 18  # ArduPilot AP_Arming::ArmingChecks
ARMING_CHECK_ALL_BUT_VISION = sum(1 << b for b in range(1, 21)) & ~ARMING_CHECK_VISION  # 1835006

OWN = frozenset({Profile.OWN})
AUTO = frozenset({Profile.AUTOPILOT})
BOTH = frozenset({Profile.OWN, Profile.AUTOPILOT})
GNSS_DENIED = frozenset({Profile.GNSS_DENIED})

_AP = Autopilot.ARDUPILOT
_PX4 = Autopilot.PX4

# ArduCopter 4.5 value names
_OFF_ON = {0: "disabled", 1: "enabled"}
_ROTATION = {0: "forward", 4: "back", 24: "up", 25: "down"}
_RNG_TYPE = {0: "none", 100: "SITL"}
_PLND_TYPE = {0: "none", 1: "MAVLink", 2: "IRLock", 3: "SITL_Gazebo", 4: "SITL"}
_PLND_EST = {0: "RawSensor", 1: "KalmanFilter"}
_VISO_TYPE = {0: "none", 1: "MAVLink", 2: "IntelT265", 3: "VOXL"}
_SRC_XY = {0: "none", 3: "GPS", 4: "Beacon", 5: "OpticalFlow", 6: "ExternalNav", 7: "WheelEncoder"}
_SRC_Z = {0: "none", 1: "Baro", 2: "RangeFinder", 3: "GPS", 4: "Beacon", 6: "ExternalNav"}
_SRC_YAW = {0: "none", 1: "Compass", 2: "GPS", 3: "GPS with compass fallback", 6: "ExternalNav", 8: "GSF"}
_FS_GCS = {0: "disabled", 1: "RTL", 3: "SmartRTL or RTL", 4: "SmartRTL or Land", 5: "Land",
           6: "DO_LAND_START or RTL", 7: "Brake or Land"}
_SERIAL_PROTOCOL = {-1: "none", 1: "MAVLink1", 2: "MAVLink2"}
# PX4 v1.15 value names
_OBL_ACT = {0: "Position", 1: "Altitude", 2: "Manual", 3: "Return", 4: "Land", 5: "Hold", 6: "Terminate", 7: "Disarm"}
_RC_IN = {0: "RC only", 1: "Joystick only", 2: "RC and Joystick with fallback", 3: "RC or Joystick keep first",
          4: "stick input disabled"}
_HGT_REF = {0: "Baro", 1: "GPS", 2: "Range sensor", 3: "Vision"}
_RNG_CTRL = {0: "disabled", 1: "conditional", 2: "enabled"}
_MAV_CONFIG = {0: "disabled", 101: "TELEM 1", 102: "TELEM 2", 103: "TELEM 3", 104: "TELEM/SERIAL 4"}
_MAV_MODE = {0: "Normal", 2: "Onboard"}

RULES: tuple[ParamRule, ...] = (
    # ---------------------------------------------------------------- ArduCopter
    ParamRule(_AP, "GUID_TIMEOUT", Need(lo=0.5, hi=3.0), 3.0, OWN, unit="s",
              why="GUIDED stops the vehicle when tland's velocity setpoints (20 Hz) stop for this long; "
                  "longer keeps flying the last one after tland is gone"),
    ParamRule(_AP, "FS_GCS_ENABLE", Need(one_of=(0, 5, 7)), 0, BOTH, _FS_GCS, required=False,
              why="ground-station loss (5 s) mid-landing: an RTL climbs away from the pad; Land or none lets "
                  "the landing finish (it acts only after a ground station was seen)"),
    ParamRule(_AP, "RNGFND1_TYPE", Need(not_value=0), None, BOTH, _RNG_TYPE, radar_mavlink=True,
              why="--radar mavlink takes the height from the autopilot's rangefinder (DISTANCE_SENSOR); "
                  "set the type of the one fitted (100 is SITL's)"),
    ParamRule(_AP, "RNGFND1_ORIENT", Need(one_of=(25,)), 25, BOTH, _ROTATION, radar_mavlink=True,
              why="the rangefinder must look down to measure the height over the pad"),
    ParamRule(_AP, "RNGFND1_MIN_CM", Need(hi=30), 20, BOTH, unit="cm", radar_mavlink=True, group="rng_min",
              why="tland lands on the ArUco plate below 1 m and needs the height down to touchdown (4.5 name)"),
    ParamRule(_AP, "RNGFND1_MIN", Need(hi=0.3), 0.2, BOTH, unit="m", radar_mavlink=True, group="rng_min",
              why="as RNGFND1_MIN_CM, in metres (ArduPilot 4.6 and later)"),
    ParamRule(_AP, "RNGFND1_MAX_CM", Need(lo=2000), 4000, BOTH, unit="cm", radar_mavlink=True, group="rng_max",
              why="the height must be measured up to tland's ceiling (--max-height, default --takeoff-height "
                  "15 m + 5 m = 20 m) (4.5 name)"),
    ParamRule(_AP, "RNGFND1_MAX", Need(lo=20), 40, BOTH, unit="m", radar_mavlink=True, group="rng_max",
              why="as RNGFND1_MAX_CM, in metres (ArduPilot 4.6 and later)"),
    ParamRule(_AP, "PLND_ENABLED", Need(one_of=(1,)), 1, AUTO, _OFF_ON,
              why="--mode autopilot lands with ArduCopter's precision landing (LAND mode) on tland's LANDING_TARGET"),
    ParamRule(_AP, "PLND_TYPE", Need(one_of=(1,)), 1, AUTO, _PLND_TYPE,
              why="the target comes from a companion computer as LANDING_TARGET (MAV_FRAME_BODY_FRD, "
                  "position_valid 1), sent for every perception fix"),
    ParamRule(_AP, "PLND_EST_TYPE", Need(one_of=(1, 0)), 1, AUTO, _PLND_EST,
              why="KalmanFilter (default) fuses tland's fixes with the IMU between camera frames; RawSensor "
                  "uses each fix as it comes"),
    ParamRule(_AP, "PLND_ORIENT", Need(one_of=(25,)), 25, AUTO, _ROTATION, required=False,
              why="tland's camera looks down (the default)"),
    ParamRule(_AP, "SERIAL2_PROTOCOL", None, None, BOTH, _SERIAL_PROTOCOL,
              why="a companion on a serial port needs MAVLink2 (2) on that SERIALn (TELEM2 is SERIAL2 on most "
                  "boards); tland asks for every message it needs (SET_MESSAGE_INTERVAL), so the SRn_* "
                  "stream rates of that port can stay 0"),
    ParamRule(_AP, "VISO_TYPE", Need(one_of=(1,)), 1, GNSS_DENIED, _VISO_TYPE,
              why="accept tland's VISION_POSITION_ESTIMATE (--vision-position) as external navigation, as sent: "
                  "the MAVLink type applies no yaw or position alignment, so tland sends north-east-down "
                  "around the pad (needs a reboot)"),
    ParamRule(_AP, "ARMING_CHECK", Need(bits_clear=ARMING_CHECK_VISION | 1), ARMING_CHECK_ALL_BUT_VISION,
              GNSS_DENIED,
              why="with VISO_TYPE set ArduCopter refuses to arm without visual odometry ('PreArm: VisOdom: not "
                  "healthy'); tland has a fix only once the camera sees the pad whole, after lift-off: all "
                  "checks (bits 1-20) but the vision check (bit 18); 1 (all) includes it"),
    ParamRule(_AP, "EK3_SRC1_POSXY", Need(one_of=(3,)), 3, GNSS_DENIED, _SRC_XY,
              why="source set 1 (active from boot) stays GNSS: the EKF origin, home and the arrival over the pad "
                  "come from it"),
    ParamRule(_AP, "EK3_SRC2_POSXY", Need(one_of=(6,)), 6, GNSS_DENIED, _SRC_XY,
              why="source set 2: horizontal position from external navigation (tland); tland selects this set "
                  "(MAV_CMD_SET_EKF_SOURCE_SET 2) after its first 10 vision positions, and the EKF resets its "
                  "position to tland's"),
    ParamRule(_AP, "EK3_SRC2_VELXY", Need(one_of=(0,)), 0, GNSS_DENIED, _SRC_XY,
              why="tland sends positions only: no horizontal velocity source (the EKF fuses GNSS velocity only "
                  "while GNSS is the position source)"),
    ParamRule(_AP, "EK3_SRC2_POSZ", Need(one_of=(1,)), 1, GNSS_DENIED, _SRC_Z,
              why="height from the barometer, as in set 1 (the same source: no height reset at the switch); "
                  "tland's guidance uses its own radar height"),
    ParamRule(_AP, "EK3_SRC2_VELZ", Need(one_of=(0,)), 0, GNSS_DENIED, _SRC_Z,
              why="no vertical velocity from GNSS"),
    ParamRule(_AP, "EK3_SRC2_YAW", Need(one_of=(1,)), 1, GNSS_DENIED, _SRC_YAW,
              why="yaw from the compass, as in set 1; tland rotates its pad frame into the compass's north"),
    # ---------------------------------------------------------------- PX4
    ParamRule(_PX4, "COM_OF_LOSS_T", Need(lo=0.5, hi=2.0), 1.0, OWN, unit="s",
              why="OFFBOARD ends this long after tland's setpoints (20 Hz) stop"),
    ParamRule(_PX4, "COM_OBL_RC_ACT", Need(one_of=(5, 4)), 5, OWN, _OBL_ACT,
              why="what PX4 does when tland's setpoints stop: Hold or Land over the pad; Position (0, the "
                  "default) needs a pilot on the sticks"),
    ParamRule(_PX4, "COM_RC_IN_MODE", None, None, OWN, _RC_IN,
              why="4 (stick input disabled) on a vehicle flown without RC; 0-3 with a safety pilot on RC (his "
                  "sticks override OFFBOARD only with bit 1 of COM_RC_OVERRIDE)"),
    ParamRule(_PX4, "MAV_1_CONFIG", None, None, BOTH, _MAV_CONFIG,
              why="the serial port of the companion link (TELEM 2 = 102) on hardware; SITL has none"),
    ParamRule(_PX4, "MAV_1_MODE", None, None, BOTH, _MAV_MODE,
              why="Onboard (2) on the companion link; tland asks for every message it needs anyway"),
    ParamRule(_PX4, "PLD_BTOUT", Need(lo=1.0, hi=10.0), 5.0, AUTO, unit="s",
              why="the target counts as lost this long after tland's last LANDING_TARGET (sent for every "
                  "fix, ~10 Hz)"),
    ParamRule(_PX4, "PLD_HACC_RAD", Need(lo=0.01, hi=0.2), 0.2, AUTO, unit="m",
              why="PX4 starts the final descent within this radius of the target"),
    ParamRule(_PX4, "PLD_SRCH_ALT", Need(lo=4.0, hi=20.0), 10.0, AUTO, unit="m",
              why="PX4 climbs to this height above home to search for a lost target: high enough for the "
                  "blobs (>= 4 m), not above tland's ceiling (default 20 m)"),
    ParamRule(_PX4, "PLD_SRCH_TOUT", None, None, AUTO, unit="s",
              why="after this long searching PX4 lands without the target"),
    ParamRule(_PX4, "PLD_MAX_SRCH", None, None, AUTO,
              why="how often PX4 searches again after losing the target"),
    ParamRule(_PX4, "EKF2_EV_CTRL", Need(bits_set=1), 1, GNSS_DENIED,
              why="fuse tland's VISION_POSITION_ESTIMATE (--vision-position, north-east-down around the pad) as "
                  "horizontal position (bit 0); yaw (bit 3) is not needed, the compass stays the heading reference"),
    ParamRule(_PX4, "EKF2_HGT_REF", Need(one_of=(2, 0)), 2, GNSS_DENIED, _HGT_REF,
              why="height reference from the range sensor (flat ground) or the barometer, not GPS"),
    ParamRule(_PX4, "EKF2_GPS_CTRL", Need(one_of=(7, 0)), 7, GNSS_DENIED,
              why="7: GNSS while it lasts (the origin, the arrival and AUTO.TAKEOFF need a position before tland "
                  "sees the pad), tland's vision carries the position once it is lost (PX4 v1.15.4 SIH: GNSS off "
                  "at 13 m, no failsafe); 0: never GNSS, for a receiver known to be spoofed, with a takeoff tland "
                  "or the pilot flies. EKF2 cannot be told to drop a GNSS that is present but wrong"),
    ParamRule(_PX4, "EKF2_RNG_CTRL", Need(one_of=(2, 1)), 2, GNSS_DENIED, _RNG_CTRL,
              why="use the range sensor for height (enabled; conditional uses it only low and slow)"),
    ParamRule(_PX4, "EKF2_NOAID_TOUT", Need(lo=8e6, hi=10e6), 10e6, GNSS_DENIED, unit="us",
              why="how long EKF2 dead-reckons on its IMU, no position fused, before it calls its horizontal "
                  "position and velocity invalid (PX4's maximum, 10 s; default 5 s). From 10-14 m the camera can "
                  "lose the 4 cm markers for seconds; with GNSS gone, PX4 SIH declared its position invalid 4 s "
                  "into such a gap and its position controller landed blind (\"Failsafe: blind land\")"),
)


def select(autopilot: Autopilot, profiles: Iterable[Profile], *, radar_mavlink: bool) -> list[ParamRule]:
    """The rules for one vehicle set-up, in table order."""
    ps = set(profiles)
    return [r for r in RULES if r.autopilot is autopilot and r.profiles & ps and (radar_mavlink or not r.radar_mavlink)]


def set_to_values(autopilot: Autopilot, profile: Profile) -> dict[str, float]:
    """The "set to" column of one table (a profile's parameters as the README sets them)."""
    return {r.name: r.set_to for r in select(autopilot, {profile}, radar_mavlink=False) if r.set_to is not None}


def markdown(autopilot: Autopilot, profile: Profile) -> str:
    """The README's table for one autopilot and one profile (generated, checked by a test)."""
    lines = ["| parameter | set to | needed | why |", "|---|---|---|---|"]
    for r in RULES:
        if r.autopilot is not autopilot or profile not in r.profiles:
            continue
        set_to = fmt_value(r.set_to, r.meanings) if r.set_to is not None else "-"
        needed = r.needed_text()
        notes = []
        if r.radar_mavlink:
            notes.append("with `--radar mavlink`")
        if not r.required and r.need is not None:
            notes.append("advisory")
        if r.need is None:
            notes.append("information")
        why = r.why + (f" ({'; '.join(notes)})" if notes else "")
        lines.append(f"| `{r.name}` | {set_to} | {needed} | {why} |")
    return "\n".join(lines)


_BLOCK = re.compile(r"(<!-- tland:params (px4|ardupilot) (own|autopilot|gnss-denied) -->\n)(.*?)(<!-- /tland:params -->)",
                    re.DOTALL)


def update_readme(text: str) -> str:
    """``text`` with every ``<!-- tland:params AUTOPILOT PROFILE -->`` block regenerated from :data:`RULES`."""
    return _BLOCK.sub(lambda m: m.group(1) + markdown(Autopilot(m.group(2)), Profile(m.group(3))) + "\n" + m.group(5),
                      text)


if __name__ == "__main__":  # python -m onboard.autopilot_setup onboard/README.md: regenerate its tables
    import sys
    from pathlib import Path

    for arg in sys.argv[1:]:
        path = Path(arg)
        path.write_text(update_readme(path.read_text()))
