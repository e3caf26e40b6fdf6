"""Takeoff and landing guidance: an explicit state machine over the EKF estimate (paper 4.5).

Phases (:class:`GuidancePhase`, each maps to :class:`protocol.messages.VehiclePhase`)::

    IDLE --start_takeoff--> TAKEOFF --height reached--> HANDOVER
    (TAKEOFF lifts off only with a healthy estimate, or vertically to blind_liftoff_height_m if set)
    any  --start_landing--> ACQUIRE --estimate healthy, pad ready, session--> APPROACH
    APPROACH --height < refine_height_m--> REFINE
    REFINE --|e_xy| < 5 cm and |v_xy| < 0.1 m/s on average over 1 s--> TOUCHDOWN --land detected--> LANDED
    TOUCHDOWN pauses its descent while |e_xy| > touchdown_pause_m (until the last few cm)
    TOUCHDOWN --mean |e_xy| > touchdown_abort_m--> REFINE (climb back; more than max_touchdown_aborts: FAILSAFE)
    any landing phase, HOLD, CLIMB --landing_timeout_s after start_landing--> FAILSAFE
    landing phases --pad not ready / session lost--> HOLD at max(height, hold_height_m)
    landing/takeoff phases --target lost (blind > target_lost_after_s)--> HOLD
    HOLD(target lost) --hold_before_climb_s--> CLIMB (re-acquire, bounded retries) --> FAILSAFE
    HOLD / CLIMB (target lost) --re-acquired--> TAKEOFF if the hold interrupted a takeoff, else ACQUIRE
    HOLD(pad) --pad_wait_timeout_s--> FAILSAFE;   HOLD / CLIMB --cause cleared--> ACQUIRE
    estimate unhealthy (large covariance): the current phase stops descending

Every transition is logged (:attr:`Guidance.transitions`) with its time and reason.

Output (:class:`GuidanceOutput`): a velocity setpoint in the vehicle's local NED frame L (what
SET_POSITION_TARGET_LOCAL_NED takes) and a yaw setpoint in L. The guidance computes in the pad
frame P and rotates with the heading offset ``yaw_local - yaw_pad`` from the autopilot's yaw and
the EKF's vision yaw, so the (unknown) rotation between L and P never needs to be configured.

Horizontal law: ``v_xy = clip(kp_xy * (target_xy - p_xy), max_speed)`` (the autopilot's velocity
loop closes the inner loop). Vertical: climb/descend at <= 1 m/s, slowing near the target
heights; the approach descends only inside a cone ``|e_xy| < cone_base_m + cone_slope * h``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from onboard.estimate.ekf import EkfOutput
from onboard.estimate.ekf_math import rot_2d, wrap_pi
from onboard.guidance.autopilot_error import AutopilotVelocityError
from onboard.guidance.integral import BoundedIntegral
from protocol.messages import VehiclePhase


class GuidanceConfigError(ValueError):
    """A guidance limit is invalid (the message names the field)."""


class GuidancePhase(enum.Enum):
    IDLE = "idle"
    TAKEOFF = "takeoff"
    HANDOVER = "handover"
    ACQUIRE = "acquire"
    APPROACH = "approach"
    REFINE = "refine"
    TOUCHDOWN = "touchdown"
    LANDED = "landed"
    HOLD = "hold"
    CLIMB = "climb"
    FAILSAFE = "failsafe"

    @property
    def vehicle_phase(self) -> VehiclePhase:
        return VehiclePhase(self.value)


LANDING_PHASES = frozenset({GuidancePhase.ACQUIRE, GuidancePhase.APPROACH, GuidancePhase.REFINE,
                            GuidancePhase.TOUCHDOWN})


class HoldCause(enum.Enum):
    TARGET_LOST = "target lost"
    PAD_NOT_READY = "pad not ready"
    SESSION_LOST = "session lost"
    COMMANDED = "commanded"


class FailsafeAction(enum.Enum):
    HOVER = "hover"
    """Hold the current height, zero velocity (the pilot or the mission takes over)."""
    CLIMB = "climb"
    """Climb to ``failsafe_height_m`` and hover there."""


AIRBORNE_MARGIN_M = 0.3
"""A takeoff that starts this far above the standing height starts in the air."""


@dataclass(frozen=True, kw_only=True)
class GuidanceConfig:
    max_climb_mps: float = 1.0
    max_descent_mps: float = 1.0
    max_speed_xy_mps: float = 1.5
    max_speed_xy_low_mps: float = 0.4
    """Horizontal speed limit below the refine height."""
    kp_xy_per_s: float = 2.0
    ki_xy_per_s2: float = 0.6
    """Integral gain of the centring loop. An autopilot flies tland's velocity on its own velocity
    estimate; where that is biased (PX4 SIH: 0.1-0.5 m/s, measured against the truth) a P loop
    holds the vehicle bias/kp off centre, outside the narrow low-height footprint. The integral
    of tland's pad-relative error takes the bias out."""
    ki_xy_max_mps: float = 0.5
    """The most the integral term may add to the horizontal velocity command (anti-windup)."""
    ki_xy_blind_fade_s: float = 5.0
    """Blind for longer than ``touchdown_blind_max_s``, the integral term fades with this time
    constant: PX4 SIH's velocity error changed within seconds, and a learnt value kept through a
    long blind climb flew the vehicle away from the pad at it (0.2 m/s, measured)."""
    autopilot_velocity_ff: float = 1.0
    """Fraction of the autopilot's measured velocity-estimate error (its LOCAL_POSITION_NED velocity
    minus tland's EKF velocity, :mod:`onboard.guidance.autopilot_error`) added to the horizontal
    command; 0 turns it off."""
    autopilot_velocity_tau_s: float = 0.2
    """Time constant of the low-pass on that error."""
    autopilot_velocity_max_mps: float = 0.6
    """The most that compensation may add per axis."""
    kp_z_per_s: float = 1.0
    takeoff_height_m: float = 15.0
    height_tolerance_m: float = 0.15
    refine_height_m: float = 1.0
    refine_hover_height_m: float = 0.8
    refine_pos_tol_m: float = 0.05
    refine_speed_tol_mps: float = 0.1
    refine_settle_s: float = 1.0
    """Centred means: over the last ``refine_settle_s`` the mean horizontal error below
    ``refine_pos_tol_m``, the mean velocity (a drift) below ``refine_speed_tol_mps`` and the mean height within
    0.1 m of the hover height, with no sample further than twice the position tolerance. Means, not
    every sample: PX4 SIH's vehicle jitters +-5-8 cm about where it is held, and a settle that any one
    sample resets timed out after 30 s of a hover tland had centred (measured)."""
    refine_timeout_s: float = 30.0
    touchdown_speed_mps: float = 0.4
    touchdown_pause_m: float = 0.02
    """During touchdown, hover (stop descending) while the estimate is further than this off centre."""
    touchdown_commit_m: float = 0.10
    """Below ``ground_height_m`` + this the touchdown no longer pauses: it is committed."""
    touchdown_abort_m: float = 0.12
    touchdown_abort_window_s: float = 0.3
    """The touchdown is aborted when the mean horizontal error over this long exceeds
    ``touchdown_abort_m``, or one sample exceeds twice it: a drift off centre, not one sample of a
    vehicle that jitters about the centre (PX4 SIH: +-5 cm at 0.3-1 m, with single excursions to
    12 cm that had aborted touchdowns which then landed 2.4 cm off, measured)."""
    max_touchdown_aborts: int = 3
    """More touchdown aborts than this in one landing end in the failsafe."""
    landing_timeout_s: float = 150.0
    """A landing not completed this long after start_landing() ends in the failsafe (so every landing
    ends landed or in a declared failsafe, whatever loop the phases get into)."""
    touchdown_blind_max_s: float = 3.0
    """Below the refine height the camera may lose the plate: the EKF bridges this long."""
    blind_steer_std_m: float = 0.05
    """Blind, an estimate whose horizontal standard deviation grew beyond this steers nothing: the
    horizontal command is the bias compensation alone, and a touchdown neither pauses nor aborts on
    it (it descends, within touchdown_blind_max_s). On an IMU as noisy as PX4 SIH's the dead-reckoned
    position ran 0.3 m off in 1.5 s blind at 0.3 m; steering on it flew the vehicle 27 cm off the
    centre the other way, and pausing on it drifted the vehicle 30 cm (measured)."""
    ground_height_m: float = 0.15
    """Height of the body origin above the ground when the vehicle stands (landing gear)."""
    land_detect_margin_m: float = 0.08
    """Land detected below ``ground_height_m + land_detect_margin_m`` and still while a descent is
    commanded (so it must stay below ``touchdown_commit_m``, where pauses end)."""
    land_detect_speed_mps: float = 0.15
    land_detect_s: float = 0.5
    cone_base_m: float = 0.3
    cone_slope: float = 0.1
    blind_liftoff_height_m: float = 0.0
    """0: never lift off without a vision fix. > 0: lift off vertically (no horizontal command) up
    to this height to find the pad, for a lens that cannot see it from the ground."""
    acquire_timeout_s: float = 10.0
    target_lost_after_s: float = 1.0
    hold_before_climb_s: float = 2.0
    reacquire_climb_mps: float = 0.5
    reacquire_climb_m: float = 3.0
    reacquire_max_height_m: float = 25.0
    max_reacquire_retries: int = 3
    hold_height_m: float = 5.0
    """Never below this height while the pad is not ready or the session is lost."""
    hold_margin_m: float = 0.3
    """No descent at all is commanded below hold_height_m + this without a ready pad (estimate margin)."""
    pad_wait_timeout_s: float = 60.0
    failsafe_action: FailsafeAction = FailsafeAction.CLIMB
    failsafe_height_m: float = 15.0
    landing_yaw_pad_rad: float | None = None
    """Yaw to land with, relative to the pad's x axis; None keeps the yaw the landing began with."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (enum.Enum, bool)) or v is None:
                continue
            if not (math.isfinite(v) and v >= 0):
                raise GuidanceConfigError(f"GuidanceConfig.{f.name} must be a finite number >= 0, got {v!r}")
        for name in ("max_climb_mps", "max_descent_mps", "max_speed_xy_mps", "kp_xy_per_s", "touchdown_speed_mps"):
            if getattr(self, name) <= 0:
                raise GuidanceConfigError(f"GuidanceConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.max_climb_mps > 1.0 + 1e-9 or self.max_descent_mps > 1.0 + 1e-9:
            raise GuidanceConfigError("GuidanceConfig.max_climb_mps / max_descent_mps must be <= 1 m/s (paper 4.5)")
        if not self.refine_hover_height_m < self.refine_height_m:
            raise GuidanceConfigError(
                f"GuidanceConfig.refine_hover_height_m ({self.refine_hover_height_m}) must be below refine_height_m "
                f"({self.refine_height_m})")
        if self.land_detect_margin_m >= self.touchdown_commit_m:
            raise GuidanceConfigError(
                f"GuidanceConfig.land_detect_margin_m ({self.land_detect_margin_m}) must be below touchdown_commit_m "
                f"({self.touchdown_commit_m}), or a paused hover could be taken for a landing")
        if self.hold_height_m < self.refine_height_m:
            raise GuidanceConfigError("GuidanceConfig.hold_height_m must be >= refine_height_m")

    def replace(self, **changes: object) -> GuidanceConfig:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class Transition:
    t_s: float
    from_phase: GuidancePhase
    to_phase: GuidancePhase
    reason: str


@dataclass(frozen=True, kw_only=True)
class GuidanceOutput:
    t_s: float
    velocity_sp_local_ned_mps: np.ndarray
    yaw_sp_rad: float | None
    """Yaw setpoint in the local frame L (None: hold whatever yaw the autopilot has)."""
    yaw_rate_sp_rps: float | None
    phase: GuidancePhase
    reason: str
    velocity_sp_pad_mps: np.ndarray
    disarm: bool = False
    velocity_ff_pad_mps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    """The part of ``velocity_sp_pad_mps`` (horizontal) that compensates the autopilot's
    velocity-estimate error: for the autopilot's own velocity loop only
    (:mod:`onboard.guidance.acceleration` leaves it out)."""

    @property
    def vehicle_phase(self) -> VehiclePhase:
        return self.phase.vehicle_phase


class Guidance:
    """The state machine; call :meth:`step` at >= 10 Hz with the newest estimate."""

    def __init__(self, config: GuidanceConfig | None = None, t0_s: float = 0.0) -> None:
        self.config = config or GuidanceConfig()
        self.phase = GuidancePhase.IDLE
        self.reason = "initial"
        self.transitions: list[Transition] = []
        self._t = t0_s
        self._t_phase = t0_s
        self._hold_cause: HoldCause | None = None
        self._hold_from: GuidancePhase | None = None
        self._hold_height_m: float | None = None
        self._climb_target_m = 0.0
        self._retries = 0
        self._settle_since: float | None = None
        self._settle_window: deque[tuple[float, float, np.ndarray, float]] = deque()
        self._abort_window: deque[tuple[float, float]] = deque()
        self._land_since: float | None = None
        self._target_height_m = self.config.takeoff_height_m
        self._yaw_pad_target: float | None = None
        self._pending: tuple[GuidancePhase, str, HoldCause | None] | None = None
        self.failsafe_reason: str | None = None
        self._airborne = False
        self._touchdown_aborts = 0
        self._t_landing_start: float | None = None
        c = self.config
        self._i_xy = BoundedIntegral(c.ki_xy_max_mps / c.ki_xy_per_s2 if c.ki_xy_per_s2 > 0 else 0.0, 0.2)
        """Integral of the pad-relative horizontal error while centring on a healthy estimate, m s."""
        self._t_fade: float | None = None
        self._ff_in_step = np.zeros(2)
        self._ap_err = AutopilotVelocityError(c.autopilot_velocity_tau_s, c.autopilot_velocity_max_mps,
                                              c.touchdown_blind_max_s)
        self._h = 0.0

    # -- commands ------------------------------------------------------------------------------
    def start_takeoff(self, target_height_m: float | None = None) -> None:
        """Climb centred over the pad to ``target_height_m`` (default: the configured height)."""
        self._target_height_m = self.config.takeoff_height_m if target_height_m is None else float(target_height_m)
        if self.phase in (GuidancePhase.IDLE, GuidancePhase.LANDED):
            self._i_xy.reset()  # a new flight: the last one's bias compensation is not this one's
        self._retries = 0
        self._t_landing_start = None
        self._airborne = self._airborne and self.phase is not GuidancePhase.LANDED and self.phase is not GuidancePhase.IDLE
        self._pending = (GuidancePhase.TAKEOFF, f"takeoff to {self._target_height_m:.1f} m commanded", None)

    def start_landing(self) -> None:
        self._retries = 0
        self._touchdown_aborts = 0
        self._t_landing_start = None  # set at the next step
        self._pending = (GuidancePhase.ACQUIRE, "landing commanded", None)

    def hold_at(self, height_m: float) -> None:
        """Hover centred over the pad at ``height_m`` (used by experiments and by an operator)."""
        self._hold_height_m = float(height_m)
        self._t_landing_start = None
        self._pending = (GuidancePhase.HOLD, f"hold at {height_m:.2f} m commanded", HoldCause.COMMANDED)

    # -- internals -----------------------------------------------------------------------------
    def _go(self, phase: GuidancePhase, reason: str, t_s: float) -> None:
        if phase is self.phase and reason == self.reason:
            return
        self.transitions.append(Transition(t_s=t_s, from_phase=self.phase, to_phase=phase, reason=reason))
        self.phase, self.reason, self._t_phase = phase, reason, t_s
        self._settle_since = None
        self._settle_window.clear()
        self._abort_window.clear()
        self._land_since = None

    def _settled(self, t_s: float, e_xy: float, v_xy: np.ndarray | None, h: float) -> tuple[float, float] | None:
        """The REFINE settle (GuidanceConfig.refine_settle_s): (mean error, mean drift speed) once
        centred, else None."""
        c = self.config
        w = self._settle_window
        if e_xy > 2 * c.refine_pos_tol_m or v_xy is None:
            w.clear()
            self._settle_since = None
            return None
        w.append((t_s, e_xy, np.asarray(v_xy, dtype=float), h))
        while w and t_s - w[0][0] > c.refine_settle_s:
            w.popleft()
        if self._settle_since is None:
            self._settle_since = t_s
        if t_s - self._settle_since < c.refine_settle_s:
            return None
        n = len(w)
        e, v, hm = (sum(x[i] for x in w) / n for i in (1, 2, 3))
        drift = float(np.hypot(*v))
        if e < c.refine_pos_tol_m and drift < c.refine_speed_tol_mps and abs(hm - c.refine_hover_height_m) < 0.1:
            return e, drift
        return None

    def _drifted_off(self, t_s: float, e_xy: float) -> bool:
        """TOUCHDOWN's abort rule (GuidanceConfig.touchdown_abort_window_s)."""
        c = self.config
        w = self._abort_window
        w.append((t_s, e_xy))
        while t_s - w[0][0] > c.touchdown_abort_window_s:
            w.popleft()
        return e_xy > 2 * c.touchdown_abort_m or sum(e for _, e in w) / len(w) > c.touchdown_abort_m

    def _hold(self, cause: HoldCause, height_m: float, t_s: float, reason: str) -> None:
        self._hold_cause = cause
        if self.phase is not GuidancePhase.HOLD and self.phase is not GuidancePhase.CLIMB:
            self._hold_from = self.phase
        if cause in (HoldCause.PAD_NOT_READY, HoldCause.SESSION_LOST):
            self._hold_height_m = max(height_m, self.config.hold_height_m)
        elif cause is HoldCause.TARGET_LOST:
            self._hold_height_m = height_m
        self._go(GuidancePhase.HOLD, reason, t_s)

    def _resume_phase(self) -> GuidancePhase:
        """Where a target-lost hold goes back to: the takeoff it interrupted, else the landing."""
        return GuidancePhase.TAKEOFF if self._hold_from is GuidancePhase.TAKEOFF else GuidancePhase.ACQUIRE

    def _failsafe(self, reason: str, height_m: float, t_s: float) -> None:
        self.failsafe_reason = reason
        c = self.config
        self._hold_height_m = max(height_m, c.failsafe_height_m) if c.failsafe_action is FailsafeAction.CLIMB else height_m
        self._go(GuidancePhase.FAILSAFE, f"failsafe ({c.failsafe_action.value}): {reason}", t_s)

    def _vz_to(self, height_now_m: float, target_m: float) -> float:
        """Down velocity that moves towards a target height within the climb/descent limits."""
        c = self.config
        v_up = c.kp_z_per_s * (target_m - height_now_m)
        return -min(max(v_up, -c.max_descent_mps), c.max_climb_mps)

    def _centre_xy(self, est: EkfOutput, low: bool) -> np.ndarray:
        """Horizontal command towards the pad centre: P on tland's error (limited to the phase's
        speed) plus the learnt compensation of the autopilot's velocity bias (:meth:`_bias_xy`).
        Blind for longer than ``touchdown_blind_max_s``: the compensation alone."""
        c = self.config
        if not est.initialised or est.blind_s > c.touchdown_blind_max_s or self._too_uncertain(est):
            self._i_xy.pause()
            if self._t_fade is not None:
                self._i_xy.fade(self._t - self._t_fade, c.ki_xy_blind_fade_s)
            self._t_fade = self._t
            return self._bias_xy()
        self._t_fade = None
        e = est.position_m[:2]
        vmax = c.max_speed_xy_low_mps if low else c.max_speed_xy_mps
        v = -c.kp_xy_per_s * e
        n = float(np.hypot(v[0], v[1]))
        saturated = n > vmax
        if saturated:
            v = v * (vmax / n)
        # integrated only in free flight (on the ground or with the gear touching the vehicle cannot
        # follow, and the integral would wind up) and only while the P command is not saturated
        if (est.healthy and c.ki_xy_per_s2 > 0 and not saturated
                and self._h > c.ground_height_m + c.touchdown_commit_m + 0.2):
            self._i_xy.advance(self._t, e)
        else:
            self._i_xy.pause()
        return v + self._bias_xy()

    def _too_uncertain(self, est: EkfOutput) -> bool:
        """Blind (no fix fused for 0.2 s) with a horizontal standard deviation beyond blind_steer_std_m."""
        return est.blind_s > 0.2 and est.horizontal_std_m > self.config.blind_steer_std_m

    def _bias_xy(self) -> np.ndarray:
        """What the autopilot must be asked for on top of tland's command so that it flies the
        command: the integral term (its velocity estimate's bias, learnt while centring; kept through
        short blind phases, so a hold without the target does not drift at that bias, and fading once
        blind beyond ``touchdown_blind_max_s``) and the autopilot's velocity error measured against
        tland's EKF (held ``touchdown_blind_max_s``)."""
        ff = self._ff_xy()
        self._ff_in_step = ff
        return -self.config.ki_xy_per_s2 * self._i_xy.value + ff

    def _ff_xy(self) -> np.ndarray:
        """The autopilot-velocity-error compensation (zero while standing: the vehicle cannot follow it)."""
        c = self.config
        if self._h > c.ground_height_m + c.land_detect_margin_m:
            return c.autopilot_velocity_ff * self._ap_err.value(self._t)
        return np.zeros(2)

    def steers(self, est: EkfOutput) -> bool:
        """Whether ``est`` is good enough to fly the horizontal axes on: initialised, healthy, not
        blind beyond ``touchdown_blind_max_s`` and not too uncertain (where :meth:`_centre_xy`
        steers on it; otherwise its command is the bias compensation alone)."""
        return (est.initialised and est.healthy and est.blind_s <= self.config.touchdown_blind_max_s
                and not self._too_uncertain(est))

    def autopilot_velocity_error(self, t_s: float) -> np.ndarray:
        """The autopilot's horizontal velocity estimate minus tland's (pad frame, m/s), low-passed;
        zero with no fresh comparison (:class:`AutopilotVelocityError`)."""
        return self._ap_err.value(t_s)

    def compensation_xy(self) -> np.ndarray:
        """What the horizontal command carries for the autopilot's velocity error now (pad frame, m/s)."""
        return -self.config.ki_xy_per_s2 * self._i_xy.value + self._ff_xy()

    # -- the step ------------------------------------------------------------------------------
    def step(self, t_s: float, est: EkfOutput, height_m: float | None, pad_ready: bool, session_ok: bool,
             yaw_local_rad: float | None = None, autopilot_velocity_local_mps: np.ndarray | None = None,
             ) -> GuidanceOutput:
        """One guidance cycle.

        ``height_m``: the radar's tilt-corrected height (None when it has no return); the EKF
        height is used when the filter is initialised and healthy, the radar's otherwise. ``yaw_local_rad``: the autopilot's yaw in
        its local frame, needed to rotate pad-frame velocities into L (without it L = P).
        ``autopilot_velocity_local_mps``: the autopilot's own velocity estimate in L (LOCAL_POSITION_NED),
        compared with tland's while the estimate is fresh (:class:`AutopilotVelocityError`).
        """
        c = self.config
        self._t = t_s
        self._ff_in_step = np.zeros(2)
        if self._pending is not None:
            phase, why, cause = self._pending
            self._pending = None
            if cause is not None:
                self._hold_cause = cause
            if phase is GuidancePhase.ACQUIRE or (phase is GuidancePhase.TAKEOFF and self._yaw_pad_target is None):
                self._yaw_pad_target = c.landing_yaw_pad_rad if c.landing_yaw_pad_rad is not None else (
                    est.yaw_rad if est.initialised else None)
            self._go(phase, why, t_s)
        # the EKF's height while it is healthy; otherwise the radar's (an unhealthy filter's height
        # may be frozen or drifting: it must not drive a climb or a descent)
        if est.initialised and (est.healthy or height_m is None):
            h = est.height_m
        else:
            h = height_m if height_m is not None else 0.0
        self._h = h
        if (autopilot_velocity_local_mps is not None and yaw_local_rad is not None and est.initialised
                and est.healthy and est.blind_s < 0.5 * c.target_lost_after_s):
            v_ap_pad = rot_2d(-wrap_pi(yaw_local_rad - est.yaw_rad)) @ np.asarray(autopilot_velocity_local_mps)[:2]
            self._ap_err.update(t_s, v_ap_pad, est.velocity_mps[:2])
        lost = (not est.initialised) or est.blind_s > c.target_lost_after_s
        fresh = est.initialised and est.healthy and est.blind_s < 0.5 * c.target_lost_after_s
        pad_ok = pad_ready and session_ok
        e_xy = float(np.hypot(*est.position_m[:2])) if est.initialised else math.inf
        v_xy = float(np.hypot(*est.velocity_mps[:2])) if est.initialised else math.inf
        vz = 0.0
        vxy = np.zeros(2)
        note = ""

        # -- transitions that any landing phase obeys, in priority order
        landing_active = self.phase in LANDING_PHASES | {GuidancePhase.HOLD, GuidancePhase.CLIMB}
        if self._t_landing_start is None and self.phase is GuidancePhase.ACQUIRE:
            self._t_landing_start = t_s
        if (landing_active and self._t_landing_start is not None
                and t_s - self._t_landing_start > c.landing_timeout_s):
            self._t_landing_start = None
            self._failsafe(f"landing not completed within {c.landing_timeout_s:.0f} s", h, t_s)
        elif self.phase in LANDING_PHASES:
            if not session_ok:
                self._hold(HoldCause.SESSION_LOST, h, t_s, "session lost: hold at a safe height")
            elif not pad_ready:
                self._hold(HoldCause.PAD_NOT_READY, h, t_s, "pad not ready: hold at a safe height")
            elif self.phase is GuidancePhase.TOUCHDOWN and est.initialised and est.blind_s <= c.touchdown_blind_max_s:
                pass  # the EKF bridges the last decimetres
            elif lost and self.phase is not GuidancePhase.ACQUIRE:
                self._hold(HoldCause.TARGET_LOST, h, t_s,
                           f"target lost: blind for {est.blind_s:.1f} s" if est.initialised else "target lost: no estimate")
        elif (self.phase is GuidancePhase.TAKEOFF and self._airborne and est.initialised and lost
              and h >= c.refine_height_m):
            # below the refine height the footprint is small: climbing on is how to re-acquire
            self._hold(HoldCause.TARGET_LOST, h, t_s, f"target lost during takeoff: blind for {est.blind_s:.1f} s")

        ph = self.phase
        if ph is GuidancePhase.IDLE or ph is GuidancePhase.LANDED:
            pass
        elif ph is GuidancePhase.TAKEOFF:
            if not self._airborne and h > c.ground_height_m + AIRBORNE_MARGIN_M:
                self._airborne = True  # handed over in the air (PX4's AUTO.TAKEOFF lifts off first)
            if not self._airborne and not (est.initialised and est.healthy):
                if c.blind_liftoff_height_m > 0.0:
                    self._airborne = True  # a narrow lens sees nothing on the ground: lift off vertically
                else:
                    note = "waiting for a healthy estimate before lifting off"
            else:
                self._airborne = True
            if self._airborne and not est.initialised:
                # up to the search height, or holding the height it was handed over at: never a
                # descent without a fix
                vz = min(self._vz_to(h, c.blind_liftoff_height_m), 0.0)
                note = (f"no fix yet: vertical climb to {c.blind_liftoff_height_m:.1f} m" if h < c.blind_liftoff_height_m
                        else "no fix yet: holding the height")
                search_s = c.acquire_timeout_s + c.blind_liftoff_height_m / c.max_climb_mps
                if t_s - self._t_phase > search_s:
                    self._failsafe(f"no fix within {search_s:.0f} s of lifting off", h, t_s)
            elif self._airborne:
                vxy = self._centre_xy(est, low=h < c.refine_height_m)
                vz = self._vz_to(h, self._target_height_m)
                if vz < 0.0:
                    vz = -min(c.max_climb_mps, -vz)
                if abs(h - self._target_height_m) < c.height_tolerance_m:
                    self._go(GuidancePhase.HANDOVER, f"reached {self._target_height_m:.1f} m", t_s)
        elif ph is GuidancePhase.HANDOVER:
            vxy = self._centre_xy(est, low=False)
            vz = self._vz_to(h, self._target_height_m)
        elif ph is GuidancePhase.ACQUIRE:
            if fresh:
                self._go(GuidancePhase.APPROACH, "pad acquired: estimate healthy, pad ready, session held", t_s)
            elif t_s - self._t_phase > c.acquire_timeout_s:
                self._hold(HoldCause.TARGET_LOST, h, t_s, f"pad not acquired within {c.acquire_timeout_s:.0f} s")
            vxy = self._centre_xy(est, low=False) if est.initialised and not lost else self._bias_xy()
        elif ph is GuidancePhase.APPROACH:
            vxy = self._centre_xy(est, low=False)
            cone = c.cone_base_m + c.cone_slope * h
            target = c.refine_hover_height_m
            vz = self._vz_to(h, target) if e_xy < cone else 0.0
            if e_xy >= cone:
                note = f"outside the descent cone ({e_xy:.2f} m > {cone:.2f} m)"
            if h < c.refine_height_m:
                self._go(GuidancePhase.REFINE, f"below {c.refine_height_m:.1f} m", t_s)
        elif ph is GuidancePhase.REFINE:
            vxy = self._centre_xy(est, low=True)
            vz = self._vz_to(h, c.refine_hover_height_m)
            centred = self._settled(t_s, e_xy, est.velocity_mps[:2] if est.initialised else None, h)
            if centred is not None:
                self._go(GuidancePhase.TOUCHDOWN, f"centred: {100 * centred[0]:.1f} cm, {centred[1]:.2f} m/s "
                                                  f"on average over {c.refine_settle_s:.1f} s", t_s)
            if self.phase is GuidancePhase.REFINE and t_s - self._t_phase > c.refine_timeout_s:
                self._failsafe(f"refine did not converge within {c.refine_timeout_s:.0f} s", h, t_s)
        elif ph is GuidancePhase.TOUCHDOWN:
            vxy = self._centre_xy(est, low=True)
            vz = c.touchdown_speed_mps
            # blind and uncertain (the plate fills the view below ~0.3 m off centre by a few cm):
            # no pause, no abort, no steering on a dead-reckoned position; every second of it
            # drifts the vehicle by the autopilot's velocity error, so the descent goes on
            uncertain = self._too_uncertain(est)
            if uncertain:
                note = (f"touchdown blind: descending without steering (estimate {100 * est.horizontal_std_m:.1f} cm "
                        f"uncertain, blind {est.blind_s:.1f} s)")
            paused = not uncertain and e_xy > c.touchdown_pause_m and h > c.ground_height_m + c.touchdown_commit_m
            if paused:
                vz = 0.0
                note = f"touchdown paused: {100 * e_xy:.1f} cm off centre"
                self._land_since = None
            if not uncertain and self._drifted_off(t_s, e_xy) and h > c.ground_height_m + 0.1:
                self._touchdown_aborts += 1
                if self._touchdown_aborts > c.max_touchdown_aborts:
                    self._failsafe(f"touchdown aborted {self._touchdown_aborts} times", h, t_s)
                else:
                    self._go(GuidancePhase.REFINE, f"touchdown aborted: {100 * e_xy:.1f} cm off centre", t_s)
            elif paused:
                pass  # a hover is not a landing: the land detector needs a commanded descent
            elif h < c.ground_height_m + c.land_detect_margin_m and abs(est.velocity_mps[2]) < c.land_detect_speed_mps:
                if self._land_since is None:
                    self._land_since = t_s
                elif t_s - self._land_since >= c.land_detect_s:
                    self._go(GuidancePhase.LANDED, f"land detected: height {h:.2f} m, still for {c.land_detect_s:.1f} s", t_s)
            else:
                self._land_since = None
        elif ph is GuidancePhase.HOLD:
            cause = self._hold_cause or HoldCause.COMMANDED
            target = self._hold_height_m if self._hold_height_m is not None else h
            vz = self._vz_to(h, target)
            vxy = self._centre_xy(est, low=h < c.refine_height_m) if not lost else self._bias_xy()
            if cause in (HoldCause.PAD_NOT_READY, HoldCause.SESSION_LOST):
                if pad_ok:
                    self._go(GuidancePhase.ACQUIRE, f"{cause.value} cleared: re-acquire", t_s)
                elif t_s - self._t_phase > c.pad_wait_timeout_s:
                    self._failsafe(f"{cause.value} for {c.pad_wait_timeout_s:.0f} s", h, t_s)
            elif cause is HoldCause.TARGET_LOST:
                if fresh:
                    self._go(self._resume_phase(), "target re-acquired", t_s)
                elif t_s - self._t_phase > c.hold_before_climb_s:
                    if self._retries >= c.max_reacquire_retries:
                        self._failsafe(f"target not re-acquired after {self._retries} climbs", h, t_s)
                    else:
                        self._retries += 1
                        self._climb_target_m = min(h + c.reacquire_climb_m, c.reacquire_max_height_m)
                        self._go(GuidancePhase.CLIMB, f"re-acquire attempt {self._retries}: climb to "
                                                      f"{self._climb_target_m:.1f} m", t_s)
        elif ph is GuidancePhase.CLIMB:
            vxy = self._bias_xy()
            vz = -c.reacquire_climb_mps if h < self._climb_target_m - c.height_tolerance_m else self._vz_to(h, self._climb_target_m)
            if fresh:
                self._go(self._resume_phase(), "target re-acquired during climb", t_s)
            elif h >= self._climb_target_m - c.height_tolerance_m:
                self._hold(HoldCause.TARGET_LOST, h, t_s, f"climbed to {h:.1f} m without the target")
        elif ph is GuidancePhase.FAILSAFE:
            target = self._hold_height_m if self._hold_height_m is not None else h
            vz = self._vz_to(h, target)
            vxy = self._centre_xy(est, low=False) if not lost else self._bias_xy()

        # never below the hold height without a ready pad (whatever the phase decided)
        if self.phase in LANDING_PHASES | {GuidancePhase.HOLD} and not pad_ok and h <= c.hold_height_m + c.hold_margin_m:
            vz = min(vz, 0.0)
        # unhealthy estimate: stop descending
        if est.initialised and not est.healthy and vz > 0.0 and self.phase is not GuidancePhase.TOUCHDOWN:
            vz = 0.0
            note = "estimate unhealthy: descent stopped"
        if self.phase in (GuidancePhase.LANDED, GuidancePhase.IDLE):
            vxy = np.zeros(2)
            self._ff_in_step = np.zeros(2)
            vz = 0.0 if self.phase is GuidancePhase.IDLE else c.touchdown_speed_mps  # keep pressed until disarmed

        # pad frame -> local frame via the heading offset (autopilot yaw minus vision yaw)
        v_pad = np.array([vxy[0], vxy[1], vz])
        yaw_sp = None
        if est.initialised and yaw_local_rad is not None:
            offset = wrap_pi(yaw_local_rad - est.yaw_rad)
            v_loc = np.concatenate([rot_2d(offset) @ v_pad[:2], [vz]])
            if self._yaw_pad_target is not None:
                yaw_sp = wrap_pi(self._yaw_pad_target + offset)
        else:
            v_loc = v_pad.copy()
        return GuidanceOutput(
            t_s=t_s, velocity_sp_local_ned_mps=v_loc, yaw_sp_rad=yaw_sp, yaw_rate_sp_rps=None,
            phase=self.phase, reason=note or self.reason, velocity_sp_pad_mps=v_pad,
            disarm=self.phase is GuidancePhase.LANDED, velocity_ff_pad_mps=self._ff_in_step.copy(),
        )
