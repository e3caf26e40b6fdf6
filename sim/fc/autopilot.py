"""The flight controller's behaviour, without any I/O: modes, arming, commands, setpoint streams,
land detection, precision landing.

``AutopilotLogic(flavour, config)`` decides, for every incoming message, what the vehicle is told
to do and what to answer; the server (``sim.fc.server``) feeds it messages and steps the vehicle,
and sends what it says (``take_texts``) as STATUSTEXT. Where the real autopilot does each thing
is named; "measured" means ArduCopter 4.5.7 SITL (``../shared/sitl/ardupilot``) or PX4 v1.15 SIH.

Both flavours:
    * Land detector: ``landed`` becomes true after the vehicle has been on the ground for
      ``land_detect_s`` (ArduCopter LAND_DETECTOR_TRIGGER_SEC 1 s, land_detector.cpp; measured
      1.6 s from touchdown to ON_GROUND) and false when it leaves the ground or a takeoff starts.
      EXTENDED_SYS_STATE's landed_state is ON_GROUND / TAKEOFF / LANDING / IN_AIR from it.
    * Pre-arm checks pass ``prearm_s`` after boot (the SYS_STATUS MAV_SYS_STATUS_PREARM_CHECK
      health bit, which ArduPilot also sets in present and PX4 does not, measured; about 22 s in
      ArduCopter SITL in STABILIZE, 40 s in GUIDED, 32 s in PX4 SIH; a few seconds here). The
      estimator is up 1 s before (``estimator_ready``): only then does PX4 send ATTITUDE and
      GLOBAL_POSITION_INT (measured: both from 31 s) and ArduPilot LOCAL_POSITION_NED and
      HOME_POSITION (at its EKF origin, 19 s; ``sim.fc.streams``). Before,
      arming is refused: ArduPilot MAV_RESULT_FAILED with "Arm: ..." (measured) and "PreArm: ..."
      every 30 s; PX4 MAV_RESULT_TEMPORARILY_REJECTED with "Arming denied: Resolve system health
      failures first". The force magic (21196) arms anyway, as on both.
    * Disarm is refused until the land detector says landed, unless forced: ArduPilot
      MAV_RESULT_FAILED (AP_Arming_Copter::disarm: no MAVLink disarm unless land_complete;
      measured: refused until 0.55 s after the EKF height reached the ground, 1.6 s after contact);
      PX4 MAV_RESULT_DENIED with "Disarming denied: not landed" (commander).
    * Unknown commands get MAV_RESULT_UNSUPPORTED; a command in a mode that cannot run it
      MAV_RESULT_DENIED. Every refusal is a COMMAND_ACK with that result, never silence.
      (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE and REQUEST_DATA_STREAM are the server's: ``sim.fc.streams``.)

PX4-like (flavour PX4):
    * OFFBOARD is refused (MAV_RESULT_TEMPORARILY_REJECTED) unless setpoints have been streaming at
      >= ``offboard_min_rate_hz`` for the last ``offboard_warmup_s`` (PX4 needs the stream before
      the switch); arming in OFFBOARD needs the stream as well.
    * SET_POSITION_TARGET_LOCAL_NED per axis (mavlink_receiver.cpp: NaN where a bit is set): an
      axis with an acceleration and no velocity is flown on the acceleration, with no velocity loop
      and so none of the velocity estimate's bias (PositionControl).
    * In OFFBOARD, a gap longer than ``offboard_loss_s`` (COM_OF_LOSS_T) is a failsafe: the
      vehicle switches to ``loss_action`` (AUTO.LOITER = hold, or AUTO.LAND; COM_OBL_RC_ACT) and says so
      in a STATUSTEXT. It does not go back to OFFBOARD on its own.
    * NAV_TAKEOFF switches to AUTO.TAKEOFF and climbs to param7, an altitude above mean sea
      level (``home_amsl_m`` is home's, reported in HOME_POSITION), then AUTO.LOITER; with param7 NaN,
      or at or below home + 0.5 m, it climbs to ``default_takeoff_alt_m`` (MIS_TAKEOFF_ALT) instead.
    * AUTO.LAND / AUTO.PRECLAND descend at ``land_speed_mps``; AUTO.PRECLAND steers to the
      LANDING_TARGET, which it takes only in MAV_FRAME_LOCAL_NED with position_valid = 1 (absolute
      position); another frame gets "landing target: coordinate frame N unsupported"
      (mavlink_receiver.cpp, mavlink_log_critical). The target is used for ``landing_target_timeout_s``
      after the last one (PLD_BTOUT, 5 s).
    * Auto-disarm: ``disarm_after_land_s`` after the land detector confirmed a landing
      (COM_DISARM_LAND, 2 s), ``preflight_disarm_s`` after arming when it never took off
      (COM_DISARM_PRFLT, 10 s). "Landing detected" / "Takeoff detected" as STATUSTEXT.

ArduPilot-like (flavour ARDUPILOT, ArduCopter with PLND_ENABLED 1, PLND_TYPE 1):
    * GUIDED takeoff: NAV_TAKEOFF (armed, in GUIDED, landed) climbs to param7 metres above home,
      starting ``takeoff_delay_s`` after arming (2 s arming delay and the motors' spool-up; measured
      3.1 s from arming to landed_state TAKEOFF, 4.0 s to 0.3 m).
      Any SET_POSITION_TARGET_* received during it ENDS it (the setpoint switches GUIDED to its
      sub-mode; measured: a zero-velocity setpoint at 1 m stopped the climb at 2.8 m, a takeoff 4 m;
      zero-velocity setpoints from before arming kept the vehicle on the ground, disarmed 10 s later).
      On the ground GUIDED follows only a climbing velocity setpoint and only after a takeoff
      command ("auto-armed"); anything else keeps it on the ground (ModeGuided velaccel_control_run).
    * A velocity setpoint older than ``guided_timeout_s`` (GUID_TIMEOUT, 3 s) makes the vehicle
      stop and hold (or land, if ``loss_action`` is LAND); a hover after the takeoff is no timeout.
    * Auto-disarm: armed and landed, not in LAND, for ``disarm_delay_s`` (DISARM_DELAY 10 s;
      measured 9.9 s, GUIDED, no takeoff) -> "Disarming motors"; LAND disarms by itself as soon
      as the land detector has confirmed the landing (measured 0.4 s after ON_GROUND).
    * Precision landing (AC_PrecLand, companion backend): LANDING_TARGET only in MAV_FRAME_BODY_FRD
      with position_valid = 1 ("Plnd: Frame not supported" for another frame, at most every 10 s;
      angle-only targets, position_valid = 0, are not modelled and ignored). The first target
      says "PrecLand: Target Found"; 2 s of targets with no gap over 0.5 s "PrecLand: Init
      Complete", a gap over 0.5 s before that "PrecLand: Init Failed" (EKF_INIT_TIME_MS 2000,
      EKF_INIT_SENSOR_MIN_UPDATE_MS 500); 2 s without one after "PrecLand: Target Lost"
      (LANDING_TARGET_TIMEOUT_MS 2000) - all measured with these texts and timings. LAND steers to
      the target only while it is acquired (after Init Complete, until Target Lost); entering LAND
      without an acquired target says "PrecLand: Failsafe Measures" (measured) and descends vertically.
    * "Arming motors" / "Disarming motors" as STATUSTEXT (ArduCopter SITL builds); DO_SET_MODE
      param2 = custom mode number.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from onboard.link._mav import mavlink
from onboard.link.modes import Autopilot, FlightMode, mode_from_set_mode

FORCE_MAGIC = 21196.0

_INFO, _WARNING, _CRITICAL = mavlink.MAV_SEVERITY_INFO, mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_CRITICAL

PRECLAND_INIT_S = 2.0  # AC_PrecLand EKF_INIT_TIME_MS
PRECLAND_INIT_GAP_S = 0.5  # AC_PrecLand EKF_INIT_SENSOR_MIN_UPDATE_MS
PRECLAND_TIMEOUT_S = 2.0  # AC_PrecLand LANDING_TARGET_TIMEOUT_MS
PREARM_TEXT_PERIOD_S = 30.0  # ArduPilot repeats its PreArm failures every 30 s


class LossAction(enum.Enum):
    HOLD = "hold"
    LAND = "land"


@dataclass(frozen=True, kw_only=True)
class FcConfig:
    offboard_loss_s: float = 1.0
    offboard_min_rate_hz: float = 2.0
    offboard_warmup_s: float = 0.5
    guided_timeout_s: float = 3.0
    loss_action: LossAction = LossAction.HOLD
    land_speed_mps: float = 0.5
    land_speed_high_mps: float = 1.0
    land_slow_below_m: float = 4.0
    takeoff_speed_mps: float = 1.0
    default_takeoff_alt_m: float = 2.5
    home_amsl_m: float = 488.0
    """Home's altitude above mean sea level (PX4 SITL's default home), sent in HOME_POSITION."""
    prearm_s: float = 3.0
    """Pre-arm checks pass this long after boot (0: at once)."""
    land_detect_s: float = 1.0
    """On the ground this long before the land detector says landed (LAND_DETECTOR_TRIGGER_SEC)."""
    disarm_after_land_s: float = 2.0
    """PX4 COM_DISARM_LAND: auto-disarm this long after a landing was detected."""
    preflight_disarm_s: float = 10.0
    """PX4 COM_DISARM_PRFLT: auto-disarm when armed this long without taking off."""
    disarm_delay_s: float = 10.0
    """ArduPilot DISARM_DELAY: auto-disarm when armed and landed this long (not in LAND)."""
    takeoff_delay_s: float = 3.0
    """ArduPilot: a GUIDED takeoff starts climbing this long after arming (arming delay + spool-up)."""
    precland_gain_per_s: float = 0.95
    """Horizontal speed per metre of offset from the landing target: PX4's MPC_XY_P default (v1.15),
    ArduPilot's PSC_POSXY_P is 1.0. tland's PX4 target lead divides the measured velocity error by
    PX4's 0.95 (onboard.mission.loops.PX4_MPC_XY_P)."""
    precland_max_speed_mps: float = 1.0
    landing_target_timeout_s: float = 5.0
    """PX4 PLD_BTOUT: steer on to the last target position this long after the last LANDING_TARGET
    (ArduPilot: until PrecLand reports the target lost, 2 s)."""
    max_speed_xy_mps: float = 3.0
    max_speed_z_mps: float = 2.0
    estimate_settle_s: float = 0.0
    """For this long after boot the velocity estimate (LOCAL_POSITION_NED) is still settling: it says a
    standing vehicle moves (sim.fc.server.SETTLE_ERROR_MPS, fading out)."""
    velocity_estimate_bias_mps: tuple[float, float] = (0.0, 0.0)
    """North, east error of the autopilot's own velocity estimate: a velocity setpoint (OFFBOARD,
    GUIDED) and its own precision landing are flown this much off in the truth (so a precision landing
    settles bias / precland_gain_per_s off its target, as PX4's did: ~0.3-0.4 m). PX4 v1.15 SIH flew 0.2-0.3 m/s off (LOCAL_POSITION_NED
    against its ground truth); its position holds stay anchored to GNSS, so they are not biased."""

    def __post_init__(self) -> None:
        for name in ("offboard_loss_s", "offboard_min_rate_hz", "guided_timeout_s", "land_speed_mps",
                     "takeoff_speed_mps", "disarm_after_land_s", "land_detect_s", "disarm_delay_s",
                     "preflight_disarm_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FcConfig.{name} must be > 0, got {getattr(self, name)}")
        if not self.estimate_settle_s >= 0:
            raise ValueError(f"FcConfig.estimate_settle_s must be >= 0, got {self.estimate_settle_s}")
        if not self.prearm_s >= 0:
            raise ValueError(f"FcConfig.prearm_s must be >= 0, got {self.prearm_s}")


