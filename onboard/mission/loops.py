"""The real-time part of ``tland onboard``: the camera thread and the control loop.

- camera thread: newest frame -> ``Perception.process`` with the attitude and height at exposure
  -> PoseMeasurement queued for the EKF; and, while the autopilot's precision landing flies, one
  LANDING_TARGET per fix at once (the autopilot does not use tland's EKF, so nothing of it may
  gate or delay what the autopilot's own estimator gets);
- IMU and attitude samples arrive from the MAVLink receive thread (``MavLink.add_imu_listener`` /
  ``add_attitude_listener``) and are queued for the EKF;
- control loop (``control_hz``, 50 Hz): IMU queue -> ``Ekf.predict_imu``; radar ->
  ``update_radar``; measurements -> ``update_vision``; every ``setpoint_hz`` (and at once after a
  fused fix): the pad gate, ``Guidance.step``, the safety limits (:mod:`onboard.mission.safety`)
  and one SET_POSITION_TARGET_LOCAL_NED while tland flies; VehicleState on Zenoh (5 Hz), phase
  hints to the pad (1 Hz), the status line (1 Hz wall).

Setpoints are sent only while ``_stream_setpoints`` is set by the mission: never while the
autopilot flies its own takeoff (a setpoint ends ArduCopter's GUIDED takeoff), never in mission
``none``. The watchdog here records, and the mission acts on, an estimate that has been unhealthy
or blind for ``max_blind_s`` while tland flies.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from onboard.estimate.ekf_math import rot_2d, wrap_pi
from onboard.guidance.acceleration import AccelerationConfig, horizontal_acceleration
from onboard.link.errors import LinkError
from onboard.link.mavlink import LinkState
from onboard.link.modes import Autopilot
from onboard.mission.safety import limit_climb
from onboard.mission.status import status_line

RADAR_MAX_AGE_S = 0.5
GROUND_CONTACT_ABOVE_M = 0.2
"""The autopilot's ON_GROUND ends a landing within this of the guidance's ground height by the radar
(0.35 m with the default 0.15 m), or when the radar's last return before it fell silent was."""
BLIND_WARNING_S = 5.0
AUTOPILOT_VELOCITY_MAX_AGE_S = 0.3  # LOCAL_POSITION_NED older than this is not compared with tland's velocity
MAV_CMD_SET_EKF_SOURCE_SET = 42007  # ardupilotmega.xml (not in the common dialect); param1 = set 1..3
EXTNAV_SOURCE_SET = 2
"""The ArduPilot EKF source set whose horizontal position is ExternalNav (EK3_SRC2_*)."""
PX4_MPC_XY_P = 0.95
"""PX4's horizontal position gain (MPC_XY_P, its v1.15 default): velocity setpoint per metre of offset."""
TARGET_LEAD_MAX_M = 0.6
TARGET_LEAD_RANGE_M = 1.5
TARGET_LEAD_MIN_HEIGHT_M = 0.4
TARGET_GAIN = 1.6
TARGET_GAIN_FULL_BELOW_M = 3.0
TARGET_GAIN_NONE_ABOVE_M = 4.0
EXTNAV_AFTER_FIXES = 10
"""Vision positions sent (~1 s at the camera rate) before tland asks for that source set."""
VISION_TILT_VAR_RAD2 = 0.02 ** 2


def value_at(hist: deque, t: float):
    """The value at time ``t`` of a time-ordered history of (time, value) samples, interpolated
    between the two around it; the newest (oldest) value for a ``t`` after (before) them all;
    None when it is empty. Values may be floats or numpy arrays."""
    snap = tuple(hist)  # one C-level copy: another thread appends concurrently
    if not snap:
        return None
    if t >= snap[-1][0]:
        return snap[-1][1]
    if t <= snap[0][0]:
        return snap[0][1]
    i = next(k for k in range(len(snap) - 1, 0, -1) if snap[k - 1][0] <= t)
    (t0, v0), (t1, v1) = snap[i - 1], snap[i]
    return v0 + (v1 - v0) * ((t - t0) / (t1 - t0)) if t1 > t0 else v1


