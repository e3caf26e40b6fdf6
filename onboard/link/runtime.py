"""``tland onboard`` at run time: camera -> perception -> EKF -> guidance -> MAVLink, with the pad.

Threads (all on one :class:`~onboard.link.clock.ScaledClock`):

- MAVLink receive (``MavLink``): IMU and attitude samples are queued for the EKF as they arrive;
- camera: newest frame -> ``Perception.process`` with the attitude and height at exposure ->
  PoseMeasurement queued (its capture time kept for the latency figure);
- control loop (``control_hz``, 50 Hz): IMU queue -> ``Ekf.predict_imu``; radar -> ``update_radar``;
  measurements -> ``update_vision``; every ``setpoint_hz`` (20 Hz): the pad gate
  (``PadClient.approach_allowed``), ``Guidance.step``, one SET_POSITION_TARGET_LOCAL_NED (own
  guidance) or LANDING_TARGET per new fix (autopilot precision landing); VehicleState on Zenoh
  (5 Hz); phase hints to the pad (1 Hz); a status line (1 Hz wall).

Missions (``mission``):

    takeoff-land   reserve for takeoff -> wait READY -> arm -> climb to takeoff_height_m -> hover
                   hover_s -> release -> reserve for landing -> wait READY -> land -> disarm -> release
    land           (arriving: airborne and armed) hold, switch to OFFBOARD/GUIDED -> reserve for landing ->
                   wait READY -> land -> disarm -> release
    none           estimate and publish only

Flying modes: ``own`` = tland's guidance through PX4 OFFBOARD / ArduPilot GUIDED velocity
setpoints; ``autopilot`` = takeoff as ``own``, then the autopilot's own precision landing (PX4
AUTO.PRECLAND / ArduPilot LAND) fed with LANDING_TARGET. In both, the approach is armed only with
a granted session and a fresh READY status; when either goes away the guidance holds (own) or the
autopilot is put in hold (autopilot mode) - never a blind descent.

When the pad cannot take the landing (it refuses the session because another vehicle holds it,
it is not READY, or it stops being ready mid-approach) ``on_pad_lost`` decides: ``hold`` waits over
the pad (never descending below the hold height) until it is ready or ``ready_timeout_s`` runs out;
``divert`` waits ``divert_after_s`` and then asks the fleet registry for the nearest ready pad that
nobody else holds (:func:`onboard.pad.divert.choose_divert_pad`). With one, the vehicle climbs back
to the mission height, releases its session and hands over to the mission with the new pad's id and
position (outcome ``divert``): the leg between sites is flown by the mission, on GNSS at height,
and the landing there by ``tland onboard --mission land --pad NEW``. Without one (no registry, no
ready pad in ``divert_radius_m``) it says why and keeps holding.

Failures are reported, not swallowed: a refused command, a refused session, link loss (the
flight controller's own failsafe then flies: PX4 falls back from OFFBOARD, ArduPilot stops after
its GUIDED timeout), the autopilot leaving OFFBOARD. Events go to ``events`` as JSON lines
(stdout in the CLI) and the mission result says how it ended.
"""

from __future__ import annotations

import enum
import json
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TextIO

import numpy as np

from onboard.link.clock import ScaledClock
from onboard.link.errors import CommandRejectedError, CommandTimeoutError, LinkError, LinkLostError
from onboard.link.mavlink import LinkState, MavLink
from onboard.link.modes import Autopilot, FlightMode, mode_name

if TYPE_CHECKING:
    from onboard.camera import CameraModel
    from protocol.messages import PadInfo


class Mission(enum.Enum):
    TAKEOFF_LAND = "takeoff-land"
    LAND = "land"
    NONE = "none"


class PadLostPolicy(enum.Enum):
    HOLD = "hold"
    DIVERT = "divert"


class FlyMode(enum.Enum):
    OWN = "own"
    AUTOPILOT = "autopilot"


class Outcome(enum.Enum):
    LANDED = "landed"
    FAILSAFE = "failsafe"
    LINK_LOST = "link_lost"
    HANDOVER = "handover"
    DIVERT = "divert"
    REFUSED = "refused"
    ERROR = "error"
    STOPPED = "stopped"