@dataclass(frozen=True)
class Ack:
    command: int
    result: int
    reason: str = ""


@dataclass
class VehicleCommand:
    """What the vehicle model is told for the next step (local NED of the autopilot)."""

    velocity_ned_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    position_ned_m: np.ndarray | None = None
    acceleration_ned_mps2: np.ndarray | None = None
    """Per axis, NaN where not set: an axis with a number is flown on it, not on its velocity (PX4)."""
    yaw_rad: float | None = None
    yaw_rate_rps: float | None = None
    motors_off: bool = True


@dataclass(frozen=True)
class VehicleView:
    """What the logic knows of the vehicle (its own estimate, local NED)."""

    t_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    yaw_rad: float
    roll_rad: float
    pitch_rad: float
    on_ground: bool


def _rot_body_to_ned(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ])


_GROUND_PUSH = np.array([0.0, 0.0, 0.5])  # on the ground with the motors at idle: pressed down, not moving


class AutopilotLogic:
    def __init__(self, flavour: Autopilot, config: FcConfig | None = None) -> None:
        self.flavour = flavour
        self.cfg = config or FcConfig()
        self.armed = False
        self.mode = FlightMode.POSITION  # PX4 POSCTL / ArduPilot LOITER at boot; the companion switches
        self._sp_times: deque[float] = deque(maxlen=200)
        self._sp: tuple[np.ndarray, float | None, float | None] | None = None
        self._sp_accel: np.ndarray | None = None
        """PX4: the setpoint's acceleration per axis (NaN where not set), None with none."""
        self._accel_noted = False
        self._sp_t: float | None = None
        self._hold_pos: np.ndarray | None = None
        self._takeoff_alt_m: float | None = None
        self._guided_airborne = False
        self._auto_armed = False
        self._landed = True
        self._ground_since: float | None = 0.0
        self._landed_t: float = 0.0
        self._arm_t: float = 0.0
        self._flew = False
        self._pl_initialised = False
        self._pl_acquired = False
        self._pl_init_t = 0.0
        self._pl_last_t: float | None = None
        self._frame_text_t = -math.inf
        self._prearm_text_t = -math.inf
        self._lt_local: np.ndarray | None = None
        self._lt_t: float | None = None
        self.texts: deque[tuple[int, str]] = deque(maxlen=50)
        self.events: deque[tuple[float, str]] = deque(maxlen=200)
        self._view: VehicleView | None = None
        self.landing_targets = 0

    # ------------------------------------------------------------------ helpers
    def _say(self, t_s: float, severity: int, text: str) -> None:
        self.texts.append((severity, text))
        self.events.append((t_s, text))

    def _note(self, t_s: float, text: str) -> None:
        """Something the real autopilot does silently: an event for the simulator's log only."""
        self.events.append((t_s, text))

    def _set_mode(self, t_s: float, mode: FlightMode, why: str = "") -> None:
        if mode is not self.mode:
            self.events.append((t_s, f"mode {self.mode.value} -> {mode.value}" + (f" ({why})" if why else "")))
            if (mode is FlightMode.LAND and self.flavour is Autopilot.ARDUPILOT and self.armed
                    and not self._pl_acquired):
                self._say(t_s, _INFO, "PrecLand: Failsafe Measures")
        self.mode = mode
        if mode is FlightMode.HOLD and self._view is not None:
            self._hold_pos = self._view.position_ned_m.copy()

    def _stream_ok(self, t_s: float) -> bool:
        if self._sp_t is None or t_s - self._sp_t > self.cfg.offboard_loss_s:
            return False
        w = self.cfg.offboard_warmup_s
        recent = [t for t in self._sp_times if t_s - t <= w]
        return len(recent) >= max(2, int(self.cfg.offboard_min_rate_hz * w))

    def prearm_ok(self, t_s: float) -> bool:
        """The pre-arm checks pass (SYS_STATUS MAV_SYS_STATUS_PREARM_CHECK)."""
        return t_s >= self.cfg.prearm_s

    def estimator_ready(self, t_s: float) -> bool:
        """The estimator has an attitude and a position (1 s before the pre-arm checks pass)."""
        return t_s >= self.cfg.prearm_s - 1.0

    @property
    def landed(self) -> bool:
        """What the land detector says (ArduPilot ap.land_complete, PX4 vehicle_land_detected.landed)."""
        return self._landed

    def taking_off(self) -> bool:
        if self.flavour is Autopilot.ARDUPILOT:
            t = self._view.t_s if self._view is not None else 0.0
            return self._takeoff_alt_m is not None and t >= self._arm_t + self.cfg.takeoff_delay_s
        return self.armed and self.mode is FlightMode.TAKEOFF

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE)."""
        if self._landed and not self.taking_off():
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.taking_off():
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.mode in (FlightMode.LAND, FlightMode.PRECLAND):
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    # ------------------------------------------------------------------ messages
    def on_setpoint(self, t_s: float, msg: object) -> None:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            self._say(t_s, _WARNING, f"setpoint frame {msg.coordinate_frame} unsupported")
            return
        m = msg.type_mask
        vel_bits = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE,
                    mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
        acc_bits = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE,
                    mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
        accel = None
        if self.flavour is Autopilot.PX4:
            # mavlink_receiver.cpp: each axis on its own, NaN where its bit is set; PositionControl
            # flies an axis with an acceleration and no velocity on the acceleration alone
            vel = np.array([0.0 if m & b else v for b, v in zip(vel_bits, (msg.vx, msg.vy, msg.vz))], dtype=float)
            acc = np.array([math.nan if m & b else a for b, a in zip(acc_bits, (msg.afx, msg.afy, msg.afz))], dtype=float)
            flown_on_accel = np.array([bool(m & vb) and math.isfinite(a) for vb, a in zip(vel_bits, acc)])
            if flown_on_accel.any():
                accel = np.where(flown_on_accel, acc, math.nan)
        else:
            # ArduCopter GUIDED: the velocity group is ignored only when all three bits are set
            vel_ignored = all(m & b for b in vel_bits)
            vel = np.zeros(3) if vel_ignored else np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if not all(m & b for b in acc_bits) and not self._accel_noted:
                self._accel_noted = True
                self._note(t_s, "GUIDED: acceleration in SET_POSITION_TARGET_LOCAL_NED not modelled "
                                "(ArduCopter flies it as a feed-forward on the velocity group)")
        if not np.all(np.isfinite(vel)):
            return
        self._sp_accel = accel
        yaw = None if m & mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        yaw_rate = None if m & mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else float(msg.yaw_rate)
        self._sp = (vel, yaw, yaw_rate)
        self._sp_t = t_s
        self._sp_times.append(t_s)
        if (self.flavour is Autopilot.ARDUPILOT and self.mode is FlightMode.OFFBOARD
                and self._takeoff_alt_m is not None):
            # ModeGuided: a position/velocity target switches the sub-mode; the takeoff is over
            self._takeoff_alt_m = None
            self._hold_pos = None
            self._note(t_s, "GUIDED takeoff ended by SET_POSITION_TARGET_LOCAL_NED "
                            f"(v = {vel[0]:.2f}, {vel[1]:.2f}, {vel[2]:.2f} m/s)")

    def on_landing_target(self, t_s: float, msg: object) -> None:
        if self._view is None:
            return
        v = self._view
        if not getattr(msg, "position_valid", 0):
            self._note(t_s, "LANDING_TARGET without position_valid ignored (angle-only targets not modelled)")
            return
        if self.flavour is Autopilot.ARDUPILOT:
            if msg.frame != mavlink.MAV_FRAME_BODY_FRD:
                if t_s - self._frame_text_t >= 10.0:
                    self._frame_text_t = t_s
                    self._say(t_s, _INFO, "Plnd: Frame not supported")
                return
            rel_b = np.array([msg.x, msg.y, msg.z], dtype=float)
            if not np.all(np.isfinite(rel_b)):
                return
            self._lt_local = v.position_ned_m + _rot_body_to_ned(v.roll_rad, v.pitch_rad, v.yaw_rad) @ rel_b
            if not self._pl_initialised:
                self._pl_initialised = True
                self._pl_init_t = t_s
                self._say(t_s, _INFO, "PrecLand: Target Found")
            self._pl_last_t = t_s
        else:
            if msg.frame != mavlink.MAV_FRAME_LOCAL_NED:
                self._say(t_s, _CRITICAL, f"landing target: coordinate frame {msg.frame} unsupported")
                return
            self._lt_local = np.array([msg.x, msg.y, msg.z], dtype=float)
        self._lt_t = t_s
        self.landing_targets += 1

    def on_command(self, t_s: float, msg: object) -> Ack:
        cmd = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        A, D, T, U = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED,
                      mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_UNSUPPORTED)
        on_ground = self._view is None or self._view.on_ground
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            forced = p[1] == FORCE_MAGIC
            if p[0] >= 0.5:
                return self._arm(t_s, cmd, forced)
            if not self.armed:
                return Ack(cmd, A)
            if not self._landed and not forced:
                if self.flavour is Autopilot.ARDUPILOT:
                    return Ack(cmd, mavlink.MAV_RESULT_FAILED, "not landed (land detector)")
                self._say(t_s, _CRITICAL, "Disarming denied: not landed")
                return Ack(cmd, D, "not landed (land detector)")
            self._disarm(t_s, "external command" if not forced else "external command (forced)")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode = mode_from_set_mode(self.flavour, int(p[1]), int(p[2]))
            if mode is FlightMode.OTHER:
                return Ack(cmd, U, "unknown mode")
            if mode is FlightMode.OFFBOARD and self.flavour is Autopilot.PX4 and not self._stream_ok(t_s):
                self._say(t_s, _WARNING, "Offboard rejected: no setpoint stream")
                return Ack(cmd, T, "no offboard setpoint stream")
            if mode is FlightMode.TAKEOFF and self.flavour is Autopilot.PX4:
                return self._px4_takeoff(t_s, cmd, math.nan)
            if self.flavour is Autopilot.ARDUPILOT and mode is not self.mode:  # the same mode again changes nothing
                if mode is FlightMode.OFFBOARD:
                    self._guided_airborne = not on_ground
                self._takeoff_alt_m = None  # leaving GUIDED ends its takeoff
            self._set_mode(t_s, mode, "commanded")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return Ack(cmd, D, "not armed")
            if self.flavour is Autopilot.PX4:
                return self._px4_takeoff(t_s, cmd, p[6])
            if self.mode is not FlightMode.OFFBOARD:
                return Ack(cmd, D, "takeoff needs GUIDED")
            if not self._landed and not on_ground:
                return Ack(cmd, D, "already flying")
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else self.cfg.default_takeoff_alt_m
            self._takeoff_alt_m = alt
            self._guided_airborne = True
            self._auto_armed = True
            self._note(t_s, f"GUIDED takeoff to {alt:.1f} m")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            self._set_mode(t_s, FlightMode.LAND, "NAV_LAND")
            return Ack(cmd, A)
        return Ack(cmd, U, "unsupported command")

    def _arm(self, t_s: float, cmd: int, forced: bool) -> Ack:
        if self.armed:
            return Ack(cmd, mavlink.MAV_RESULT_ACCEPTED)
        if self.mode is FlightMode.OFFBOARD and self.flavour is Autopilot.PX4 and not self._stream_ok(t_s):
            return Ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "arming in OFFBOARD needs a setpoint stream")
        if self.mode in (FlightMode.LAND, FlightMode.PRECLAND, FlightMode.RTL):
            return Ack(cmd, mavlink.MAV_RESULT_DENIED, f"cannot arm in {self.mode.value}")
        if not self.prearm_ok(t_s) and not forced:
            if self.flavour is Autopilot.ARDUPILOT:
                self._say(t_s, _CRITICAL, "Arm: Need Position Estimate")
                return Ack(cmd, mavlink.MAV_RESULT_FAILED, "pre-arm checks not passed")
            self._say(t_s, _CRITICAL, "Arming denied: Resolve system health failures first")
            return Ack(cmd, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "pre-arm checks not passed")
        self.armed = True
        self._arm_t = t_s
        self._flew = False
        self._guided_airborne = False
        self._auto_armed = False
        self._say(t_s, _INFO, "Arming motors" if self.flavour is Autopilot.ARDUPILOT else "Armed by external command")
        return Ack(cmd, mavlink.MAV_RESULT_ACCEPTED)

    def _px4_takeoff(self, t_s: float, cmd: int, alt_param: float) -> Ack:
        if not self.armed:
            return Ack(cmd, mavlink.MAV_RESULT_DENIED, "not armed")
        rel = alt_param - self.cfg.home_amsl_m if math.isfinite(alt_param) else math.nan
        alt = rel if math.isfinite(rel) and rel > 0.5 else self.cfg.default_takeoff_alt_m
        if math.isfinite(alt_param) and not rel > 0.5:
            self._say(t_s, _WARNING, f"Takeoff alt {alt_param:.0f} m AMSL below home")
        self._takeoff_alt_m = alt
        self._set_mode(t_s, FlightMode.TAKEOFF, f"to {alt:.1f} m")
        return Ack(cmd, mavlink.MAV_RESULT_ACCEPTED)

    def _disarm(self, t_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self._say(t_s, _INFO, "Disarming motors" if self.flavour is Autopilot.ARDUPILOT else f"Disarmed by {why}")
            self._note(t_s, f"disarmed ({why})")
        self._takeoff_alt_m = None
        self._guided_airborne = False
        self._auto_armed = False

    # ------------------------------------------------------------------ detectors
    def _land_detector(self, view: VehicleView) -> None:
        t = view.t_s
        if view.on_ground and not self.taking_off():
            if self._ground_since is None:
                self._ground_since = t
            if not self._landed and t - self._ground_since >= self.cfg.land_detect_s:
                self._landed = True
                self._landed_t = t
                if self.flavour is Autopilot.PX4 and self.armed:
                    self._say(t, _INFO, "Landing detected")
        else:
            self._ground_since = None
            if self._landed and not view.on_ground:
                self._landed = False
                if self.flavour is Autopilot.PX4 and self.armed:
                    self._say(t, _INFO, "Takeoff detected")
            elif self.taking_off():
                self._landed = False
        if self.armed and not view.on_ground:
            self._flew = True

    def _auto_disarm(self, t: float) -> bool:
        if not (self.armed and self._landed):
            return False
        since = max(self._landed_t, self._arm_t)
        if self.flavour is Autopilot.ARDUPILOT:
            if self.mode is FlightMode.LAND:
                self._disarm(t, "LAND: landed")
                return True
            if self.taking_off() or t - since < self.cfg.disarm_delay_s:
                return False
            self._disarm(t, f"landed and armed for DISARM_DELAY {self.cfg.disarm_delay_s:g} s")
            return True
        if self._flew:
            if t - since >= self.cfg.disarm_after_land_s:
                self._disarm(t, "auto disarm on land")
                return True
        elif t - self._arm_t >= self.cfg.preflight_disarm_s:
            self._disarm(t, "auto preflight disarming")
            return True
        return False

    def _precland(self, t: float) -> None:
        """AC_PrecLand: check_ekf_init_timeout and target_acquired, in that order of effect."""
        if self.flavour is not Autopilot.ARDUPILOT or self._pl_last_t is None:
            return
        age = t - self._pl_last_t
        if self._pl_acquired and age > PRECLAND_TIMEOUT_S:
            self._pl_acquired = False
            self._pl_initialised = False
            self._say(t, _CRITICAL, "PrecLand: Target Lost")
        elif self._pl_initialised and not self._pl_acquired:
            if age > PRECLAND_INIT_GAP_S:
                self._pl_initialised = False
                self._say(t, _CRITICAL, "PrecLand: Init Failed")
            elif t - self._pl_init_t > PRECLAND_INIT_S:
                self._pl_acquired = True
                self._say(t, _INFO, "PrecLand: Init Complete")

    # ------------------------------------------------------------------ control
    def step(self, view: VehicleView) -> VehicleCommand:
        """Decide the vehicle command for the next physics step."""
        self._view = view
        t = view.t_s
        cfg = self.cfg
        self._land_detector(view)
        self._precland(t)
        if (self.flavour is Autopilot.ARDUPILOT and not self.armed and not self.prearm_ok(t)
                and t - self._prearm_text_t >= PREARM_TEXT_PERIOD_S):
            self._prearm_text_t = t
            self._say(t, _CRITICAL, "PreArm: Need Position Estimate")
        if not self.armed or self._auto_disarm(t):
            return VehicleCommand(motors_off=True)
        # failsafes on the companion's stream
        if self.mode is FlightMode.OFFBOARD:
            age = math.inf if self._sp_t is None else t - self._sp_t
            if self.flavour is Autopilot.PX4 and age > cfg.offboard_loss_s:
                target = FlightMode.HOLD if cfg.loss_action is LossAction.HOLD else FlightMode.LAND
                self._say(t, _CRITICAL, f"Failsafe: offboard lost, {target.value}")
                self._set_mode(t, target, "offboard setpoints lost")
            elif (self.flavour is Autopilot.ARDUPILOT and self._guided_airborne and self._takeoff_alt_m is None
                  and self._sp_t is not None and age > cfg.guided_timeout_s):
                # only a velocity command that stopped coming times out (hovering after takeoff does not)
                if cfg.loss_action is LossAction.LAND:
                    self._say(t, _CRITICAL, "Guided timeout: LAND")
                    self._set_mode(t, FlightMode.LAND, "guided setpoints timed out")
                elif self._hold_pos is None:
                    self._note(t, "GUID_TIMEOUT: stopping")
                    self._hold_pos = view.position_ned_m.copy()
        mode = self.mode
        if mode is FlightMode.OFFBOARD:
            if self.flavour is Autopilot.ARDUPILOT:
                return self._guided(view)
            if self._sp is None:
                return VehicleCommand(velocity_ned_mps=np.zeros(3), motors_off=False)
            vel, yaw, yaw_rate = self._sp
            accel = None if view.on_ground else self._sp_accel
            return VehicleCommand(velocity_ned_mps=self._flown(vel, view, accel), yaw_rad=yaw, yaw_rate_rps=yaw_rate,
                                  acceleration_ned_mps2=accel, motors_off=False)
        if mode is FlightMode.TAKEOFF:
            alt = self._takeoff_alt_m or cfg.default_takeoff_alt_m
            if -view.position_ned_m[2] >= alt - 0.05:
                self._set_mode(t, FlightMode.HOLD, "takeoff done")
                return VehicleCommand(position_ned_m=self._hold_pos, motors_off=False)
            return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, -cfg.takeoff_speed_mps]), motors_off=False)
        if mode in (FlightMode.LAND, FlightMode.PRECLAND):
            return self._land(view, mode)
        if mode is FlightMode.HOLD or mode is FlightMode.POSITION:
            if self._hold_pos is None:
                self._hold_pos = view.position_ned_m.copy()
            if view.on_ground and mode is FlightMode.POSITION:
                return VehicleCommand(velocity_ned_mps=_GROUND_PUSH.copy(), motors_off=False)
            return VehicleCommand(position_ned_m=self._hold_pos, motors_off=False)
        return VehicleCommand(velocity_ned_mps=np.zeros(3), motors_off=False)

    def _guided(self, view: VehicleView) -> VehicleCommand:
        """ArduCopter GUIDED: takeoff, then velocity setpoints; stop and hold after GUID_TIMEOUT."""
        cfg = self.cfg
        if self._takeoff_alt_m is not None and not self.taking_off():
            return VehicleCommand(velocity_ned_mps=_GROUND_PUSH.copy(), motors_off=False)  # arming delay, spool-up
        if self._takeoff_alt_m is not None:
            if -view.position_ned_m[2] >= self._takeoff_alt_m - 0.05:
                self._takeoff_alt_m = None
                self._hold_pos = view.position_ned_m.copy()
                self._sp, self._sp_t = None, None
                self._note(view.t_s, "GUIDED takeoff complete")
            else:
                return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, -cfg.takeoff_speed_mps]), motors_off=False)
        age = math.inf if self._sp_t is None else view.t_s - self._sp_t
        fresh = self._sp is not None and age <= cfg.guided_timeout_s
        if view.on_ground:
            # on the ground only a climb command after a takeoff lifts it (auto-armed); else it stays down
            if not (fresh and self._auto_armed and self._sp[0][2] < -0.05):
                return VehicleCommand(velocity_ned_mps=_GROUND_PUSH.copy(), motors_off=False)
        if not fresh:
            hold = self._hold_pos if self._hold_pos is not None else view.position_ned_m.copy()
            self._hold_pos = hold
            return VehicleCommand(position_ned_m=hold, motors_off=False)
        self._hold_pos = None
        vel, yaw, yaw_rate = self._sp
        return VehicleCommand(velocity_ned_mps=self._flown(vel, view), yaw_rad=yaw, yaw_rate_rps=yaw_rate, motors_off=False)

    def _flown(self, vel: np.ndarray, view: VehicleView, accel: np.ndarray | None = None) -> np.ndarray:
        """The velocity a setpoint becomes in the truth: clipped, and in the air off by the estimate's
        bias, on the axes its velocity loop flies (not those flown on an acceleration)."""
        if view.on_ground:
            return self._clip(vel)
        b = self.cfg.velocity_estimate_bias_mps
        bias = np.array([b[0], b[1], 0.0])
        if accel is not None:
            bias[np.isfinite(accel)] = 0.0
        return self._clip(vel) + bias

    def _land(self, view: VehicleView, mode: FlightMode) -> VehicleCommand:
        cfg = self.cfg
        t = view.t_s
        h = -view.position_ned_m[2]
        vz = cfg.land_speed_mps if h < cfg.land_slow_below_m else cfg.land_speed_high_mps
        v_xy = np.zeros(2)
        if self.flavour is Autopilot.ARDUPILOT:
            use = self._pl_acquired  # AC_PrecLand: only an acquired target steers
        else:
            use = mode is FlightMode.PRECLAND and self._lt_t is not None and t - self._lt_t <= cfg.landing_target_timeout_s
        if use and self._lt_local is not None and not view.on_ground:
            err = self._lt_local[:2] - view.position_ned_m[:2]
            v_xy = cfg.precland_gain_per_s * err
            n = float(np.linalg.norm(v_xy))
            if n > cfg.precland_max_speed_mps:
                v_xy *= cfg.precland_max_speed_mps / n
        if not view.on_ground:  # its velocity loop flies on its own estimate
            v_xy = v_xy + np.asarray(cfg.velocity_estimate_bias_mps, dtype=float)
        return VehicleCommand(velocity_ned_mps=np.array([v_xy[0], v_xy[1], vz]), motors_off=False)

    def _clip(self, v: np.ndarray) -> np.ndarray:
        out = v.copy()
        n = float(np.linalg.norm(out[:2]))
        if n > self.cfg.max_speed_xy_mps:
            out[:2] *= self.cfg.max_speed_xy_mps / n
        out[2] = min(max(out[2], -self.cfg.max_speed_z_mps), self.cfg.max_speed_z_mps)
        return out

    def take_texts(self) -> list[tuple[int, str]]:
        out = list(self.texts)
        self.texts.clear()
        return out

    @property
    def precland_acquired(self) -> bool:
        return self._pl_acquired

    @property
    def landing_target_local(self) -> np.ndarray | None:
        return None if self._lt_local is None else self._lt_local.copy()
