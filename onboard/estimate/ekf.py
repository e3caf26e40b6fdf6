r"""Extended Kalman filter: IMU-driven prediction, vision and radar updates, latency compensation.

State (pad frame P: x pad-north, y right, z down; body FRD)::

    x = [ p (3)   position of the body origin in P, m
          v (3)   velocity in P, m/s
          psi     yaw of the body relative to the pad's x axis, rad
          b_a (3) accelerometer bias in body axes, m/s^2 (also absorbs the autopilot's
                  roll/pitch offset, which maps gravity into a constant body-frame error)
          b_r ]   bias of the yaw rate derived from the gyroscope, rad/s          (11 states)

Prediction with an IMU sample (specific force f_b, rates w_b) and the autopilot's roll φ and
pitch θ (gravity-aligned; the filter does not estimate tilt, the flight controller does)::

    C     = C_P_b(φ, θ, psi) = Rz(psi) Ry(θ) Rx(φ)
    a     = C (f_b - b_a) + g e_z
    p    += v dt + a dt^2 / 2
    v    += a dt
    psi  += (psi_dot(φ, θ, w_b) - b_r) dt,   psi_dot = (q sin φ + r cos φ) / cos θ
    b_a, b_r: random walks;          P = F P F^T + Q

Updates (all with a chi-square gate on the normalised innovation squared, NIS = y^T S^-1 y):

- vision (paper eq. 8-10, or PnP): z = [p_x, p_y, p_z, psi] with the measurement's own 4x4
  covariance (floored), yaw innovation wrapped to (-pi, pi]; gate chi2(4, 0.999) = 18.47.
  The IMU-aided fix's height fuses the radar reading of that frame with the pattern's scale
  (onboard.estimate.imu_aided). While the filter takes the radar itself (an accepted radar update
  within ``radar_recent_s``), that fix's p_z is replaced by its radar-free part, the pattern
  height with its own sigma, or carries no height at all when the fix has none, so the radar is
  not counted twice.
- radar: z = height = -p_z (the caller passes the tilt-corrected vertical height); noise
  ``radar_noise_m + radar_noise_fraction * h``; gate chi2(1, 0.999) = 10.83.

Latency: vision fixes are stamped at exposure and arrive ``camera_delay_s`` later (50-100 ms).
The filter keeps ``history_s`` of (t, x, P, IMU input); a late measurement is applied to the
stored state at its stamp and the IMU samples since are re-applied (``latency_compensation``;
without it the fix is fused as if it were current, for comparison). A fix older than the history,
or not newer than the last fused one (a frozen camera repeats itself), is rejected as stale.

Outages: between fixes the IMU carries the state; :meth:`Ekf.output` says how long the filter
has been blind to vision (``blind_s``) and whether it is healthy (initialised, blind for less
than ``blind_max_s``, horizontal position std below ``pos_std_max_m``). After
``reset_after_rejections`` consecutive gated fixes (a single one after an outage longer than
``blind_max_s``, whose IMU-only prediction is what is wrong) the filter re-initialises from the
newest one (counted in ``counters["resets"]``), so a wrong state cannot lock the camera out
forever; after such an outage the velocity comes from the agreeing fixes, not the prediction.
Both the first initialisation and a reset need ``confirm_fixes`` recent fixes that agree with
each other (position and yaw), so a single outlier never becomes the state.

Never raises inside the loop: each update returns an :class:`Innovation` with its status.

Use::

    ekf = Ekf(EkfConfig(), t0_s)
    ekf.predict_imu(t_s, accel_b_mps2, gyro_b_rps, roll_rad, pitch_rad)   # 100-200 Hz
    ekf.update_vision(meas)                                                # PoseMeasurement
    ekf.update_radar(t_s, height_m)                                        # 20 Hz
    out = ekf.output(t_s)                                                  # EkfOutput
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from onboard.estimate.ekf_math import GRAVITY_MPS2, c_n_b, wrap_pi, yaw_rate_from_body
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement

N_STATES = 11
IP, IV, IYAW, IBA, IBR = slice(0, 3), slice(3, 6), 6, slice(7, 10), 10

CHI2_4DOF_999 = 18.467
CHI2_1DOF_999 = 10.828


class EkfConfigError(ValueError):
    """An EKF configuration field is invalid (the message names it)."""


@dataclass(frozen=True, kw_only=True)
class EkfConfig:
    accel_noise_mps2_per_sqrt_hz: float = 0.03
    """Process noise on the velocity: accelerometer noise plus roll/pitch noise times g."""
    yaw_rate_noise_rps_per_sqrt_hz: float = 0.003
    accel_bias_walk_mps2_per_sqrt_s: float = 0.004
    yaw_rate_bias_walk_rps_per_sqrt_s: float = 1e-4
    position_walk_m_per_sqrt_s: float = 0.002
    initial_velocity_std_mps: float = 0.5
    initial_accel_bias_std_mps2: float = 0.1
    initial_yaw_rate_bias_std_rps: float = 0.01
    vision_gate_chi2: float = CHI2_4DOF_999
    radar_gate_chi2: float = CHI2_1DOF_999
    vision_pos_std_floor_m: float = 0.002
    vision_yaw_std_floor_rad: float = math.radians(0.1)
    radar_noise_m: float = 0.02
    radar_noise_fraction: float = 0.01
    radar_recent_s: float = 1.0
    """A radar update this recent means the filter has the radar: vision heights leave it out."""
    camera_delay_s: float = 0.08
    """Expected exposure-to-arrival delay of a vision fix; used by :meth:`Ekf.exposure_time`."""
    history_s: float = 0.5
    latency_compensation: bool = True
    blind_max_s: float = 1.0
    pos_std_max_m: float = 0.3
    reset_after_rejections: int = 10
    confirm_fixes: int = 3
    """Initialisation and reset need this many recent fixes that agree with each other, so a
    single outlier can never become the state."""
    confirm_window_s: float = 1.5
    confirm_agree_m: float = 0.3
    """Agreement: positions within this plus ``confirm_speed_mps`` x their time apart, yaw within 10 deg."""
    confirm_speed_mps: float = 1.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise EkfConfigError(f"EkfConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.history_s <= self.camera_delay_s:
            raise EkfConfigError(
                f"EkfConfig.history_s must exceed camera_delay_s ({self.camera_delay_s} s), got {self.history_s}")
        if self.reset_after_rejections < 1:
            raise EkfConfigError("EkfConfig.reset_after_rejections must be >= 1")
        if self.confirm_fixes < 1:
            raise EkfConfigError("EkfConfig.confirm_fixes must be >= 1")

    def replace(self, **changes: object) -> EkfConfig:
        return dataclasses.replace(self, **changes)


class InnovationStatus(enum.Enum):
    ACCEPTED = "accepted"
    INITIALISED = "initialised"
    RESET = "reset"
    REJECTED_GATE = "rejected_gate"
    REJECTED_STALE = "rejected_stale"
    REJECTED_INVALID = "rejected_invalid"
    NOT_INITIALISED = "not_initialised"


@dataclass(frozen=True, kw_only=True)
class Innovation:
    sensor: str
    t_s: float
    residual: np.ndarray
    nis: float
    gate: float
    status: InnovationStatus

    @property
    def accepted(self) -> bool:
        return self.status in (InnovationStatus.ACCEPTED, InnovationStatus.INITIALISED, InnovationStatus.RESET)


@dataclass(frozen=True, kw_only=True)
class EkfOutput:
    t_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    yaw_rad: float
    cov: np.ndarray
    """(11, 11) covariance of the state (see the module docstring for the order)."""
    healthy: bool
    initialised: bool
    blind_s: float
    """Seconds since the exposure of the last fused vision fix (inf before the first)."""
    innovations: dict[str, Innovation]
    counters: dict[str, int]
    accel_bias_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def horizontal_std_m(self) -> float:
        return math.sqrt(max(self.cov[0, 0] + self.cov[1, 1], 0.0))

    @property
    def height_m(self) -> float:
        return -float(self.position_m[2])


# -- pure maths ---------------------------------------------------------------------------------

def predict(x: np.ndarray, P: np.ndarray, accel_b: np.ndarray, gyro_b: np.ndarray, roll: float,
            pitch: float, dt: float, cfg: EkfConfig) -> tuple[np.ndarray, np.ndarray]:
    """One IMU step of the model in the module docstring; returns the new (x, P)."""
    psi = x[IYAW]
    C = c_n_b(roll, pitch, psi)
    f = accel_b - x[IBA]
    a = C @ f
    a[2] += GRAVITY_MPS2
    xn = x.copy()
    xn[IP] = x[IP] + x[IV] * dt + 0.5 * a * dt * dt
    xn[IV] = x[IV] + a * dt
    xn[IYAW] = wrap_pi(psi + (yaw_rate_from_body(roll, pitch, gyro_b) - x[IBR]) * dt)
    # d(C f)/d psi = Rz'(psi) C_s_b f: rotate the horizontal part by +90 deg
    cf = C @ f
    da_dpsi = np.array([-cf[1], cf[0], 0.0])
    F = np.eye(N_STATES)
    F[IP, IV] = np.eye(3) * dt
    F[IP, IYAW] = 0.5 * dt * dt * da_dpsi
    F[IV, IYAW] = dt * da_dpsi
    F[IP, IBA] = -0.5 * dt * dt * C
    F[IV, IBA] = -dt * C
    F[IYAW, IBR] = -dt
    q = np.empty(N_STATES)
    q[IP] = cfg.position_walk_m_per_sqrt_s ** 2 * dt
    q[IV] = cfg.accel_noise_mps2_per_sqrt_hz ** 2 * dt
    q[IYAW] = cfg.yaw_rate_noise_rps_per_sqrt_hz ** 2 * dt
    q[IBA] = cfg.accel_bias_walk_mps2_per_sqrt_s ** 2 * dt
    q[IBR] = cfg.yaw_rate_bias_walk_rps_per_sqrt_s ** 2 * dt
    Pn = F @ P @ F.T
    Pn[np.diag_indices(N_STATES)] += q
    return xn, Pn


def update(x: np.ndarray, P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray,
           gate: float, sensor: str, t_s: float, *, force: bool = False
           ) -> tuple[np.ndarray, np.ndarray, Innovation]:
    """Gated Kalman update for the residual ``y = z - h(x)`` (Joseph form)."""
    S = H @ P @ H.T + R
    try:
        S_inv = np.linalg.inv(S)
    except np.linalg.LinAlgError:
        return x, P, Innovation(sensor=sensor, t_s=t_s, residual=y, nis=math.inf, gate=gate,
                                status=InnovationStatus.REJECTED_INVALID)
    nis = float(y @ S_inv @ y)
    if not math.isfinite(nis) or (nis > gate and not force):
        status = InnovationStatus.REJECTED_GATE if math.isfinite(nis) else InnovationStatus.REJECTED_INVALID
        return x, P, Innovation(sensor=sensor, t_s=t_s, residual=y, nis=nis, gate=gate, status=status)
    K = P @ H.T @ S_inv
    xn = x + K @ y
    xn[IYAW] = wrap_pi(xn[IYAW])
    I_KH = np.eye(N_STATES) - K @ H
    Pn = I_KH @ P @ I_KH.T + K @ R @ K.T
    Pn = 0.5 * (Pn + Pn.T)
    return xn, Pn, Innovation(sensor=sensor, t_s=t_s, residual=y, nis=nis, gate=gate,
                              status=InnovationStatus.ACCEPTED)


H_VISION = np.zeros((4, N_STATES))
H_VISION[0:3, IP] = np.eye(3)
H_VISION[3, IYAW] = 1.0
H_RADAR = np.zeros((1, N_STATES))
H_RADAR[0, 2] = -1.0


@dataclass
class _Slot:
    t_s: float
    x: np.ndarray
    P: np.ndarray
    u: tuple[np.ndarray, np.ndarray, float, float] | None  # input that led from the previous slot
    updates: list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]] = field(default_factory=list)
    """Measurements fused at this slot, (z, H, R, wrap yaw row 3): re-applied when an older,
    late measurement makes the history be propagated again."""


class Ekf:
    """The filter with its state history; see the module docstring."""

    def __init__(self, config: EkfConfig | None = None, t0_s: float = 0.0) -> None:
        self.config = config or EkfConfig()
        self._initialised = False
        self._hist: deque[_Slot] = deque()
        self._hist.append(_Slot(t0_s, np.zeros(N_STATES), self._initial_P(np.eye(4) * 1e2), None))
        self._last_vision_exposure_s = -math.inf
        self._last_radar_s = -math.inf
        self._last_frame_index: int | None = None
        self._consecutive_rejections = 0
        self._candidates: deque[tuple[float, np.ndarray]] = deque(maxlen=16)
        self._innovations: dict[str, Innovation] = {}
        self.counters: dict[str, int] = {
            "imu": 0, "vision_accepted": 0, "vision_rejected_gate": 0, "vision_rejected_stale": 0,
            "vision_rejected_invalid": 0, "radar_accepted": 0, "radar_rejected_gate": 0, "resets": 0,
        }

    # -- helpers -----------------------------------------------------------------------------
    def _initial_P(self, R4: np.ndarray) -> np.ndarray:
        c = self.config
        P = np.zeros((N_STATES, N_STATES))
        P[0:3, 0:3] = R4[0:3, 0:3]
        P[IYAW, IYAW] = R4[3, 3]
        P[IV, IV] = np.eye(3) * c.initial_velocity_std_mps ** 2
        P[IBA, IBA] = np.eye(3) * c.initial_accel_bias_std_mps2 ** 2
        P[IBR, IBR] = c.initial_yaw_rate_bias_std_rps ** 2
        return P

    def exposure_time(self, t_arrival_s: float) -> float:
        """For sources without exposure stamps: arrival time minus the configured delay."""
        return t_arrival_s - self.config.camera_delay_s

    @property
    def t_s(self) -> float:
        return self._hist[-1].t_s

    @property
    def initialised(self) -> bool:
        return self._initialised

    # -- prediction ----------------------------------------------------------------------------
    def predict_imu(self, t_s: float, accel_b_mps2: np.ndarray, gyro_b_rps: np.ndarray,
                    roll_rad: float, pitch_rad: float) -> None:
        last = self._hist[-1]
        dt = t_s - last.t_s
        if not (0.0 < dt < 1.0):
            if dt <= 0.0:
                return  # out-of-order or duplicate sample: ignored
            dt = 1.0  # a long gap: bounded step, the covariance grows accordingly
        u = (np.asarray(accel_b_mps2, dtype=float), np.asarray(gyro_b_rps, dtype=float),
             float(roll_rad), float(pitch_rad))
        x, P = predict(last.x, last.P, u[0], u[1], u[2], u[3], dt, self.config)
        self._hist.append(_Slot(t_s, x, P, u))
        self.counters["imu"] += 1
        horizon = t_s - self.config.history_s
        while len(self._hist) > 2 and self._hist[1].t_s < horizon:
            self._hist.popleft()

    # -- delayed application -------------------------------------------------------------------
    def _slot_index(self, t_s: float) -> int | None:
        """Index of the newest slot at or before t_s (None if older than the history)."""
        if not self.config.latency_compensation:
            return len(self._hist) - 1
        if t_s < self._hist[0].t_s - 1e-9:
            return None
        for i in range(len(self._hist) - 1, -1, -1):
            if self._hist[i].t_s <= t_s + 1e-9:
                return i
        return 0

    def _repropagate(self, start: int) -> None:
        """Propagate the history again after slot ``start`` changed: the IMU inputs and every
        measurement fused at a later slot (a radar reading newer than a late vision fix) again."""
        for k in range(start + 1, len(self._hist)):
            prev, cur = self._hist[k - 1], self._hist[k]
            assert cur.u is not None  # every slot after the first has its input
            cur.x, cur.P = predict(prev.x, prev.P, *cur.u, cur.t_s - prev.t_s, self.config)
            for z, H, R, wrap in cur.updates:
                y = z - H @ cur.x
                if wrap:
                    y[3] = wrap_pi(y[3])
                cur.x, cur.P, _ = update(cur.x, cur.P, y, H, R, math.inf, "replay", cur.t_s, force=True)

    def _fuse_at(self, idx: int, z: np.ndarray, H: np.ndarray, R: np.ndarray, wrap: bool, x: np.ndarray,
                 P: np.ndarray) -> None:
        """Keep an accepted update at slot ``idx`` (its result ``x``, ``P``) and propagate it forward."""
        slot = self._hist[idx]
        slot.x, slot.P = x, P
        slot.updates.append((z, H, R, wrap))
        self._repropagate(idx)

    # -- updates -------------------------------------------------------------------------------
    def update_vision(self, meas: PoseMeasurement) -> Innovation:
        c = self.config
        t_m = float(meas.t_exposure_s)
        z = np.concatenate([np.asarray(meas.position_m, dtype=float).reshape(3), [wrap_pi(float(meas.yaw_rad))]])
        R = np.array(meas.cov, dtype=float).reshape(4, 4)
        R = 0.5 * (R + R.T)
        floor = np.array([c.vision_pos_std_floor_m] * 3 + [c.vision_yaw_std_floor_rad]) ** 2
        R[np.diag_indices(4)] = np.maximum(np.diag(R), floor)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            return self._record(Innovation(sensor="vision", t_s=t_m, residual=np.zeros(4), nis=math.inf,
                                           gate=c.vision_gate_chi2, status=InnovationStatus.REJECTED_INVALID))
        stale = t_m <= self._last_vision_exposure_s or (
            meas.frame_index >= 0 and self._last_frame_index is not None and meas.frame_index == self._last_frame_index)
        idx = self._slot_index(t_m)
        if stale or idx is None:
            return self._record(Innovation(sensor="vision", t_s=t_m, residual=np.zeros(4), nis=math.nan,
                                           gate=c.vision_gate_chi2, status=InnovationStatus.REJECTED_STALE))
        slot = self._hist[idx]
        if not self._initialised:
            if self._confirmed(t_m, z):
                self._reinitialise(idx, z, R)
                status = InnovationStatus.INITIALISED
            else:
                status = InnovationStatus.NOT_INITIALISED
            inn = Innovation(sensor="vision", t_s=t_m, residual=np.zeros(4), nis=0.0, gate=c.vision_gate_chi2,
                             status=status)
        else:
            z_u, R_u = z, R
            if meas.method is EstimateMethod.IMU and t_m - self._last_radar_s <= c.radar_recent_s:
                z_u, R_u = _radar_free_height(meas, z, R, c.vision_pos_std_floor_m)
            y = z_u - H_VISION @ slot.x
            y[3] = wrap_pi(y[3])
            x, P, inn = update(slot.x, slot.P, y, H_VISION, R_u, c.vision_gate_chi2, "vision", t_m)
            if inn.accepted:
                self._consecutive_rejections = 0
                self._fuse_at(idx, z_u, H_VISION, R_u, True, x, P)
            else:
                self._consecutive_rejections += 1
                # after an outage the prediction is what is wrong, not the camera: fixes that agree
                # with each other replace it at once instead of after reset_after_rejections
                needed = c.reset_after_rejections if t_m - self._last_vision_exposure_s <= c.blind_max_s else 1
                if self._consecutive_rejections >= needed and self._confirmed(t_m, z):
                    self._reinitialise(idx, z, R)
                    self.counters["resets"] += 1
                    inn = dataclasses.replace(inn, status=InnovationStatus.RESET)
        if inn.accepted:
            self._last_vision_exposure_s = t_m
            self._last_frame_index = meas.frame_index if meas.frame_index >= 0 else None
        return self._record(inn)

    def _confirmed(self, t_m: float, z: np.ndarray) -> bool:
        """Record a candidate fix; True when enough recent candidates agree with this one."""
        c = self.config
        while self._candidates and self._candidates[0][0] < t_m - c.confirm_window_s:
            self._candidates.popleft()
        agree = sum(1 for t_o, z_o in self._candidates if self._agree(t_m, z, t_o, z_o))
        self._candidates.append((t_m, z.copy()))
        return agree + 1 >= c.confirm_fixes

    def _agree(self, t_m: float, z: np.ndarray, t_o: float, z_o: np.ndarray) -> bool:
        """Two fixes agree: positions within ``confirm_agree_m`` plus ``confirm_speed_mps`` times
        their time apart, yaw within 10 degrees."""
        c = self.config
        tol = c.confirm_agree_m + c.confirm_speed_mps * abs(t_m - t_o)
        return bool(np.linalg.norm(z[0:3] - z_o[0:3]) < tol and abs(wrap_pi(z[3] - z_o[3])) < math.radians(10.0))

    def _candidate_velocity(self, t_m: float, z: np.ndarray) -> np.ndarray:
        """Least-squares slope of the recent candidate fixes that agree with ``z`` (zero when they
        span under 0.3 s), limited to ``confirm_speed_mps``."""
        c = self.config
        pts = [(t_o, z_o[0:3]) for t_o, z_o in self._candidates if self._agree(t_m, z, t_o, z_o)]  # z among them
        ts = np.array([p[0] for p in pts])
        if ts.max() - ts.min() < 0.3:
            return np.zeros(3)
        ps = np.array([p[1] for p in pts])
        dt = ts - ts.mean()
        v = (dt[:, None] * (ps - ps.mean(axis=0))).sum(axis=0) / float((dt * dt).sum())
        n = float(np.linalg.norm(v))
        return v * (c.confirm_speed_mps / n) if n > c.confirm_speed_mps else v

    def _reinitialise(self, idx: int, z: np.ndarray, R: np.ndarray) -> None:
        """The state from fix ``z``. The velocity is kept only across a short outage (at most
        ``blind_max_s``): after a longer one it is the IMU's integration, which is what went wrong,
        so it is taken from the agreeing candidate fixes (their slope over time) or zero."""
        slot = self._hist[idx]
        t_m = slot.t_s
        keep_v = self._initialised and t_m - self._last_vision_exposure_s <= self.config.blind_max_s
        x = slot.x.copy() if self._initialised else np.zeros(N_STATES)
        x[IP] = z[0:3]
        x[IYAW] = z[3]
        if not keep_v:
            x[IV] = self._candidate_velocity(t_m, z)
        P = self._initial_P(R)
        if self._initialised:  # keep the bias knowledge across a reset
            P[IBA, IBA] = slot.P[IBA, IBA]
            P[IBR, IBR] = slot.P[IBR, IBR]
        slot.x, slot.P = x, P
        slot.updates.clear()  # the state is replaced: what was fused here is gone with it
        self._initialised = True
        self._consecutive_rejections = 0
        self._candidates.clear()
        self._repropagate(idx)

    def update_radar(self, t_s: float, height_m: float) -> Innovation:
        c = self.config
        sigma = c.radar_noise_m + c.radar_noise_fraction * abs(height_m)
        R = np.array([[sigma * sigma]])
        if not self._initialised or not math.isfinite(height_m):
            status = InnovationStatus.NOT_INITIALISED if math.isfinite(height_m) else InnovationStatus.REJECTED_INVALID
            return self._record(Innovation(sensor="radar", t_s=t_s, residual=np.zeros(1), nis=math.nan,
                                           gate=c.radar_gate_chi2, status=status))
        idx = self._slot_index(t_s)
        if idx is None:
            return self._record(Innovation(sensor="radar", t_s=t_s, residual=np.zeros(1), nis=math.nan,
                                           gate=c.radar_gate_chi2, status=InnovationStatus.REJECTED_STALE))
        slot = self._hist[idx]
        y = np.array([height_m + slot.x[2]])
        x, P, inn = update(slot.x, slot.P, y, H_RADAR, R, c.radar_gate_chi2, "radar", t_s)
        if inn.accepted:
            self._last_radar_s = max(self._last_radar_s, t_s)
            self._fuse_at(idx, np.array([height_m]), H_RADAR, R, False, x, P)
        return self._record(inn)

    def _record(self, inn: Innovation) -> Innovation:
        self._innovations[inn.sensor] = inn
        key = {
            InnovationStatus.ACCEPTED: "accepted", InnovationStatus.INITIALISED: "accepted",
            InnovationStatus.RESET: "rejected_gate", InnovationStatus.REJECTED_GATE: "rejected_gate",
            InnovationStatus.REJECTED_STALE: "rejected_stale", InnovationStatus.REJECTED_INVALID: "rejected_invalid",
        }.get(inn.status)
        if key is not None:
            name = f"{inn.sensor}_{key}"
            self.counters[name] = self.counters.get(name, 0) + 1
        return inn

    # -- output ------------------------------------------------------------------------------
    def output(self, t_s: float | None = None) -> EkfOutput:
        c = self.config
        slot = self._hist[-1]
        t = slot.t_s if t_s is None else float(t_s)
        dt = min(max(t - slot.t_s, 0.0), 0.5)
        pos = slot.x[IP] + slot.x[IV] * dt
        blind = t - self._last_vision_exposure_s if self._initialised else math.inf
        hstd = math.sqrt(max(slot.P[0, 0] + slot.P[1, 1], 0.0))
        healthy = self._initialised and blind < c.blind_max_s and hstd < c.pos_std_max_m
        return EkfOutput(
            t_s=t, position_m=pos.copy(), velocity_mps=slot.x[IV].copy(), yaw_rad=float(slot.x[IYAW]),
            cov=slot.P.copy(), healthy=healthy, initialised=self._initialised, blind_s=max(blind, 0.0),
            innovations=dict(self._innovations), counters=dict(self.counters),
            accel_bias_mps2=slot.x[IBA].copy(),
        )


NO_HEIGHT_VAR_M2 = 1e4
"""Variance given to the height of a vision fix that has no radar-free height (100 m sigma: none)."""


def _radar_free_height(meas: PoseMeasurement, z: np.ndarray, R: np.ndarray,
                       floor_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The fix with its height from the pattern's scale alone (``extra["height_vision_m"]`` and
    ``extra["sigma_height_vision_m"]``), or with no height information when it has none."""
    z, R = z.copy(), R.copy()
    hv = float(meas.extra.get("height_vision_m", math.nan))
    sv = float(meas.extra.get("sigma_height_vision_m", math.nan))
    R[2, :] = 0.0
    R[:, 2] = 0.0
    if math.isfinite(hv) and math.isfinite(sv) and sv > 0:
        z[2] = -hv
        R[2, 2] = max(sv, floor_m) ** 2
    else:
        R[2, 2] = NO_HEIGHT_VAR_M2
    return z, R