def target_gain(pad_from_vehicle_m: np.ndarray, height_m: float) -> float:
    """PX4: how many times the pad's offset from the vehicle the LANDING_TARGET is placed at.

    AUTO.PRECLAND flies to the target on PX4's own position loop, ``MPC_XY_P`` (0.95/s) through its
    jerk-limited smoothing, on EKF2's velocity. On PX4 SIH that velocity ran 0.1 m/s off (rms) with
    bursts of 0.25 m/s for about a second, faster than the loop takes them out: the vehicle was 10-16
    cm off the pad when the plate left the view (0.45-0.55 m up at that offset), then descended
    blind on EKF2 for the last half metre. A target TARGET_GAIN times as far gives PX4's loop that
    gain times its own near the pad, and where PX4 settles does not change (it is over the pad when
    the offset is zero, whatever the gain; the lead, :meth:`RealtimeLoops._target_lead`, still takes
    out ``b / MPC_XY_P``). PX4 v1.15.4 SIH, calm, from the pad, touchdown against its ground truth:
    gain 1 (before) 39.7 cm in a fresh-clone run, 12.4, 11.9 and 1.9 cm (with EKF2_GPS_DELAY 0,
    which left EKF2's velocity error as it was), 4.6-61.5 cm (median ~10) in ten earlier flights;
    gain 1.6: 3.2, 8.7, 7.4, 7.6, 18.8, 7.4, 32.9, 8.8 cm, and 4.5, 9.0, 5.8, 6.7 cm with the target
    also carried on through the blind end (not kept) - ten of twelve within 9 cm, median 7.5, the
    two misses EKF2's error swinging to 0.3 m/s in the last 0.4 m, blind; gain 2.0: 15.5, 3.2, 3.9,
    42.0 cm, and 2.2, 1.3, 8.8, 26.9 cm with the crawl off (MPC_LAND_ALT3 0): it overshot when
    EKF2's error reversed while the doubled target still pushed. Full gain below
    TARGET_GAIN_FULL_BELOW_M, ramped to none at TARGET_GAIN_NONE_ABOVE_M, and only within
    TARGET_LEAD_RANGE_M of the pad (the approach from afar stays PX4's own)."""
    if not float(np.hypot(*np.asarray(pad_from_vehicle_m, dtype=float)[:2])) < TARGET_LEAD_RANGE_M:
        return 1.0
    span = TARGET_GAIN_NONE_ABOVE_M - TARGET_GAIN_FULL_BELOW_M
    w = min(1.0, max(0.0, (TARGET_GAIN_NONE_ABOVE_M - float(height_m)) / span))
    return 1.0 + (TARGET_GAIN - 1.0) * w


def attitude_at(hist: deque, t: float) -> tuple[float, float, float] | None:
    """Roll, pitch, yaw (local) of the attitude sample nearest to t (50 Hz: within 10 ms)."""
    snap = tuple(hist)  # one C-level copy: the receive thread appends concurrently
    if not snap:
        return None
    best = min(snap, key=lambda a: abs(a[0] - t))
    return best[1], best[2], best[3]


