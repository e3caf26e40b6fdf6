"""The flight controller's behaviour, without any I/O: modes, arming, commands, setpoint streams.

``AutopilotLogic(flavour, config)`` decides, for every incoming message, what the vehicle is told
to do and what to answer; the server (``sim.fc.server``) feeds it messages and steps the vehicle.

PX4-like (flavour PX4):
    * OFFBOARD is refused (MAV_RESULT_TEMPORARILY_REJECTED) unless setpoints have been streaming at
      >= ``offboard_min_rate_hz`` for the last ``offboard_warmup_s`` (PX4 needs the stream before
      the switch).
    * In OFFBOARD, a gap longer than ``offboard_loss_s`` (COM_OF_LOSS_T) is a failsafe: the
      vehicle switches to ``loss_action`` (AUTO.LOITER = hold, or AUTO.LAND; COM_OBL_RC_ACT) and says so
      in a STATUSTEXT. It does not go back to OFFBOARD on its own.
    * Arming in OFFBOARD needs the stream as well; AUTO.LAND / AUTO.PRECLAND descend at
      ``land_speed_mps`` and disarm ``disarm_after_land_s`` after touchdown. AUTO.PRECLAND steers to
      the LANDING_TARGET (MAV_FRAME_LOCAL_NED absolute position).
PX4's NAV_TAKEOFF switches to AUTO.TAKEOFF and climbs to param7, an altitude above mean sea
    level (``home_amsl_m`` is home's, reported in HOME_POSITION), then AUTO.LOITER; with param7 NaN,
    or at or below home + 0.5 m, it climbs to ``default_takeoff_alt_m`` (MIS_TAKEOFF_ALT) instead.

ArduPilot-like (flavour ARDUPILOT):
    * GUIDED accepts SET_POSITION_TARGET_LOCAL_NED at any time; while landed it ignores them until
      NAV_TAKEOFF (armed, in GUIDED) lifts it to param7 metres. A velocity setpoint older than
      ``guided_timeout_s`` (3 s in ArduCopter) makes the vehicle stop and hold (or land, if
      ``loss_action`` is LAND).
    * LAND descends and uses LANDING_TARGET in MAV_FRAME_BODY_FRD with position_valid = 1
      (precision landing, PLND_TYPE = companion); it disarms after touchdown.
    * Mode changes: DO_SET_MODE param2 = custom mode number.

Both: arming is refused in the air-only modes and disarming in flight is refused without the
force magic (21196); unknown commands get MAV_RESULT_UNSUPPORTED; a command in a mode that cannot
run it gets MAV_RESULT_DENIED. Every refusal is a COMMAND_ACK with that result, never silence.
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
    disarm_after_land_s: float = 1.0
    precland_gain_per_s: float = 0.8
    precland_max_speed_mps: float = 1.0
    landing_target_timeout_s: float = 3.0
    """Steer on to the last target position (a fixed point in the local frame) this long after the last
    LANDING_TARGET: the camera loses the plate in the last half metre (a simulator choice, not a PX4/ArduPilot parameter)."""
    max_speed_xy_mps: float = 3.0
    max_speed_z_mps: float = 2.0

    def __post_init__(self) -> None:
        for name in ("offboard_loss_s", "offboard_min_rate_hz", "guided_timeout_s", "land_speed_mps",
                     "takeoff_speed_mps", "disarm_after_land_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FcConfig.{name} must be > 0, got {getattr(self, name)}")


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


class AutopilotLogic:
    def __init__(self, flavour: Autopilot, config: FcConfig | None = None) -> None:
        self.flavour = flavour
        self.cfg = config or FcConfig()
        self.armed = False
        self.mode = FlightMode.POSITION if flavour is Autopilot.PX4 else FlightMode.OFFBOARD
        if flavour is Autopilot.ARDUPILOT:
            self.mode = FlightMode.POSITION  # LOITER at boot; the companion switches to GUIDED
        self._sp_times: deque[float] = deque(maxlen=200)
        self._sp: tuple[np.ndarray, float | None, float | None] | None = None
        self._sp_t: float | None = None
        self._hold_pos: np.ndarray | None = None
        self._takeoff_alt_m: float | None = None
        self._guided_airborne = False
        self._landed_since: float | None = None
        self._lt_local: np.ndarray | None = None
        self._lt_t: float | None = None
        self.texts: deque[tuple[int, str]] = deque(maxlen=50)
        self.events: deque[tuple[float, str]] = deque(maxlen=200)
        self._view: VehicleView | None = None
        self.landing_targets = 0

    # ------------------------------------------------------------------ helpers
    def _say(self, t_s: float, severity: int, text: str) -> None:
        self.texts.append((severity, text[:50]))
        self.events.append((t_s, text))

    def _set_mode(self, t_s: float, mode: FlightMode, why: str = "") -> None:
        if mode is not self.mode:
            self.events.append((t_s, f"mode {self.mode.value} -> {mode.value}" + (f" ({why})" if why else "")))
        self.mode = mode
        if mode is FlightMode.HOLD and self._view is not None:
            self._hold_pos = self._view.position_ned_m.copy()

    def _stream_ok(self, t_s: float) -> bool:
        if self._sp_t is None or t_s - self._sp_t > self.cfg.offboard_loss_s:
            return False
        w = self.cfg.offboard_warmup_s
        recent = [t for t in self._sp_times if t_s - t <= w]
        return len(recent) >= max(2, int(self.cfg.offboard_min_rate_hz * w))

    # ------------------------------------------------------------------ messages
    def on_setpoint(self, t_s: float, msg: object) -> None:
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            self._say(t_s, mavlink.MAV_SEVERITY_WARNING, f"setpoint frame {msg.coordinate_frame} unsupported")
            return
        m = msg.type_mask
        vel_ignored = m & (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
                           | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
        vel = np.zeros(3) if vel_ignored else np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        if not np.all(np.isfinite(vel)):
            return
        yaw = None if m & mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        yaw_rate = None if m & mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else float(msg.yaw_rate)
        self._sp = (vel, yaw, yaw_rate)
        self._sp_t = t_s
        self._sp_times.append(t_s)

    def on_landing_target(self, t_s: float, msg: object) -> None:
        if not getattr(msg, "position_valid", 0) or self._view is None:
            return
        v = self._view
        if self.flavour is Autopilot.ARDUPILOT:
            if msg.frame != mavlink.MAV_FRAME_BODY_FRD or not msg.distance > 0:
                self._say(t_s, mavlink.MAV_SEVERITY_WARNING, "PrecLand: need BODY_FRD, distance>0")
                return
            rel_b = np.array([msg.x, msg.y, msg.z], dtype=float)
            self._lt_local = v.position_ned_m + _rot_body_to_ned(v.roll_rad, v.pitch_rad, v.yaw_rad) @ rel_b
        else:
            if msg.frame != mavlink.MAV_FRAME_LOCAL_NED:
                self._say(t_s, mavlink.MAV_SEVERITY_WARNING, "LANDING_TARGET: need LOCAL_NED")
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
            if p[0] >= 0.5:
                if self.armed:
                    return Ack(cmd, A)
                if self.mode is FlightMode.OFFBOARD and self.flavour is Autopilot.PX4 and not self._stream_ok(t_s):
                    return Ack(cmd, T, "arming in OFFBOARD needs a setpoint stream")
                if self.mode in (FlightMode.LAND, FlightMode.PRECLAND, FlightMode.RTL):
                    return Ack(cmd, D, f"cannot arm in {self.mode.value}")
                self.armed = True
                self._landed_since = None
                self._guided_airborne = False
                self._say(t_s, mavlink.MAV_SEVERITY_INFO, "Armed")
                return Ack(cmd, A)
            if not on_ground and p[1] != FORCE_MAGIC:
                return Ack(cmd, D, "disarm in flight refused")
            self._disarm(t_s, "commanded")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode = mode_from_set_mode(self.flavour, int(p[1]), int(p[2]))
            if mode is FlightMode.OTHER:
                return Ack(cmd, U, "unknown mode")
            if mode is FlightMode.OFFBOARD and self.flavour is Autopilot.PX4 and not self._stream_ok(t_s):
                self._say(t_s, mavlink.MAV_SEVERITY_WARNING, "Offboard rejected: no setpoint stream")
                return Ack(cmd, T, "no offboard setpoint stream")
            if mode is FlightMode.TAKEOFF and self.flavour is Autopilot.PX4:
                return self._px4_takeoff(t_s, cmd, math.nan)
            if mode is FlightMode.OFFBOARD and self.flavour is Autopilot.ARDUPILOT:
                self._guided_airborne = not on_ground
            self._set_mode(t_s, mode, "commanded")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed:
                return Ack(cmd, D, "not armed")
            if self.flavour is Autopilot.PX4:
                return self._px4_takeoff(t_s, cmd, p[6])
            if self.mode is not FlightMode.OFFBOARD:
                return Ack(cmd, D, "takeoff needs GUIDED")
            if not on_ground:
                return Ack(cmd, D, "already flying")
            alt = p[6] if math.isfinite(p[6]) and p[6] > 0 else self.cfg.default_takeoff_alt_m
            self._takeoff_alt_m = alt
            self._guided_airborne = True
            self._say(t_s, mavlink.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            self._set_mode(t_s, FlightMode.LAND, "NAV_LAND")
            return Ack(cmd, A)
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL or cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return Ack(cmd, A)
        return Ack(cmd, U, "unsupported command")

    def _px4_takeoff(self, t_s: float, cmd: int, alt_param: float) -> Ack:
        if not self.armed:
            return Ack(cmd, mavlink.MAV_RESULT_DENIED, "not armed")
        rel = alt_param - self.cfg.home_amsl_m if math.isfinite(alt_param) else math.nan
        alt = rel if math.isfinite(rel) and rel > 0.5 else self.cfg.default_takeoff_alt_m
        if math.isfinite(alt_param) and not rel > 0.5:
            self._say(t_s, mavlink.MAV_SEVERITY_WARNING, f"Takeoff alt {alt_param:.0f} m AMSL below home")
        self._takeoff_alt_m = alt
        self._set_mode(t_s, FlightMode.TAKEOFF, f"to {alt:.1f} m")
        return Ack(cmd, mavlink.MAV_RESULT_ACCEPTED)

    def _disarm(self, t_s: float, why: str) -> None:
        if self.armed:
            self.armed = False
            self._say(t_s, mavlink.MAV_SEVERITY_INFO, f"Disarmed ({why})")
        self._takeoff_alt_m = None
        self._guided_airborne = False

    # ------------------------------------------------------------------ control
    def step(self, view: VehicleView) -> VehicleCommand:
        """Decide the vehicle command for the next physics step."""
        self._view = view
        t = view.t_s
        cfg = self.cfg
        if not self.armed:
            return VehicleCommand(motors_off=True)
        # touchdown / auto-disarm
        if view.on_ground and self.mode in (FlightMode.LAND, FlightMode.PRECLAND):
            if self._landed_since is None:
                self._landed_since = t
                self._say(t, mavlink.MAV_SEVERITY_INFO, "Landing detected")
            elif t - self._landed_since >= cfg.disarm_after_land_s:
                self._disarm(t, "landed")
                return VehicleCommand(motors_off=True)
        elif not view.on_ground:
            self._landed_since = None
        # failsafes on the companion's stream
        if self.mode is FlightMode.OFFBOARD:
            age = math.inf if self._sp_t is None else t - self._sp_t
            if self.flavour is Autopilot.PX4 and age > cfg.offboard_loss_s:
                target = FlightMode.HOLD if cfg.loss_action is LossAction.HOLD else FlightMode.LAND
                self._say(t, mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: offboard lost, {target.value}")
                self._set_mode(t, target, "offboard setpoints lost")
            elif (self.flavour is Autopilot.ARDUPILOT and self._guided_airborne and self._takeoff_alt_m is None
                  and self._sp_t is not None and age > cfg.guided_timeout_s):
                # only a velocity command that stopped coming times out (hovering after takeoff does not)
                if cfg.loss_action is LossAction.LAND:
                    self._say(t, mavlink.MAV_SEVERITY_CRITICAL, "Guided timeout: LAND")
                    self._set_mode(t, FlightMode.LAND, "guided setpoints timed out")
                elif self._hold_pos is None:
                    self._say(t, mavlink.MAV_SEVERITY_WARNING, "Guided timeout: stopping")
                    self._hold_pos = view.position_ned_m.copy()
        mode = self.mode
        if mode is FlightMode.OFFBOARD:
            if self.flavour is Autopilot.ARDUPILOT:
                if self._takeoff_alt_m is not None:
                    if -view.position_ned_m[2] >= self._takeoff_alt_m - 0.05:
                        self._takeoff_alt_m = None
                        self._hold_pos = view.position_ned_m.copy()
                        self._sp, self._sp_t = None, None
                    else:
                        return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, -cfg.takeoff_speed_mps]), motors_off=False)
                if not self._guided_airborne and view.on_ground:
                    return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, 0.5]), motors_off=False)
                age = math.inf if self._sp_t is None else t - self._sp_t
                if self._sp is None or age > cfg.guided_timeout_s:
                    hold = self._hold_pos if self._hold_pos is not None else view.position_ned_m.copy()
                    self._hold_pos = hold
                    return VehicleCommand(position_ned_m=hold, motors_off=False)
                self._hold_pos = None
            if self._sp is None:
                return VehicleCommand(velocity_ned_mps=np.zeros(3), motors_off=False)
            vel, yaw, yaw_rate = self._sp
            return VehicleCommand(velocity_ned_mps=self._clip(vel), yaw_rad=yaw, yaw_rate_rps=yaw_rate, motors_off=False)
        if mode is FlightMode.TAKEOFF:
            alt = self._takeoff_alt_m or cfg.default_takeoff_alt_m
            if -view.position_ned_m[2] >= alt - 0.05:
                self._set_mode(t, FlightMode.HOLD, "takeoff done")
                return VehicleCommand(position_ned_m=self._hold_pos, motors_off=False)
            return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, -cfg.takeoff_speed_mps]), motors_off=False)
        if mode in (FlightMode.LAND, FlightMode.PRECLAND):
            h = -view.position_ned_m[2]
            vz = cfg.land_speed_mps if h < cfg.land_slow_below_m else cfg.land_speed_high_mps
            v_xy = np.zeros(2)
            precision = mode is FlightMode.PRECLAND or self.flavour is Autopilot.ARDUPILOT
            fresh = self._lt_t is not None and t - self._lt_t <= cfg.landing_target_timeout_s
            if precision and fresh and self._lt_local is not None:
                err = self._lt_local[:2] - view.position_ned_m[:2]
                v_xy = cfg.precland_gain_per_s * err
                n = float(np.linalg.norm(v_xy))
                if n > cfg.precland_max_speed_mps:
                    v_xy *= cfg.precland_max_speed_mps / n
            return VehicleCommand(velocity_ned_mps=np.array([v_xy[0], v_xy[1], vz]), motors_off=False)
        if mode is FlightMode.HOLD or mode is FlightMode.POSITION:
            if self._hold_pos is None:
                self._hold_pos = view.position_ned_m.copy()
            if view.on_ground and mode is FlightMode.POSITION:
                return VehicleCommand(velocity_ned_mps=np.array([0.0, 0.0, 0.5]), motors_off=False)
            return VehicleCommand(position_ned_m=self._hold_pos, motors_off=False)
        return VehicleCommand(velocity_ned_mps=np.zeros(3), motors_off=False)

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
    def landing_target_local(self) -> np.ndarray | None:
        return None if self._lt_local is None else self._lt_local.copy()