@dataclass(frozen=True, kw_only=True)
class OnboardConfig:
    mavlink_url: str = "udpout:127.0.0.1:14550"
    camera: str = "sim:uav-01"
    radar: str = "mavlink"
    """A serial device / pty of the TI radar's data port, or ``mavlink`` (the autopilot's DISTANCE_SENSOR)."""
    radar_cli: str | None = None
    radar_cfg: str | None = None
    """The radar's CLI port and a TI .cfg profile typed into it at start (None: already configured)."""
    pad_id: str = "pad-01"
    vehicle_id: str = "uav-01"
    fly_mode: FlyMode = FlyMode.OWN
    mission: Mission = Mission.TAKEOFF_LAND
    autopilot: Autopilot | None = None
    zenoh_connect: tuple[str, ...] = ()
    zenoh_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    """Listening (even on an ephemeral loopback port) lets Zenoh gossip connect peers that share the pad."""
    fleet_key: bytes = b""
    speed: float = 1.0
    takeoff_height_m: float = 15.0
    hover_s: float = 5.0
    liftoff_height_m: float = 1.0
    """The autopilot's own vertical takeoff ends here; tland's guidance takes over (the plate fills the
    view from the ground)."""
    ready_timeout_s: float = 600.0
    """Wall seconds to wait for the pad to become READY before giving up."""
    control_hz: float = 50.0
    setpoint_hz: float = 20.0
    status_max_age_s: float = 2.0
    link_lost_giveup_s: float = 10.0
    camera_file: str | None = None
    vision_position: bool = False
    status_line: bool = True
    max_mission_s: float = 900.0
    on_pad_lost: PadLostPolicy = PadLostPolicy.HOLD
    divert_after_s: float = 20.0
    """Simulated seconds the pad may stay unavailable during a landing before ``divert`` acts."""
    divert_radius_m: float = 5000.0
    landing_yaw: str = "auto"
    """Yaw to land with: "auto" puts the camera above the plate (onboard.guidance.landing_yaw),
    "keep" keeps the yaw the landing began with, a number is degrees from the pad's x axis."""

    def landing_yaw_pad_rad(self, pad_info: PadInfo, camera: CameraModel) -> float | None:
        if self.landing_yaw == "auto":
            from onboard.guidance import camera_over_plate_yaw_rad

            return camera_over_plate_yaw_rad(pad_info, camera)
        if self.landing_yaw == "keep":
            return None
        return math.radians(float(self.landing_yaw))

    def __post_init__(self) -> None:
        problems = []
        if self.landing_yaw not in ("auto", "keep"):
            try:
                if not math.isfinite(float(self.landing_yaw)):
                    raise ValueError
            except ValueError:
                problems.append(f"landing_yaw must be auto, keep or degrees, got {self.landing_yaw!r}")
        if not self.divert_after_s >= 0:
            problems.append(f"divert_after_s must be >= 0, got {self.divert_after_s}")
        if not self.divert_radius_m > 0:
            problems.append(f"divert_radius_m must be > 0, got {self.divert_radius_m}")
        if not self.speed > 0:
            problems.append(f"speed must be > 0, got {self.speed}")
        if not self.setpoint_hz >= 10.0:
            problems.append(f"setpoint_hz must be >= 10 (OFFBOARD/GUIDED need a stream), got {self.setpoint_hz}")
        if not 0.5 <= self.takeoff_height_m <= 100:
            problems.append(f"takeoff_height_m must be in [0.5, 100], got {self.takeoff_height_m}")
        if self.mission is not Mission.NONE and not self.fleet_key:
            problems.append("a mission needs the fleet key (--fleet-key-file, or --dev-fleet-key in simulation)")
        if problems:
            raise ValueError("onboard: " + "; ".join(problems))


class MissionAbort(Exception):
    def __init__(self, outcome: Outcome, reason: str) -> None:
        self.outcome = outcome
        self.reason = reason
        super().__init__(reason)


@dataclass
class LatencyStats:
    """Frame capture -> first setpoint that used the fix (seconds of the process clock)."""

    frame_to_setpoint_s: list[float] = field(default_factory=list)
    frame_to_measurement_s: list[float] = field(default_factory=list)
    setpoint_times_s: list[float] = field(default_factory=list)

    def summary(self, speed: float) -> dict[str, float]:
        def pct(v: list[float], q: float) -> float:
            return float(np.percentile(np.asarray(v) / speed, q)) if v else float("nan")

        rate = float("nan")
        ts = self.setpoint_times_s
        if len(ts) > 10:
            dts = np.diff(np.asarray(ts)) / speed
            rate = float(1.0 / np.mean(dts))
        return {
            "frame_to_setpoint_p50_ms": 1e3 * pct(self.frame_to_setpoint_s, 50),
            "frame_to_setpoint_p99_ms": 1e3 * pct(self.frame_to_setpoint_s, 99),
            "frame_to_measurement_p50_ms": 1e3 * pct(self.frame_to_measurement_s, 50),
            "frame_to_measurement_p99_ms": 1e3 * pct(self.frame_to_measurement_s, 99),
            "setpoint_rate_wall_hz": rate,
            "setpoint_rate_sim_hz": rate / speed if rate == rate else rate,
            "fused_fixes": float(len(self.frame_to_setpoint_s)),
        }


def _attitude_at(hist: deque, t: float) -> tuple[float, float, float] | None:
    """Roll, pitch, yaw (local) of the ATTITUDE sample nearest to t (50 Hz: within 10 ms)."""
    snap = tuple(hist)  # one C-level copy: the receive thread appends concurrently
    if not snap:
        return None
    best = min(snap, key=lambda a: abs(a[0] - t))
    return best[1], best[2], best[3]