class RealtimeLoops:
    """Mixed into :class:`onboard.mission.app.OnboardApp`; the state it uses is set up there."""

    # ------------------------------------------------------------------ inputs
    def _on_imu(self, imu) -> None:
        self._imu_q.append(imu)
        self.imu_noise.add(imu)

    def _on_attitude(self, a) -> None:
        self._att_hist.append((a.t_s, a.roll_rad, a.pitch_rad, a.yaw_rad))

    def _height_sample(self) -> tuple[float, float] | None:
        """(time, the radar's tilt-corrected height) of the newest sample, None when it is not
        fresh (older than 0.5 s)."""
        now = self.clock()
        if self.radar is None:
            tel = self.link.telemetry()
            d, att = tel.distance, tel.attitude
            if d is None or not d.valid or now - d.t_s > RADAR_MAX_AGE_S:
                return None
            tilt = math.cos(att.roll_rad) * math.cos(att.pitch_rad) if att is not None else 1.0
            return d.t_s, d.distance_m * tilt
        if now - self._radar_t > RADAR_MAX_AGE_S or self._radar_h is None:
            return None
        return self._radar_t, self._radar_h

    def _height(self) -> float | None:
        """The radar's tilt-corrected height, None when it is not fresh (older than 0.5 s)."""
        s = self._height_sample()
        return None if s is None else s[1]

    def _height_at(self, t: float) -> float | None:
        """The height at time ``t`` (a frame's exposure), interpolated between the samples around
        it; the newest sample for a ``t`` after it. None when the radar is not fresh. A frame
        processed late is paired with the height it was taken at, not the one when it is read: on
        a loaded machine at a 2x speed-up, frames taken just after lift-off had been paired with a
        height 4x theirs and refused ("ArUco marker is 43 cm, not 10 cm")."""
        newest = self._height_sample()
        if newest is None:
            return None
        hist = self._height_hist
        if not hist or newest[0] > hist[-1][0]:
            hist.append(newest)
        return value_at(hist, t)

    def _on_message(self, msg) -> None:
        """On the receive thread: keep the autopilot's local positions for LANDING_TARGET."""
        if msg.get_type() == "LOCAL_POSITION_NED":
            lp = self.link.telemetry().local_position
            if lp is not None and (not self._lp_hist or lp.t_s > self._lp_hist[-1][0]):
                self._lp_hist.append((lp.t_s, np.array(lp.position_ned_m, dtype=float)))

    # ------------------------------------------------------------------ camera thread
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
            self._last_frame_t = self.clock()
            att = attitude_at(self._att_hist, frame.t_capture_s)
            h = self._height_at(frame.t_capture_s)
            if att is None or h is None:
                self._count_reason("no attitude or height yet")
                continue
            res = self.perception.process(frame.image, frame.t_capture_s, max(h, 0.05), att[0], att[1],
                                          frame_index=frame.index)
            if res.measurement is None:
                self._count_reason((res.reason or "no fix").split(":")[0][:60])
                continue
            self.fixes += 1
            self.latency.frame_to_measurement_s.append(self.clock() - frame.t_capture_s)
            if self.cfg.log_fixes:
                m = res.measurement
                self.emit("fix", t_exposure_ap_s=round(self.link.timesync.to_autopilot_s(frame.t_capture_s), 4),
                          frame=frame.index, method=m.method.value, position_m=[round(float(v), 4) for v in m.position_m],
                          yaw_rad=round(float(m.yaw_rad), 4), std_m=round(float(np.sqrt(np.trace(m.cov[:2, :2]) / 2)), 4),
                          roll_rad=round(att[0], 4), pitch_rad=round(att[1], 4), height_m=round(h, 3))
            if self._precland_active:
                self._send_landing_target(frame.t_capture_s, res.measurement, att)
            self._meas_q.append((frame.t_capture_s, res.measurement, att))
            self._wake.set()  # the control loop fuses and acts on it now

    def _count_reason(self, key: str) -> None:
        self.vision_reasons[key] = self.vision_reasons.get(key, 0) + 1

    def _send_landing_target(self, t_cap: float, meas, att) -> None:
        """The pad's centre relative to the vehicle, as each autopilot takes it: ArduPilot in
        MAV_FRAME_BODY_FRD, PX4 in its LOCAL_NED frame (vehicle position + rotated offset)."""
        from onboard.estimate.ekf_math import c_n_b

        link = self.link
        if link.state is not LinkState.OK:
            return
        p = np.asarray(meas.position_m, dtype=float)  # vehicle in the pad frame P
        try:
            if link.autopilot is Autopilot.ARDUPILOT:
                C_P_b = c_n_b(att[0], att[1], meas.yaw_rad)
                link.send_landing_target(t_exposure_s=t_cap, target_rel_body_frd_m=C_P_b.T @ (-p))
            else:
                # where PX4 had the vehicle when the frame was exposed: PX4 takes the target's
                # position in its local frame as it is, so the vehicle's position read when the
                # fix is sent (50-150 ms later) would move the target with the vehicle's own motion
                # and feed it back (measured on PX4 SIH: AUTO.PRECLAND swung +-0.3 m at a 5 s period
                # and landed 32 cm off)
                vehicle = value_at(self._lp_hist, t_cap)
                if vehicle is None:
                    self._count_reason("no LOCAL_POSITION_NED for LANDING_TARGET")
                    return
                off = att[2] - meas.yaw_rad
                c, s = math.cos(off), math.sin(off)
                C_L_P = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                rel = C_L_P @ (-p)  # the pad from the vehicle, in PX4's local frame
                height = float(-p[2])
                target = vehicle + rel
                target[:2] = (vehicle[:2] + target_gain(rel[:2], height) * rel[:2]
                              - self._target_lead(-rel[:2], height, C_L_P[:2, :2]))
                link.send_landing_target(t_exposure_s=t_cap, target_local_ned_m=target,
                                         vehicle_local_ned_m=vehicle)
        except LinkError as exc:
            self._count_reason(f"LANDING_TARGET not sent: {exc}"[:60])
            return
        self.latency.frame_to_landing_target_s.append(self.clock() - t_cap)

    def _target_lead(self, offset_local_m: np.ndarray, height_m: float, C_L_P: np.ndarray) -> np.ndarray:
        """PX4: how far to move the LANDING_TARGET sent in its local frame so that PX4 ends up over
        the pad. PX4 holds a target on its own velocity estimate; where that is off by ``b`` (SIH:
        0.1-0.3 m/s for seconds) its position loop settles where ``MPC_XY_P * (target - x) = b``,
        ``b / MPC_XY_P`` (~0.3 m) off the target, and below ~1 m it lands there. tland's EKF
        measures ``b`` (:meth:`Guidance.autopilot_velocity_error`), so the target moves by
        ``b / MPC_XY_P`` at once. The integral of the vehicle's offset from the pad that did this
        before (0.5/s) wound up while PX4's jerk-limited descent was still converging and carried the
        vehicle past the pad once the plate left the view (PX4 SIH calm, 5 m: 11.3 and 61.5 cm with
        it, 19-21 cm with both, 5.6 and 9.4 cm with the feed-forward alone). At most
        TARGET_LEAD_MAX_M, and only within TARGET_LEAD_RANGE_M of the pad. Below
        TARGET_LEAD_MIN_HEIGHT_M the last lead is held, not measured again (the gear touching, the
        vehicle cannot follow it) nor dropped: dropped, the target jumped back by b / MPC_XY_P as the
        vehicle landed and it flew towards it (sim-fc-px4 with SIH's velocity error: centred within
        1.5 cm at 0.29 m, touched down 8.3 cm off)."""
        e = np.asarray(offset_local_m, dtype=float)
        if not float(np.hypot(*e)) < TARGET_LEAD_RANGE_M:
            self._lead_held = None
            return np.zeros(2)
        if not height_m > TARGET_LEAD_MIN_HEIGHT_M:
            return np.zeros(2) if self._lead_held is None else self._lead_held.copy()
        b_local = C_L_P @ self.guidance.autopilot_velocity_error(self.clock())
        lead = -b_local / PX4_MPC_XY_P
        n = float(np.hypot(*lead))
        lead = lead if n <= TARGET_LEAD_MAX_M else lead * (TARGET_LEAD_MAX_M / n)
        self._lead_held = lead
        return lead.copy()

    _lead_held: np.ndarray | None = None
    """The last LANDING_TARGET lead measured above TARGET_LEAD_MIN_HEIGHT_M (:meth:`_target_lead`)."""

    # ------------------------------------------------------------------ external navigation
    _vision_sent = 0
    _extnav_asked = False

    def _send_vision_position(self, t: float, t_cap: float, meas, att) -> None:
        """One VISION_POSITION_ESTIMATE per fused fix (``--vision-position``): the autopilot's
        estimator runs on it where GNSS is denied or wrong (onboard/README.md, GNSS-denied set-up).

        Frame: north-east-down centred on the pad, so that it agrees with the autopilot's compass
        heading (ArduPilot's MAVLink visual odometry applies no yaw alignment of its own):
        ``p_N = R_z(off) p_P`` with ``off = yaw_local - yaw_P``, the heading offset the guidance
        uses (autopilot yaw at exposure minus tland's filtered pad-relative yaw). Covariance: the
        fix's [x, y, z, yaw] rotated the same way; roll and pitch are the autopilot's own.
        Time: the exposure on the autopilot's clock. On ArduPilot, once :data:`EXTNAV_AFTER_FIXES`
        fixes have gone out, tland asks once for EKF source set :data:`EXTNAV_SOURCE_SET`
        (MAV_CMD_SET_EKF_SOURCE_SET), whose horizontal position is ExternalNav: the EKF then resets
        its position to tland's and no longer depends on GNSS.
        """
        link = self.link
        if link.state is not LinkState.OK:
            return
        est = self.ekf.output(t)
        yaw_p = est.yaw_rad if est.initialised else meas.yaw_rad
        off = math.remainder(att[2] - yaw_p, 2 * math.pi)
        c, s = math.cos(off), math.sin(off)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        p_n = R @ np.asarray(meas.position_m, dtype=float)
        cov = np.zeros((6, 6))
        cov[:3, :3] = R @ np.asarray(meas.cov, dtype=float)[:3, :3] @ R.T
        cov[3, 3] = cov[4, 4] = VISION_TILT_VAR_RAD2
        cov[5, 5] = float(meas.cov[3, 3])
        try:
            link.send_vision_position(t_exposure_s=t_cap, position_m=p_n, roll_rad=att[0], pitch_rad=att[1],
                                      yaw_rad=math.remainder(meas.yaw_rad + off, 2 * math.pi), cov6=cov)
        except LinkError as exc:
            self._count_reason(f"VISION_POSITION_ESTIMATE not sent: {exc}"[:60])
            return
        self._vision_sent += 1
        if (link.autopilot is Autopilot.ARDUPILOT and not self._extnav_asked
                and self._vision_sent >= EXTNAV_AFTER_FIXES):
            self._extnav_asked = True
            threading.Thread(target=self._ask_extnav_source, name="extnav-source", daemon=True).start()

    def _ask_extnav_source(self) -> None:
        what = f"EKF source set {EXTNAV_SOURCE_SET} (ExternalNav)"
        try:
            self.link.command(MAV_CMD_SET_EKF_SOURCE_SET, [float(EXTNAV_SOURCE_SET)])
            self.emit("command", command=what, result="accepted", after_fixes=self._vision_sent)
        except LinkError as exc:
            self.emit("command", command=what, result="failed", detail=str(exc))

    # ------------------------------------------------------------------ control
    def _fuse(self, t: float):
        """Everything measured since the last step into the EKF; returns the newest fix."""
        while self._imu_q:
            imu = self._imu_q.popleft()
            att = attitude_at(self._att_hist, imu.t_s)
            if att is not None:
                self.ekf.predict_imu(imu.t_s, imu.accel_b_mps2, imu.gyro_b_rps, att[0], att[1])
        if self.radar is not None:
            try:
                for r in self.radar.poll():
                    if r.valid:
                        self._radar_h, self._radar_t = r.height_m, r.t_s
                        self._height_hist.append((r.t_s, r.height_m))
                        self.ekf.update_radar(r.t_s, r.height_m)
            except LinkError as exc:
                self.emit("radar_error", message=str(exc))
        else:
            d = self.link.telemetry().distance
            if d is not None and d.valid and d.t_s > self._radar_t:
                h = self._height()
                if h is not None:
                    self._radar_h, self._radar_t = h, d.t_s
                    if not self._height_hist or d.t_s > self._height_hist[-1][0]:
                        self._height_hist.append((d.t_s, h))
                    self.ekf.update_radar(d.t_s, h)
        new_fix = None
        while self._meas_q:
            t_cap, meas, att = self._meas_q.popleft()
            inn = self.ekf.update_vision(meas)
            if inn.accepted:
                self._pending_fix_t.append(t_cap)
                if self.cfg.vision_position:
                    self._send_vision_position(t, t_cap, meas, att)
            new_fix = (t_cap, meas, att)
        return new_fix

    def _control_step(self, t: float, send_setpoint: bool) -> None:
        link = self.link
        new_fix = self._fuse(t)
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
        lp = tel.local_position
        v_ap = lp.velocity_ned_mps if lp is not None and abs(t - lp.t_s) < AUTOPILOT_VELOCITY_MAX_AGE_S else None
        height = self._height()
        with self._guidance_lock:
            out = self.guidance.step(t, est, height, pad_ready=pad_ready, session_ok=session_ok,
                                     yaw_local_rad=yaw_local, autopilot_velocity_local_mps=v_ap)
        self._record_transitions()
        self._phase_name = out.phase.value
        if not self._flying_own:
            self._phase_name = "precland" if self._precland_active else "hold"
        self._last_out = out
        self._watch_estimate(t, est, out)
        self._check_ground_contact(tel, out)
        if link.state is not LinkState.OK or not self._stream_setpoints:
            return
        if self._ground_contact_t is not None:
            # on the ground by the autopilot's land detector: keep pressing down until disarmed
            link.send_velocity_ned((0.0, 0.0, 0.3), yaw_rate_rps=0.0)
        else:
            v, why = limit_climb(out.velocity_sp_local_ned_mps, radar_height_m=height, ceiling_m=self._ceiling_m)
            if why.split(":")[0].split(" (")[0] != self._safety_note.split(":")[0].split(" (")[0]:
                self._safety_note = why
                if why:
                    self.emit("safety", limit=why, phase=out.phase.value, height_m=height)
            self._send_setpoint(t, v, out, est, yaw_local)
        t_sent = self.clock()
        self.latency.setpoint_times_s.append(t_sent)
        for t_cap in self._pending_fix_t:
            self.latency.frame_to_setpoint_s.append(t_sent - t_cap)
        self._pending_fix_t.clear()

    def _send_setpoint(self, t: float, v_local: np.ndarray, out, est, yaw_local: float | None) -> None:
        """The guidance's command to the autopilot: a velocity setpoint, or on PX4
        (``OnboardConfig.horizontal_control``, below ``AccelerationConfig.max_height_m``) the
        horizontal axes as an acceleration from tland's velocity loop
        (:mod:`onboard.guidance.acceleration`) while the estimate is good enough to fly on
        (:meth:`Guidance.steers`), or held at its recent mean for a short blind end of the
        touchdown (``coast_after_s`` to ``coast_s``); otherwise, and on the ground, PX4's velocity
        loop flies it."""
        from onboard.guidance import GuidancePhase

        c = self._accel_cfg
        how = "velocity"
        if (self._accel_xy and yaw_local is not None and est.initialised and est.height_m < c.max_height_m
                and out.phase not in (GuidancePhase.IDLE, GuidancePhase.LANDED)):
            if out.phase is GuidancePhase.TOUCHDOWN and c.coast_after_s < est.blind_s <= c.coast_s:
                how = "coast"
            elif self.guidance.steers(est):
                how = "acceleration"
        if how != self._horizontal_sent:
            if self._accel_xy:
                self.emit("horizontal_control", setpoint=how, phase=out.phase.value,
                          blind_s=round(float(est.blind_s), 2) if est.initialised else None)
            self._horizontal_sent = how
        dt, self._accel_t = (0.0 if self._accel_t is None else max(t - self._accel_t, 0.0)), t
        if how == "velocity":
            self._accel_mean = np.zeros(2)
            self.link.send_velocity_ned(v_local, yaw_rad=out.yaw_sp_rad, yaw_rate_rps=out.yaw_rate_sp_rps)
            return
        if how == "coast":
            a_pad = self._accel_mean.copy()
        else:
            a_pad = horizontal_acceleration(out.velocity_sp_pad_mps, out.velocity_ff_pad_mps, est.velocity_mps, c)
            self._accel_mean = self._accel_mean + (1.0 - math.exp(-dt / c.hold_tau_s)) * (a_pad - self._accel_mean)
        a_local = rot_2d(wrap_pi(yaw_local - est.yaw_rad)) @ a_pad
        self.link.send_acceleration_ne(a_local, float(v_local[2]), yaw_rad=out.yaw_sp_rad)

    _accel_xy = False
    """The horizontal axes go as acceleration setpoints (decided once the autopilot is known)."""
    _accel_cfg = AccelerationConfig()
    _horizontal_sent = ""
    _accel_t: float | None = None
    _accel_mean = np.zeros(2)
    """The acceleration setpoints' recent mean (pad frame), held in a coast."""

    def _record_transitions(self) -> None:
        for tr in self.guidance.transitions[len(self.transitions):]:
            rec = {"n": len(self.transitions) + 1, "t_s": round(tr.t_s, 3), "from": tr.from_phase.value,
                   "to": tr.to_phase.value, "reason": tr.reason}
            self.transitions.append(rec)
            self.emit("phase", **{k: v for k, v in rec.items() if k != "n"})

    def _watch_estimate(self, t: float, est, out) -> None:
        """While tland flies the vehicle: warn when the estimate has been blind for a few seconds,
        and record (for the mission to act on) when it has been unhealthy or blind too long."""
        from onboard.guidance import GuidancePhase

        flying = (self._stream_setpoints and self._flying_own and self._ground_contact_t is None
                  and out.phase not in (GuidancePhase.IDLE, GuidancePhase.LANDED))
        bad = (not est.initialised) or (not est.healthy) or est.blind_s > BLIND_WARNING_S
        if not flying or not bad:
            self._bad_estimate_since = None
            self._blind_warned = False
            return
        if self._bad_estimate_since is None:
            self._bad_estimate_since = t
        dur = t - self._bad_estimate_since
        why = ("no estimate yet" if not est.initialised else
               f"estimate unhealthy, blind for {est.blind_s:.1f} s" if not est.healthy else
               f"blind for {est.blind_s:.1f} s")
        last_frame = self._last_frame_t
        frames = "no camera frames" if last_frame is None or t - last_frame > 2.0 else f"{self.frames} frames, {self.fixes} fixes"
        if dur >= BLIND_WARNING_S and not self._blind_warned:
            self._blind_warned = True
            self.emit("warning", message=f"waiting for a healthy estimate: {why} ({frames})", phase=out.phase.value)
        if dur >= self.cfg.max_blind_s and self._safety_abort is None:
            self._safety_abort = f"{why} for {dur:.0f} s in {out.phase.value} ({frames})"

    def _check_ground_contact(self, tel, out) -> None:
        """The autopilot's land detector (EXTENDED_SYS_STATE ON_GROUND) ends a landing that the vision
        can no longer see: below ~0.5 m the plate overfills the view and the EKF coasts, so the
        guidance's own land detection may come late or not at all."""
        from onboard.guidance import GuidancePhase
        from onboard.link.mavlink import LandedState

        if not self._landing or self._ground_contact_t is not None:
            return
        h = self._height()
        low_m = self.guidance.config.ground_height_m + GROUND_CONTACT_ABOVE_M
        # a radar with no return now whose last one was this low fell silent under its minimum range
        # (at most 0.3 m: onboard/README.md's RNGFND1_MIN); one that fell silent higher up proves nothing
        low = h < low_m if h is not None else self._radar_h is not None and self._radar_h < low_m
        if (tel.landed is LandedState.ON_GROUND and low and out.phase in (
                GuidancePhase.TOUCHDOWN, GuidancePhase.HOLD, GuidancePhase.CLIMB, GuidancePhase.REFINE, GuidancePhase.LANDED)):
            self._ground_contact_t = self.clock()
            self.emit("ground_contact", phase=out.phase.value, height_m=h, last_radar_height_m=self._radar_h,
                      source="autopilot land detector")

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

    # ------------------------------------------------------------------ outputs besides MAVLink
    def _vehicle_phase(self):
        from protocol.messages import VehiclePhase

        out = self._last_out
        phase = out.vehicle_phase if out is not None else VehiclePhase.IDLE
        if not self._flying_own:  # the autopilot's precision landing flies
            phase = VehiclePhase.APPROACH if self._precland_active else VehiclePhase.HOLD
        return phase

    def _publish_state(self, t: float) -> None:
        from protocol.messages import VehicleState

        est = self.ekf.output(t)
        out = self._last_out
        g = self.pad.grant if self.pad is not None else None
        pos = est.position_m if est.initialised else None
        try:
            msg = VehicleState(vehicle_id=self.cfg.vehicle_id, stamp_s=time.time(), phase=self._vehicle_phase(),
                               pad_id=self.cfg.pad_id, session_id=g.session_id if g else None,
                               x_m=float(pos[0]) if pos is not None else None, y_m=float(pos[1]) if pos is not None else None,
                               z_m=float(pos[2]) if pos is not None else None,
                               yaw_rad=float(est.yaw_rad) if est.initialised else None, height_m=self._height(),
                               estimate_healthy=bool(est.healthy), blind_s=min(float(est.blind_s), 1e6),
                               reason=(out.reason if out is not None else None) or None)
            # signed by this vehicle: the pad shows only the session holder's own state
            self._state_pub.put(self.pad.credentials.signer.sign_message(msg, self._state_key))
        except Exception as exc:  # noqa: BLE001 - a dashboard problem must not stop the flight
            self.emit("state_publish_error", message=str(exc))

    def _phase_hint(self) -> None:
        if self._last_out is not None and self.pad is not None:
            self.pad.tick()
            self.pad.send_phase(self._vehicle_phase(), self._height())

    def _print_status(self, t: float) -> None:
        from onboard.link.modes import mode_name

        tel = self.link.telemetry()
        st, age = self.pad.status() if self.pad is not None else (None, None)
        ap = tel.autopilot
        line = status_line(t_s=t, phase=self._phase_name, height_m=self._height(), est=self.ekf.output(t),
                           pad_state=f"{st.state.value}/{age:.1f}s" if st is not None else "none",
                           session="ok" if self.pad is not None and self.pad.session_ok().ok else "none",
                           link_state=self.link.state.value, fc_mode=mode_name(ap, tel.mode) if ap else "?",
                           armed=tel.armed, fixes=self.fixes, frames=self.frames,
                           compensation_mps=tuple(self.guidance.compensation_xy()) if self._flying_own else None)
        self.err.write(line + "\n")
        self.err.flush()
