"""The mission sequence of ``tland onboard``: reserve, wait for the pad, arm, take off, land, exit.

Missions (``OnboardConfig.mission``; the default ``none`` arms and moves nothing)::

    takeoff-land   reserve for takeoff -> wait READY -> wait until the autopilot is armable -> arm ->
                   the autopilot's own lift-off to liftoff_height_m (no setpoints meanwhile) -> tland
                   climbs to takeoff_height_m -> hover hover_s -> release -> reserve for landing ->
                   wait READY -> land -> disarm once the autopilot's land detector agrees -> release
    land           (arriving: airborne and armed) wait for a radar height, hold at it, switch to
                   OFFBOARD/GUIDED -> reserve for landing -> wait READY -> land -> disarm -> release
    none           estimate and publish only

Flying modes: ``own`` = tland's guidance through PX4 OFFBOARD / ArduPilot GUIDED velocity
setpoints; ``autopilot`` = takeoff as ``own``, then the autopilot's own precision landing (PX4
AUTO.PRECLAND / ArduPilot LAND with PLND_*) fed with LANDING_TARGET. In both, the approach is armed
only with a granted session and a fresh READY status; when either goes away the guidance holds
(own) or the autopilot is put in hold (autopilot mode) - never a blind descent.

When the pad cannot take the landing, ``on_pad_lost`` decides: ``hold`` waits over the pad (never
descending below the hold height) until it is ready or ``ready_timeout_s`` runs out; ``divert``
waits ``divert_after_s`` and asks the fleet registry for the nearest ready pad nobody holds
(:func:`onboard.pad.divert.choose_divert_pad`), climbs back to the mission height, releases its
session and hands over to the mission with the new pad (outcome ``divert``).

Every wait has a timeout and ends in a stated outcome. When the mission ends any other way than
landed and disarmed - Ctrl-C, SIGTERM, an error, a failsafe, an estimate blind for ``max_blind_s`` -
while tland had commanded the vehicle, ``on_exit`` is carried out (hold, land, or nothing; on the
ground: disarm) and the pad session is released. Not when the autopilot has already taken control
itself (it left OFFBOARD/GUIDED: its failsafe or the pilot flies) or the link is gone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from onboard.link.errors import CommandRejectedError, CommandTimeoutError, LinkError, LinkLostError
from onboard.link.mavlink import LandedState, LinkState
from onboard.link.modes import Autopilot, FlightMode, mode_name
from onboard.mission.config import ExitAction, FlyMode, Mission, MissionAbort, Outcome, PadLostPolicy

ESTIMATE_STILL_MPS = 0.25
"""A standing vehicle whose autopilot estimates it faster than this is not taken off. A settled
estimator at rest reads a few cm/s; PX4 v1.15 SIH kept wandering at 0.1-0.5 m/s on the ground."""
ESTIMATE_STILL_S = 3.0


class MissionSequence:
    """Mixed into :class:`onboard.mission.app.OnboardApp`; the state it uses is set up there."""

    # ------------------------------------------------------------------ helpers
    def _describe_vehicle(self) -> str:
        tel = self.link.telemetry()
        h = self._height()
        ap = tel.autopilot
        return (f"height {'%.2f m' % h if h is not None else 'unknown'}, mode "
                f"{mode_name(ap, tel.mode) if ap else '?'}, {'armed' if tel.armed else 'disarmed'}, "
                f"landed state {tel.landed.name}, link {self.link.state.value}")

    def _wait(self, what: str, cond: Callable[[], bool], timeout_s: float, *, wall: bool = False,
              last: Callable[[], str] | None = None, outcome: Outcome = Outcome.ERROR) -> None:
        """Poll ``cond`` until true; on timeout raise saying what was awaited and the last state seen."""
        now = time.monotonic if wall else self.clock
        t_end = now() + timeout_s
        while not cond():
            self._check()
            if now() > t_end:
                seen = last() if last is not None else self._describe_vehicle()
                raise MissionAbort(outcome, f"waited {timeout_s:g} s for {what}; last: {seen}")
            time.sleep(0.02)

    def _command(self, what: str, fn: Callable[[], None], retries: int = 3) -> None:
        for attempt in range(retries):
            self._check()
            try:
                fn()
                self._commanded = True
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

    def _check(self) -> None:
        """Called by every wait: stop requests, link health, the autopilot leaving OFFBOARD, the
        estimate watchdog."""
        link = self.link
        if self._stop.is_set():
            raise MissionAbort(Outcome.STOPPED, f"stopped ({self._stop_reason})")
        for ev in link.drain_events():
            self.emit("fc_event", kind=ev.kind, message=ev.message)
        if link.state is LinkState.LOST:
            if not self._lost_since:
                self._lost_since = self.clock()
                self.emit("link", state="lost", reason="no heartbeat from the flight controller; its failsafe flies now")
            elif self.clock() - self._lost_since > self.cfg.link_lost_giveup_s:
                raise MissionAbort(Outcome.LINK_LOST, f"flight controller link lost for > {self.cfg.link_lost_giveup_s:g} s")
        elif self._lost_since:
            self._lost_since = None
            self.emit("link", state="restored", mode=mode_name(link.autopilot, link.telemetry().mode))
        if self._expect_offboard and link.state is LinkState.OK:
            tel = link.telemetry()
            if tel.mode is not FlightMode.OFFBOARD and tel.heartbeat_t_s is not None and tel.heartbeat_t_s > self._offboard_since:
                raise MissionAbort(Outcome.HANDOVER, f"the autopilot left {mode_name(link.autopilot, FlightMode.OFFBOARD)} "
                                                     f"(now {mode_name(link.autopilot, tel.mode)}): its failsafe has control")
        if self._safety_abort is not None:
            raise MissionAbort(Outcome.FAILSAFE, self._safety_abort)

    # ------------------------------------------------------------------ the pad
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
            self._check()
            if time.monotonic() - t0 > self.cfg.ready_timeout_s:
                raise MissionAbort(Outcome.REFUSED, f"pad not READY within {self.cfg.ready_timeout_s:g} s: {g.reason}")
            time.sleep(0.1)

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
                                   vehicle_id=self.cfg.vehicle_id, config=DivertConfig(radius_m=self.cfg.divert_radius_m),
                                   trust=self.pad.credentials.trust)
        if choice.pad is None:
            self.emit("divert", ok=False, why=why, reason=f"{choice.reason}: holding over {self.cfg.pad_id}")
            return
        target = choice.pad
        tsite = target.info.site
        self.divert_target = {"pad_id": target.pad_id, "name": target.info.name, "lat_deg": tsite.lat_deg,
                              "lon_deg": tsite.lon_deg, "alt_m": tsite.alt_m, "distance_m": target.distance_m}
        self.emit("divert", ok=True, why=why, **self.divert_target,
                  alternatives=[p.pad_id for p in choice.alternatives])
        tel = self.link.telemetry()
        if tel.armed and self._flying_own:
            # Back up to the mission height over this pad (never above the ceiling) before the
            # mission flies the leg.
            h = min(self.cfg.takeoff_height_m, self._ceiling_m)
            with self._guidance_lock:
                self.guidance.hold_at(h)
            self._wait(f"climb to {h:g} m before diverting", lambda: (self._height() or 0.0) >= h - 0.5, h * 4 + 30.0)
        elif tel.armed:
            self._precland_active = False
            self._command(f"mode {mode_name(self.link.autopilot, FlightMode.HOLD)}",
                          lambda: self.link.set_mode(FlightMode.HOLD))
        if self.pad.grant is not None:
            self.pad.release()
            self.emit("session", released=True, intent="landing")
        d = f"{target.distance_m:.0f} m away" if target.distance_m is not None else "distance unknown"
        raise MissionAbort(Outcome.DIVERT, f"diverting to pad {target.pad_id} ({d}, {tsite.lat_deg:.6f}, "
                                           f"{tsite.lon_deg:.6f}): {why}")

    # ------------------------------------------------------------------ flying
    def _phase(self):
        return self.guidance.phase

    def _wait_armable(self) -> None:
        try:
            self.link.wait_armable(timeout_s=self.cfg.armable_timeout_s)
        except LinkError as exc:
            raise MissionAbort(Outcome.REFUSED, f"the autopilot is not ready to arm: {exc}") from exc
        self.emit("armable")
        self.imu_noise.start()
        try:
            self._wait_estimate_still()
        finally:
            self._apply_imu_noise(self.imu_noise.stop())

    def _apply_imu_noise(self, measured: dict | None) -> None:
        """The EKF's accelerometer noise: the larger of its configured value and what the IMU showed
        standing on the pad (:mod:`onboard.estimate.imu_noise`), said as an ``imu_noise`` event."""
        if measured is None:
            return
        c = self.ekf.config
        density = measured["density_mps2_per_sqrt_hz"]
        raised = density > c.accel_noise_mps2_per_sqrt_hz
        if raised:
            self.ekf.config = c.replace(accel_noise_mps2_per_sqrt_hz=density)
        self.emit("imu_noise", samples=measured["samples"], rate_hz=round(measured["rate_hz"], 1),
                  std_mps2=[round(v, 4) for v in measured["std_mps2"]], density_mps2_per_sqrt_hz=round(density, 4),
                  configured_mps2_per_sqrt_hz=c.accel_noise_mps2_per_sqrt_hz, raised=raised)

    def _wait_estimate_still(self) -> None:
        """Before a takeoff from the pad: the autopilot's own velocity estimate (LOCAL_POSITION_NED)
        says the standing vehicle stands (below ``ESTIMATE_STILL_MPS``), ``ESTIMATE_STILL_S`` on end. PX4 SIH passed its pre-arm
        checks while its estimate of the vehicle on the ground still ran at 0.2-0.5 m/s (and minutes
        of metres before): a takeoff then follows the estimate settling and drifts 0.4-0.7 m off the
        pad in the first metre, out of the camera's view. No LOCAL_POSITION_NED (an autopilot with
        no position yet, GNSS-denied before tland's external navigation): said, and not waited for."""
        link = self.link
        t0 = self.clock()
        t_end = t0 + self.cfg.armable_timeout_s
        still_since: float | None = None
        worst = 0.0
        while True:
            self._check()
            now = self.clock()
            lp = link.telemetry().local_position
            if lp is None:
                if now - t0 > 3.0:
                    self.emit("estimate", still=None, note="no LOCAL_POSITION_NED from the autopilot: not waited for")
                    return
            elif now - lp.t_s <= 1.0:  # a gap in the stream neither passes nor ends the wait
                speed = float(np.hypot(*lp.velocity_ned_mps[:2]))
                worst = max(worst, speed)
                if speed < ESTIMATE_STILL_MPS:
                    still_since = now if still_since is None else still_since
                    if now - still_since >= ESTIMATE_STILL_S:
                        self.emit("estimate", still=True, waited_s=round(now - t0, 1), max_speed_mps=round(worst, 3))
                        return
                else:
                    still_since = None
                if now > t_end:
                    raise MissionAbort(Outcome.REFUSED, f"the autopilot's own estimate says the vehicle standing on the "
                                                        f"pad moves at {speed:.2f} m/s after {now - t0:.0f} s: its "
                                                        f"estimator has not settled (no takeoff)")
            self.clock.sleep(0.1)

    def _arm(self) -> None:
        """Arm, retried while the autopilot refuses for a reason that clears by itself (a position
        estimate still converging: ArduCopter's mode checks are not in the SYS_STATUS pre-arm bit,
        PX4 does not report the bit at all), until ``armable_timeout_s``; the autopilot's own
        reasons (its Arm/PreArm STATUSTEXT) are in the refusal events and the final error."""
        t_end = self.clock() + self.cfg.armable_timeout_s
        attempt = 0
        while True:
            attempt += 1
            self._check()
            try:
                self.link.arm()
                self._commanded = True
                self.emit("command", command="arm", result="accepted", attempt=attempt)
                return
            except CommandRejectedError as exc:
                said = "; ".join(self.link.prearm_reasons()) or "no reason given"
                self.emit("command", command="arm", result="rejected", detail=f"{exc.result}: {said}", attempt=attempt)
                if self.clock() + 1.0 > t_end:
                    raise MissionAbort(Outcome.REFUSED, f"arming refused for {self.cfg.armable_timeout_s:g} s "
                                                        f"({attempt} attempts, last {exc.result}); the autopilot said: "
                                                        f"{said}") from exc
                self.clock.sleep(1.0)
            except (CommandTimeoutError, LinkLostError) as exc:
                self.emit("command", command="arm", result="no-ack", detail=str(exc))
                raise MissionAbort(Outcome.LINK_LOST if isinstance(exc, LinkLostError) else Outcome.ERROR, str(exc)) from exc

    def _arm_and_takeoff(self) -> None:
        from onboard.guidance import GuidancePhase

        link = self.link
        cfg = self.cfg
        ap = link.autopilot
        h0 = cfg.liftoff_height_m
        self._flying_own = True
        self._wait_armable()
        # Lift-off is the autopilot's (vertical, holding its horizontal position) to liftoff_height_m,
        # where the camera sees the whole plate; then tland's guidance climbs on, centred.
        if ap is Autopilot.ARDUPILOT:
            # ArduCopter: any SET_POSITION_TARGET_* during a GUIDED takeoff ends the takeoff, so
            # nothing is streamed until it has lifted off.
            self._stream_setpoints = False
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
            self._arm()
            self._command(f"takeoff {h0:g} m (GUIDED)", lambda: link.takeoff(h0))
        else:
            self._arm()
            self._command(f"takeoff {h0:g} m (AUTO.TAKEOFF)", lambda: link.takeoff(h0))
        self._wait(f"lift-off to {h0:g} m", lambda: (self._height() or 0.0) > h0 - 0.1, cfg.liftoff_timeout_s)
        with self._guidance_lock:
            self.guidance.start_takeoff(cfg.takeoff_height_m)
        self._stream_setpoints = True
        if ap is not Autopilot.ARDUPILOT:
            self.clock.sleep(0.5)  # PX4 switches to OFFBOARD only on a live setpoint stream
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
        self._offboard_since = self.clock()
        self._expect_offboard = True
        # a target-lost hold on the way up is the guidance's to recover (it resumes the takeoff)
        self._wait(f"takeoff to {cfg.takeoff_height_m:g} m",
                   lambda: self._phase() in (GuidancePhase.HANDOVER, GuidancePhase.FAILSAFE),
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
            self._wait("the landing", lambda: self._phase() in (GuidancePhase.LANDED, GuidancePhase.FAILSAFE)
                       or self._ground_contact_t is not None or self._pad_lost_too_long(), timeout_s=self.cfg.max_mission_s)
            if self._ground_contact_t is not None or not self._pad_lost_too_long():
                break
            self._divert(f"pad {self.cfg.pad_id} unavailable for {self.cfg.divert_after_s:g} s mid-approach: "
                         f"{self._gate_reason}")
            self._gate_closed_since = self.clock()  # no pad to divert to: hold, and ask again later
        if self._ground_contact_t is None and self._phase() is GuidancePhase.FAILSAFE:
            raise MissionAbort(Outcome.FAILSAFE, self.guidance.failsafe_reason or self.guidance.reason)
        self._expect_offboard = False
        self._disarm_on_ground()

    def _disarm_on_ground(self) -> None:
        """Disarm, retried until the autopilot's land detector agrees (ArduCopter refuses before)."""
        try:
            self.link.disarm_when_landed(timeout_s=self.cfg.disarm_timeout_s)
        except LinkError as exc:
            raise MissionAbort(Outcome.ERROR, f"disarm after touchdown: {exc}") from exc
        self._stream_setpoints = False
        self.emit("command", command="disarm", result="accepted")

    def _land_autopilot(self) -> None:
        link = self.link
        ap = link.autopilot
        target = FlightMode.PRECLAND
        self._flying_own = False
        self._stream_setpoints = False
        self._expect_offboard = False
        self._precland_active = True
        self._command(f"mode {mode_name(ap, target)}", lambda: link.set_mode(target))
        held = False
        t_end = self.clock() + self.cfg.landing_timeout_s
        while True:
            self._check()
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
            if not tel.armed and tel.landed in (LandedState.ON_GROUND, LandedState.UNDEFINED):
                self.emit("command", command="disarm", result=f"by the autopilot ({mode_name(ap, tel.mode)})")
                return
            if held and self._pad_lost_too_long():
                self._divert(f"pad {self.cfg.pad_id} unavailable for {self.cfg.divert_after_s:g} s during the "
                             f"precision landing: {gate.reason}")
                self._gate_closed_since = self.clock()
            if self.clock() > t_end:
                raise MissionAbort(Outcome.ERROR, f"the autopilot's landing did not end disarmed within "
                                                  f"{self.cfg.landing_timeout_s:g} s; last: {self._describe_vehicle()}")
            time.sleep(0.05)

    def _take_over_in_flight(self) -> None:
        """``--mission land``: the vehicle arrives airborne (from a mission or a pilot); tland takes over
        only with a radar height, and holds at that height (never at a configured one)."""
        link = self.link
        tel = link.telemetry()
        if not tel.armed:
            raise MissionAbort(Outcome.REFUSED, "the vehicle is not armed and flying: use --mission takeoff-land")
        self._flying_own = True
        self._wait("a radar height before taking over", lambda: self._height() is not None, self.cfg.radar_wait_s,
                   outcome=Outcome.REFUSED, last=lambda: "no fresh height from the radar: not taking over "
                                                         "(the autopilot keeps flying as it was)")
        h = self._height()
        if self.cfg.fly_mode is FlyMode.OWN:
            with self._guidance_lock:
                self.guidance.hold_at(h)
            self._stream_setpoints = True
            self.clock.sleep(1.0)  # the hold streams setpoints: PX4 needs them before OFFBOARD
            ap = link.autopilot
            self._command(f"mode {mode_name(ap, FlightMode.OFFBOARD)}", lambda: link.set_mode(FlightMode.OFFBOARD))
            self._offboard_since = self.clock()
            self._expect_offboard = True
        self.emit("takeover", height_m=h)

    def run_mission(self) -> Outcome:
        from protocol.messages import Intent

        cfg = self.cfg
        if cfg.mission is Mission.NONE:
            while True:
                try:
                    self._check()
                except MissionAbort as exc:
                    if exc.outcome is Outcome.STOPPED:
                        return Outcome.STOPPED
                    raise
                time.sleep(0.1)
        if cfg.mission is Mission.TAKEOFF_LAND:
            self._reserve(Intent.TAKEOFF)
            self._wait_ready()
            self._arm_and_takeoff()
            self.emit("hover", seconds=cfg.hover_s)
            t_h = self.clock()
            self._wait("the hover", lambda: self.clock() - t_h >= cfg.hover_s, cfg.hover_s + 10.0)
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

    # ------------------------------------------------------------------ the way out
    def _exit_action(self, outcome: Outcome) -> None:
        """``on_exit`` after a mission that did not end landed (see the module docstring)."""
        link = self.link
        self._stream_setpoints = False
        self._precland_active = False
        action = self.cfg.on_exit
        if link is None or not self._commanded or outcome in (Outcome.LANDED, Outcome.HANDOVER, Outcome.LINK_LOST):
            return
        if link.state is not LinkState.OK:
            self.emit("exit_action", action="none", reason=f"link {link.state.value}")
            return
        tel = link.telemetry()
        if not tel.armed:
            return
        ap = link.autopilot
        try:
            if tel.landed is LandedState.ON_GROUND:
                link.disarm()
                self.emit("exit_action", action="disarm", reason="on the ground")
            elif action is ExitAction.NONE:
                self.emit("exit_action", action="none", reason="--on-exit none: the autopilot's own failsafe acts")
            else:
                mode = FlightMode.HOLD if action is ExitAction.HOLD else FlightMode.LAND
                try:
                    link.set_mode(mode)
                except CommandRejectedError:
                    if mode is not FlightMode.HOLD:
                        raise
                    mode = FlightMode.LAND  # no position hold without a position: land where it is
                    link.set_mode(mode)
                self.emit("exit_action", action=action.value, mode=mode_name(ap, mode))
        except (LinkError, CommandRejectedError) as exc:
            self.emit("exit_action", action=action.value, result="failed", detail=str(exc))