class OnboardApp:
    def __init__(self, cfg: OnboardConfig, *, out: TextIO = sys.stdout, err: TextIO = sys.stderr) -> None:
        self.cfg = cfg
        self.out = out
        self.err = err
        self.clock = ScaledClock(cfg.speed)
        self._stop = threading.Event()
        self.latency = LatencyStats()
        self.outcome: Outcome | None = None
        self.outcome_reason = ""
        self._imu_q: deque = deque(maxlen=2000)
        self._att_hist: deque = deque(maxlen=200)
        self._meas_q: deque = deque(maxlen=50)
        self._pending_fix_t: list[float] = []
        self._last_fix = None
        self._last_fix_att = None
        self._radar_h: float | None = None
        self._radar_t = -math.inf
        self._phase_name = "idle"
        self._last_status_wall = 0.0
        self._gate_reason = ""
        self._gate_closed_since: float | None = None
        self.divert_target: dict | None = None
        self.frames = 0
        self.fixes = 0
        self.vision_reasons: dict[str, int] = {}
        self.transitions: list[dict] = []
        self._autopilot_mode_ok = True
        self._zenoh = None
        self.pad = None
        self.link: MavLink | None = None
        self._guidance_lock = threading.Lock()
        self._wake = threading.Event()

    # ------------------------------------------------------------------ reporting
    def emit(self, event: str, **fields: object) -> None:
        self.out.write(json.dumps({"event": event, "t_s": round(self.clock(), 3), **fields}, default=str) + "\n")
        self.out.flush()

    def stop(self) -> None:
        self._stop.set()

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        from onboard.camera import CameraModel, boson640
        from onboard.camera.sources import open_source
        from onboard.estimate.ekf import Ekf, EkfConfig
        from onboard.guidance import Guidance, GuidanceConfig
        from onboard.pad import PadClient, open_session
        from onboard.perception import Perception

        cfg = self.cfg
        self._zenoh = open_session(mode="peer", connect=cfg.zenoh_connect, listen=cfg.zenoh_listen)
        self.pad = PadClient(self._zenoh, pad_id=cfg.pad_id, vehicle_id=cfg.vehicle_id, fleet_key=cfg.fleet_key,
                             status_max_age_s=cfg.status_max_age_s)
        info = self.pad.fetch_info()
        self.emit("pad_info", pad_id=info.pad_id, name=info.name, markers=len(info.markers),
                  heading_deg=info.site.heading_deg)
        self.pad.start()
        from protocol.keys import vehicle_state

        self._state_pub = self._zenoh.declare_publisher(vehicle_state(cfg.vehicle_id))
        camera = CameraModel.from_json(cfg.camera_file) if cfg.camera_file else boson640()
        self.perception = Perception(camera, info)
        self.camera_model = camera
        self.ekf = Ekf(EkfConfig(), self.clock())
        self.guidance = Guidance(GuidanceConfig(takeoff_height_m=cfg.takeoff_height_m,
                                                landing_yaw_pad_rad=cfg.landing_yaw_pad_rad(info, camera)), self.clock())
        self.link = MavLink(cfg.mavlink_url, clock=self.clock, autopilot=cfg.autopilot)
        self.link.add_listener(self._on_mavlink)
        self.link.start()
        tel = self.link.wait_heartbeat(timeout_s=20.0 * cfg.speed)
        self.emit("link", state="up", autopilot=tel.autopilot.value, mode=mode_name(tel.autopilot, tel.mode))
        self.source = open_source(cfg.camera, clock=self.clock, zenoh_session=self._zenoh,
                                  time_map=self.link.timesync.to_local_s)
        self.radar = None
        if cfg.radar != "mavlink":
            from onboard.radar import SerialRadar, config_lines, send_config

            if cfg.radar_cli and cfg.radar_cfg:
                send_config(cfg.radar_cli, config_lines(cfg.radar_cfg))
                self.emit("radar", configured=cfg.radar_cfg, cli=cfg.radar_cli)
            self.radar = SerialRadar(cfg.radar, clock=self.clock)

    def _on_mavlink(self, msg: object) -> None:
        mtype = msg.get_type()
        if mtype == "HIGHRES_IMU" or mtype == "SCALED_IMU":
            imu = self.link.telemetry().imu
            if imu is not None:
                self._imu_q.append(imu)
        elif mtype == "ATTITUDE":
            a = self.link.telemetry().attitude
            if a is not None:
                self._att_hist.append((a.t_s, a.roll_rad, a.pitch_rad, a.yaw_rad))

    # ------------------------------------------------------------------ threads
    def _camera_loop(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.source.read(timeout_s=0.2)
            except Exception as exc:  # noqa: BLE001 - a camera failure is reported, the loop goes on
                self.emit("camera_error", message=str(exc))
                self._stop.wait(0.5)
                continue
            if frame is None:
                continue
            self.frames += 1
            att = _attitude_at(self._att_hist, frame.t_capture_s)
            h = self._height()
            if att is None or h is None:
                self.vision_reasons["no attitude or height yet"] = self.vision_reasons.get("no attitude or height yet", 0) + 1
                continue
            res = self.perception.process(frame.image, frame.t_capture_s, max(h, 0.05), att[0], att[1],
                                          frame_index=frame.index)
            if res.measurement is None:
                key = (res.reason or "no fix").split(":")[0][:60]
                self.vision_reasons[key] = self.vision_reasons.get(key, 0) + 1
                continue
            self.fixes += 1
            self.latency.frame_to_measurement_s.append(self.clock() - frame.t_capture_s)
            self._meas_q.append((frame.t_capture_s, res.measurement, att))
            self._wake.set()  # the control loop fuses and acts on it now

    def _height(self) -> float | None:
        now = self.clock()
        if self.radar is None:
            d = self.link.telemetry().distance
            att = self.link.telemetry().attitude
            if d is None or not d.valid or now - d.t_s > 0.5:
                return None
            tilt = math.cos(att.roll_rad) * math.cos(att.pitch_rad) if att is not None else 1.0
            return d.distance_m * tilt
        if now - self._radar_t > 0.5:
            return None
        return self._radar_h

    # ------------------------------------------------------------------ control
    def _control_step(self, t: float, send_setpoint: bool) -> None:
        from onboard.estimate.ekf_math import c_n_b

        link = self.link
        while self._imu_q:
            imu = self._imu_q.popleft()
            att = _attitude_at(self._att_hist, imu.t_s)
            if att is not None:
                self.ekf.predict_imu(imu.t_s, imu.accel_b_mps2, imu.gyro_b_rps, att[0], att[1])
        if self.radar is not None:
            try:
                for r in self.radar.poll():
                    if r.valid:
                        self._radar_h, self._radar_t = r.height_m, r.t_s
                        self.ekf.update_radar(r.t_s, r.height_m)
            except LinkError as exc:
                self.emit("radar_error", message=str(exc))
        else:
            d = link.telemetry().distance
            if d is not None and d.valid and d.t_s > self._radar_t:
                h = self._height()
                if h is not None:
                    self._radar_h, self._radar_t = h, d.t_s
                    self.ekf.update_radar(d.t_s, h)
        new_fix = None
        while self._meas_q:
            t_cap, meas, att = self._meas_q.popleft()
            inn = self.ekf.update_vision(meas)
            if inn.accepted:
                self._pending_fix_t.append(t_cap)
            new_fix = (t_cap, meas, att)
        # a freshly fused fix is acted on at once, not at the next cadence tick (latency)
        if not send_setpoint and not self._pending_fix_t:
            return
        tel = link.telemetry()
        est = self.ekf.output(t)
        gate = self.pad.approach_allowed() if self.pad is not None else None
        pad_ready = gate is not None and gate.ok
        if gate is not None and gate.reason != self._gate_reason:
            self._gate_reason = gate.reason
            self.emit("gate", ok=gate.ok, reason=gate.reason)
        if gate is not None:
            if gate.ok:
                self._gate_closed_since = None
            elif self._gate_closed_since is None:
                self._gate_closed_since = t
        session_ok = self.pad is not None and self.pad.session_ok().ok
        yaw_local = tel.attitude.yaw_rad if tel.attitude is not None else None
        with self._guidance_lock:
            out = self.guidance.step(t, est, self._height(), pad_ready=pad_ready, session_ok=session_ok,
                                     yaw_local_rad=yaw_local)
        if self.guidance.transitions and (not self.transitions or
                                          self.transitions[-1]["n"] < len(self.guidance.transitions)):
            for tr in self.guidance.transitions[len(self.transitions):]:
                rec = {"n": len(self.transitions) + 1, "t_s": round(tr.t_s, 3), "from": tr.from_phase.value,
                       "to": tr.to_phase.value, "reason": tr.reason}
                self.transitions.append(rec)
                self.emit("phase", **{k: v for k, v in rec.items() if k != "n"})
        self._phase_name = out.phase.value
        if not self._flying_own:
            self._phase_name = "precland" if self._precland_active else "hold"
        self._last_out = out
        self._check_ground_contact(tel, out)
        if link.state is not LinkState.OK:
            return
        if self._ground_contact_t is not None:
            # on the ground by the autopilot's land detector: keep pressing down until disarmed
            link.send_velocity_ned((0.0, 0.0, 0.3), yaw_rate_rps=0.0)
        elif self.cfg.fly_mode is FlyMode.OWN or self._flying_own:
            link.send_velocity_ned(out.velocity_sp_local_ned_mps, yaw_rad=out.yaw_sp_rad, yaw_rate_rps=out.yaw_rate_sp_rps)
        elif new_fix is not None and self._precland_active:
            t_cap, meas, att = new_fix
            p = np.asarray(meas.position_m, dtype=float)
            if link.autopilot is Autopilot.ARDUPILOT:
                C_P_b = c_n_b(att[0], att[1], meas.yaw_rad)
                link.send_landing_target(t_exposure_s=t_cap, target_rel_body_frd_m=C_P_b.T @ (-p))
            else:
                lp = tel.local_position
                if lp is not None:
                    off = att[2] - meas.yaw_rad
                    c, s = math.cos(off), math.sin(off)
                    C_L_P = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                    target = lp.position_ned_m + C_L_P @ (-p)
                    link.send_landing_target(t_exposure_s=t_cap, target_local_ned_m=target,
                                             vehicle_local_ned_m=lp.position_ned_m)
        else:
            return
        t_sent = self.clock()
        self.latency.setpoint_times_s.append(t_sent)
        for t_cap in self._pending_fix_t:
            self.latency.frame_to_setpoint_s.append(t_sent - t_cap)
        self._pending_fix_t.clear()
        if self.cfg.vision_position and new_fix is not None:
            t_cap, meas, att = new_fix
            link.send_vision_position(t_exposure_s=t_cap, position_m=meas.position_m, roll_rad=att[0], pitch_rad=att[1],
                                      yaw_rad=meas.yaw_rad)

    _flying_own = True
    _precland_active = False
    _landing = False
    _ground_contact_t: float | None = None

    def _check_ground_contact(self, tel, out) -> None:
        """The autopilot's land detector (EXTENDED_SYS_STATE ON_GROUND) ends a landing that the vision
        can no longer see: below ~0.5 m the plate overfills the view and the EKF coasts, so the
        guidance's own land detection may come late or not at all."""
        from onboard.guidance import GuidancePhase
        from onboard.link.mavlink import LandedState

        if not self._landing or self._ground_contact_t is not None:
            return
        h = self._height()
        low = h is not None and h < self.guidance.config.ground_height_m + 0.2
        if (tel.landed is LandedState.ON_GROUND and low and out.phase in (
                GuidancePhase.TOUCHDOWN, GuidancePhase.HOLD, GuidancePhase.CLIMB, GuidancePhase.REFINE, GuidancePhase.LANDED)):
            self._ground_contact_t = self.clock()
            self.emit("ground_contact", phase=out.phase.value, height_m=h, source="autopilot land detector")

    def _control_loop(self) -> None:
        period = 1.0 / self.cfg.control_hz
        sp_every = max(1, round(self.cfg.control_hz / self.cfg.setpoint_hz))
        k = 0
        next_t = self.clock()
        next_pub = next_hint = 0.0
        while not self._stop.is_set():
            t = self.clock()
            try:
                self._control_step(t, send_setpoint=(k % sp_every == 0))
            except Exception as exc:  # noqa: BLE001 - the loop must keep the vehicle commanded
                self.emit("control_error", message=f"{type(exc).__name__}: {exc}")
            k += 1
            if t >= next_pub:
                next_pub = t + 0.2
                self._publish_state(t)
            if t >= next_hint:
                next_hint = t + 1.0
                self._phase_hint()
            if self.cfg.status_line and time.monotonic() - self._last_status_wall >= 1.0:
                self._last_status_wall = time.monotonic()
                self._print_status(t)
            if self._wake.is_set():
                self._wake.clear()
                continue  # a fix arrived while stepping: handle it without sleeping
            next_t += period
            self._wake.wait(max(0.0, self.clock.wall_s(next_t - self.clock())))
            if self._wake.is_set():
                self._wake.clear()
                next_t -= period  # an extra iteration for the fix; keep the cadence
            if self.clock() - next_t > 1.0:
                next_t = self.clock()

    def _publish_state(self, t: float) -> None:
        from protocol.messages import VehicleState

        est = self.ekf.output(t)
        from protocol.messages import VehiclePhase

        out = getattr(self, "_last_out", None)
        phase = out.vehicle_phase if out is not None else None
        if not self._flying_own:  # the autopilot's precision landing flies
            phase = VehiclePhase.APPROACH if self._precland_active else VehiclePhase.HOLD
        g = self.pad.grant if self.pad is not None else None
        pos = est.position_m if est.initialised else None
        try:
            msg = VehicleState(vehicle_id=self.cfg.vehicle_id, stamp_s=time.time(), phase=phase or VehiclePhase.IDLE,
                               pad_id=self.cfg.pad_id, session_id=g.session_id if g else None,
                               x_m=float(pos[0]) if pos is not None else None, y_m=float(pos[1]) if pos is not None else None,
                               z_m=float(pos[2]) if pos is not None else None,
                               yaw_rad=float(est.yaw_rad) if est.initialised else None, height_m=self._height(),
                               estimate_healthy=bool(est.healthy), blind_s=min(float(est.blind_s), 1e6),
                               reason=(out.reason if out is not None else None) or None)
            self._state_pub.put(msg.to_bytes())
        except Exception as exc:  # noqa: BLE001 - a dashboard problem must not stop the flight
            self.emit("state_publish_error", message=str(exc))

    def _phase_hint(self) -> None:
        from protocol.messages import VehiclePhase

        out = getattr(self, "_last_out", None)
        if out is not None and self.pad is not None:
            self.pad.tick()
            phase = out.vehicle_phase
            if not self._flying_own:
                phase = VehiclePhase.APPROACH if self._precland_active else VehiclePhase.HOLD
            self.pad.send_phase(phase, self._height())

    def _print_status(self, t: float) -> None:
        tel = self.link.telemetry()
        est = self.ekf.output(t)
        st, age = self.pad.status()
        ap = tel.autopilot
        mode = mode_name(ap, tel.mode) if ap else "?"
        h = self._height()
        xy = f"({est.position_m[0]:+.2f},{est.position_m[1]:+.2f})" if est.initialised else "(----)"
        pad = f"{st.state.value}/{age:.1f}s" if st is not None else "none"
        sess = "ok" if self.pad.session_ok().ok else "none"
        line = (f"[{t:7.1f}s] {self._phase_name.upper():9s} h={h if h is not None else float('nan'):6.2f}m xy={xy} "
                f"est={'ok' if est.healthy else 'no'} blind={min(est.blind_s, 99):4.1f}s pad={pad} session={sess} "
                f"link={self.link.state.value} fc={mode}{' armed' if tel.armed else ''} fixes={self.fixes}/{self.frames}")
        self.err.write(line + "\n")
        self.err.flush()

    # ------------------------------------------------------------------ mission helpers
    def _wait(self, what: str, cond: Callable[[], bool], timeout_s: float, *, wall: bool = False) -> None:
        t_end = (time.monotonic() if wall else self.clock()) + timeout_s
        while not cond():
            self._check_link()
            if self._stop.is_set():
                raise MissionAbort(Outcome.STOPPED, f"stopped while waiting for {what}")
            if (time.monotonic() if wall else self.clock()) > t_end:
                raise MissionAbort(Outcome.ERROR, f"timed out waiting for {what}")
            time.sleep(0.02)

    def _check_link(self) -> None:
        link = self.link
        for ev in link.drain_events():
            self.emit("fc_event", kind=ev.kind, message=ev.message)
        if link.state is LinkState.LOST:
            if not getattr(self, "_lost_since", None):
                self._lost_since = self.clock()
                self.emit("link", state="lost", reason="no heartbeat from the flight controller; its failsafe flies now")
            elif self.clock() - self._lost_since > self.cfg.link_lost_giveup_s:
                raise MissionAbort(Outcome.LINK_LOST, f"flight controller link lost for > {self.cfg.link_lost_giveup_s:g} s")
        elif getattr(self, "_lost_since", None):
            self._lost_since = None
            self.emit("link", state="restored", mode=mode_name(link.autopilot, link.telemetry().mode))
        if self._expect_offboard and link.state is LinkState.OK:
            tel = link.telemetry()
            if tel.mode is not FlightMode.OFFBOARD and tel.heartbeat_t_s is not None and tel.heartbeat_t_s > self._offboard_since:
                raise MissionAbort(Outcome.HANDOVER, f"the autopilot left {mode_name(link.autopilot, FlightMode.OFFBOARD)} "
                                                     f"(now {mode_name(link.autopilot, tel.mode)}): its failsafe has control")

    _expect_offboard = False
    _offboard_since = math.inf

    def _command(self, what: str, fn: Callable[[], None], retries: int = 3) -> None:
        for attempt in range(retries):
            try:
                fn()
                self.emit("command", command=what, result="accepted")
                return
            except CommandRejectedError as exc:
                self.emit("command", command=what, result="rejected", detail=str(exc), attempt=attempt + 1)
                if attempt + 1 == retries:
                    raise MissionAbort(Outcome.ERROR, f"{what} rejected: {exc.result}") from exc
                self.clock.sleep(1.0)
            except (CommandTimeoutError, LinkLostError) as exc:
                self.emit("command", command=what, result="no-ack", detail=str(exc))
                raise MissionAbort(Outcome.LINK_LOST if isinstance(exc, LinkLostError) else Outcome.ERROR, str(exc)) from exc

    def _reserve(self, intent) -> None:
        from onboard.pad import PadClientError
        from protocol.messages import Intent

        try:
            g = self.pad.reserve(intent)
        except PadClientError as exc:
            self.emit("session", granted=False, intent=intent.value, reason=str(exc))
            if intent is Intent.LANDING and self.cfg.on_pad_lost is PadLostPolicy.DIVERT:
                self._divert(f"pad {self.cfg.pad_id} refused the landing: {exc}")
            raise MissionAbort(Outcome.REFUSED, str(exc)) from exc
        self.emit("session", granted=True, intent=intent.value, session_id=g.session_id, lease_s=g.lease_s)

    def _wait_ready(self, *, landing: bool = False) -> None:
        t0 = time.monotonic()
        t0_sim = self.clock()
        last = ""
        divert_tried = False
        while True:
            g = self.pad.ready_fresh()
            if g.ok:
                self.emit("pad_ready", waited_wall_s=round(time.monotonic() - t0, 2))
                return
            if g.reason != last:
                last = g.reason
                self.emit("pad_waiting", reason=g.reason)
            if (landing and not divert_tried and self.cfg.on_pad_lost is PadLostPolicy.DIVERT
                    and self.clock() - t0_sim >= self.cfg.divert_after_s):
                divert_tried = True
                self._divert(f"pad {self.cfg.pad_id} not READY for {self.cfg.divert_after_s:g} s: {g.reason}")
            self.pad.tick()
            self._check_link()
            if self._stop.is_set():
                raise MissionAbort(Outcome.STOPPED, "stopped while waiting for the pad")
            if time.monotonic() - t0 > self.cfg.ready_timeout_s:
                raise MissionAbort(Outcome.REFUSED, f"pad not READY within {self.cfg.ready_timeout_s:g} s: {g.reason}")
            time.sleep(0.1)

    def _phase(self):
        return self.guidance.phase

    def _pad_lost_too_long(self) -> bool:
        """``divert`` policy, during a landing: the pad has been unavailable for ``divert_after_s``."""
        since = self._gate_closed_since
        return (self.cfg.on_pad_lost is PadLostPolicy.DIVERT and since is not None
                and self.clock() - since >= self.cfg.divert_after_s)

    def _divert(self, why: str) -> None:
        """Find another pad and hand over to the mission with it (raises MissionAbort(DIVERT));
        returns, having said why, when there is none, so the caller keeps holding."""
        from onboard.pad.divert import DivertConfig, choose_divert_pad

        site = self.pad.info.site
        choice = choose_divert_pad(self._zenoh, site.lat_deg, site.lon_deg, current_pad_id=self.cfg.pad_id,
                                   vehicle_id=self.cfg.vehicle_id, config=DivertConfig(radius_m=self.cfg.divert_radius_m))
        if choice.pad is None:
            self.emit("divert", ok=False, why=why, reason=f"{choice.reason}: holding over {self.cfg.pad_id}")
            return
        target = choice.pad
        tsite = target.info.site
        self.divert_target = {"pad_id": target.pad_id, "name": target.info.name, "lat_deg": tsite.lat_deg,
                              "lon_deg": tsite.lon_deg, "alt_m": tsite.alt_m, "distance_m": target.distance_m}
        self.emit("divert", ok=True, why=why, **self.divert_target,
                  alternatives=[p.pad_id for p in choice.alternatives])
        tel = self.link.telemetry() if self.link is not None else None
        if tel is not None and tel.armed and self._flying_own:
            # Back up to the mission height over this pad before the mission flies the leg.
            h = self.cfg.takeoff_height_m
            with self._guidance_lock:
                self.guidance.hold_at(h)
            self._wait(f"climb to {h:g} m before diverting", lambda: (self._height() or 0.0) >= h - 0.5, h * 4 + 30.0)
        elif tel is not None and tel.armed:
            ap = self.link.autopilot
            self._precland_active = False
            self._command(f"mode {mode_name(ap, FlightMode.HOLD)}", lambda: self.link.set_mode(FlightMode.HOLD))
        if self.pad.grant is not None:
            self.pad.release()
            self.emit("session", released=True, intent="landing")
        d = f"{target.distance_m:.0f} m away" if target.distance_m is not None else "distance unknown"
        raise MissionAbort(Outcome.DIVERT, f"diverting to pad {target.pad_id} ({d}, {tsite.lat_deg:.6f}, "
                                           f"{tsite.lon_deg:.6f}): {why}")

    # ------------------------------------------------------------------ missions
    def _arm_and_takeoff(self) -> None:
        from onboard.guidance import GuidancePhase

        link = self.link
        cfg = self.cfg
        ap = link.autopilot
        self._flying_own = True
        # Lift-off is the autopilot's (vertical, holding its horizontal position) to liftoff_height_m,
        # where the camera sees the whole plate; then tland's guidance climbs on, centred. Meanwhile
        # the (IDLE) guidance streams zero setpoints, which PX4 needs before OFFBOARD.
        self.clock.sleep(1.0)
        h0 = cfg.liftoff_height_m
        if ap is Autopilot.ARDUPILOT:
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
            self._command("arm", link.arm)
            self._command(f"takeoff {h0:g} m (GUIDED)", lambda: link.takeoff(h0))
        else:
            self._command("arm", link.arm)
            self._command(f"takeoff {h0:g} m (AUTO.TAKEOFF)", lambda: link.takeoff(h0))
        self._wait(f"lift-off to {h0:g} m", lambda: (self._height() or 0.0) > h0 - 0.1, 30.0)
        if ap is not Autopilot.ARDUPILOT:
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
        self._offboard_since = self.clock()
        self._expect_offboard = True
        with self._guidance_lock:
            self.guidance.start_takeoff(cfg.takeoff_height_m)
        self._wait(f"takeoff to {cfg.takeoff_height_m:g} m",
                   lambda: self._phase() in (GuidancePhase.HANDOVER, GuidancePhase.FAILSAFE, GuidancePhase.HOLD)
                   and self.guidance.transitions and self.guidance.transitions[-1].to_phase is not GuidancePhase.TAKEOFF,
                   timeout_s=cfg.takeoff_height_m * 4 + 60)
        if self._phase() is not GuidancePhase.HANDOVER:
            raise MissionAbort(Outcome.FAILSAFE, f"takeoff ended in {self._phase().value}: {self.guidance.reason}")
        self.emit("takeoff_done", height_m=self._height())

    def _land_own(self) -> None:
        from onboard.guidance import GuidancePhase

        with self._guidance_lock:
            self.guidance.start_landing()
        self._landing = True
        while True:
            self._wait("landing", lambda: self._phase() in (GuidancePhase.LANDED, GuidancePhase.FAILSAFE)
                       or self._ground_contact_t is not None or self._pad_lost_too_long(), timeout_s=self.cfg.max_mission_s)
            if self._ground_contact_t is not None or not self._pad_lost_too_long():
                break
            self._divert(f"pad {self.cfg.pad_id} unavailable for {self.cfg.divert_after_s:g} s mid-approach: "
                         f"{self._gate_reason}")
            self._gate_closed_since = self.clock()  # no pad to divert to: hold, and ask again later
        if self._ground_contact_t is None and self._phase() is GuidancePhase.FAILSAFE:
            raise MissionAbort(Outcome.FAILSAFE, self.guidance.failsafe_reason or self.guidance.reason)
        self._expect_offboard = False
        self._command("disarm", self.link.disarm)

    def _land_autopilot(self) -> None:
        from onboard.link.mavlink import LandedState

        link = self.link
        ap = link.autopilot
        target = FlightMode.PRECLAND
        self._flying_own = False
        self._precland_active = True
        self._expect_offboard = False
        self._command(f"mode {mode_name(ap, target)}", lambda: link.set_mode(target))
        held = False
        while True:
            self._check_link()
            if self._stop.is_set():
                raise MissionAbort(Outcome.STOPPED, "stopped during the autopilot's landing")
            gate = self.pad.approach_allowed()
            tel = link.telemetry()
            if not gate.ok and not held:
                held = True
                self._precland_active = False
                self.emit("hold", reason=gate.reason)
                self._command(f"mode {mode_name(ap, FlightMode.HOLD)}", lambda: link.set_mode(FlightMode.HOLD))
            elif gate.ok and held:
                held = False
                self._precland_active = True
                self._command(f"mode {mode_name(ap, target)}", lambda: link.set_mode(target))
            if not tel.armed and tel.landed is LandedState.ON_GROUND and self.clock() > self._land_t0 + 2.0:
                return
            if held and self._pad_lost_too_long():
                self._divert(f"pad {self.cfg.pad_id} unavailable for {self.cfg.divert_after_s:g} s during the "
                             f"precision landing: {gate.reason}")
                self._gate_closed_since = self.clock()
            time.sleep(0.05)

    def _take_over_in_flight(self) -> None:
        """``--mission land``: the vehicle arrives airborne (from a mission or a pilot); tland takes over."""
        link = self.link
        tel = link.telemetry()
        if not tel.armed:
            raise MissionAbort(Outcome.REFUSED, "the vehicle is not armed and flying: use --mission takeoff-land")
        self._flying_own = True
        if self.cfg.fly_mode is FlyMode.OWN:
            with self._guidance_lock:
                self.guidance.hold_at(self._height() or self.guidance.config.hold_height_m)
            self.clock.sleep(1.0)  # the hold streams setpoints: PX4 needs them before OFFBOARD
            ap = link.autopilot
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
            self._offboard_since = self.clock()
            self._expect_offboard = True
        self.emit("takeover", height_m=self._height())

    def run_mission(self) -> Outcome:
        from protocol.messages import Intent

        cfg = self.cfg
        if cfg.mission is Mission.NONE:
            while not self._stop.is_set():
                self._check_link()
                time.sleep(0.1)
            return Outcome.STOPPED
        if cfg.mission is Mission.TAKEOFF_LAND:
            self._reserve(Intent.TAKEOFF)
            self._wait_ready()
            self._arm_and_takeoff()
            self.emit("hover", seconds=cfg.hover_s)
            t_h = self.clock()
            self._wait("hover", lambda: self.clock() - t_h >= cfg.hover_s, cfg.hover_s + 10.0)
            self.pad.release()
            self.emit("session", released=True, intent="takeoff")
        else:
            self._take_over_in_flight()
        self._reserve(Intent.LANDING)
        self._wait_ready(landing=True)
        self._land_t0 = self.clock()
        self.emit("landing_start", mode=cfg.fly_mode.value)
        if cfg.fly_mode is FlyMode.OWN:
            self._land_own()
        else:
            self._land_autopilot()
        self.pad.release()
        self.emit("session", released=True, intent="landing")
        return Outcome.LANDED

    def run(self) -> int:
        threads: list[threading.Thread] = []
        try:
            try:
                self._setup()
            except Exception as exc:  # noqa: BLE001 - startup failures end the run with the reason
                self.outcome, self.outcome_reason = Outcome.ERROR, f"{type(exc).__name__}: {exc}"
                self.emit("error", message=self.outcome_reason)
                return 1
            for name, fn in (("camera", self._camera_loop), ("control", self._control_loop)):
                th = threading.Thread(target=fn, name=name, daemon=True)
                th.start()
                threads.append(th)
            try:
                self.outcome = self.run_mission()
                self.outcome_reason = "landed and disarmed" if self.outcome is Outcome.LANDED else "stopped"
            except MissionAbort as exc:
                self.outcome, self.outcome_reason = exc.outcome, exc.reason
                if self.pad is not None and self.pad.grant is not None and exc.outcome is not Outcome.LINK_LOST:
                    pass  # keep the session while the vehicle is still in the air under the autopilot's control
            except KeyboardInterrupt:
                self.outcome, self.outcome_reason = Outcome.STOPPED, "interrupted"
            if self.outcome is Outcome.DIVERT:
                return 3
            return 0 if self.outcome in (Outcome.LANDED, Outcome.STOPPED) else 1
        finally:
            self._stop.set()
            for th in threads:
                th.join(timeout=2.0)
            self.emit("result", outcome=(self.outcome or Outcome.ERROR).value, reason=self.outcome_reason,
                      divert=self.divert_target,
                      latency=self.latency.summary(self.cfg.speed), frames=self.frames, fixes=self.fixes,
                      vision_reasons=self.vision_reasons,
                      sent=dict(self.link.sent_counts) if self.link else {})
            self._close()

    def _close(self) -> None:
        for obj in (getattr(self, "source", None), getattr(self, "radar", None)):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001
                    pass
        if self.link is not None:
            self.link.close()
        if self.pad is not None:
            self.pad.close()
        if self._zenoh is not None:
            try:
                self._zenoh.close()
            except Exception:  # noqa: BLE001
                pass
