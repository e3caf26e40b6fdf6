"""Multicopter translational dynamics, wind with gusts, and the autopilot's cascaded controller.

World and frames: truth lives in the pad frame P (x pad-north, y right, z down, origin at the
landing point; the ground is the plane z = 0). The autopilot flies in its own local NED frame L,
rotated from P by ``local_heading_offset_rad`` about z (``C_L_P = Rz(offset)``); the onboard
system does not know that offset and recovers it from vision yaw (see onboard.guidance).

Model (per step ``dt``, semi-implicit Euler)::

    f_cmd  = controller(v_sp^L, v_est^L)            commanded specific thrust (m/s^2, in P)
    f'     = (f_cmd - f) / tau_thrust               first-order thrust/attitude response
    |f|   <= max_thrust, tilt(f) <= max_tilt
    a      = f + g e_z - k_lin (v - w) - k_quad |v - w| (v - w)    (+ ground reaction)
    roll, pitch from the thrust direction and the yaw; yaw follows a rate-limited first order

Ground contact: the body origin stands ``gear_height_m`` above the ground (z = -gear when
standing on the pad); it cannot move further down; while on the ground its horizontal velocity is
zero (skid friction), the motors idle unless a climb is commanded (a real autopilot's ground
idle), and it lifts off when the net force points up. The first
contact after flight stores the touchdown position and vertical speed.

Wind: mean vector plus first-order Gauss-Markov gusts per axis (``gust_std_mps``, correlation
``gust_tau_s``), the simple form of a Dryden turbulence model, scaled with height by a 1/7
power-law profile referred to 10 m.

Controller (stands in for PX4/ArduPilot's velocity loop): PI on the velocity error in L with
acceleration and tilt limits, and an optional outer P position loop. Its velocity comes from the
autopilot's own estimate, modelled as truth plus white noise and a random-walk bias (what a
flow/vision-aided autopilot EKF gives without GNSS).

``Multicopter(params, seed).step(dt_s, velocity_sp_local_ned_mps, yaw_sp_rad=..)`` returns the
:class:`VehicleTruth` after the step. Deterministic for a seed; no wall clock anywhere.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from onboard.estimate.ekf_math import GRAVITY_MPS2, c_n_b, euler_rates_to_body, rot_z, wrap_pi
from sim.vehicle.errors import VehicleConfigError

G_VEC = np.array([0.0, 0.0, GRAVITY_MPS2])


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (value > 0.0 and math.isfinite(value)):
            raise VehicleConfigError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")


def _non_negative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (value >= 0.0 and math.isfinite(value)):
            raise VehicleConfigError(f"{type(obj).__name__}.{name} must be >= 0, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class WindConfig:
    mean_north_mps: float = 0.0
    """Mean wind along P's x axis (the direction it blows towards)."""
    mean_east_mps: float = 0.0
    gust_std_mps: float = 0.0
    """Standard deviation of the horizontal gust per axis; the vertical gust is a third of it."""
    gust_tau_s: float = 2.0
    reference_height_m: float = 10.0
    """Height at which the mean and gust figures hold (the 10 m of meteorological wind)."""
    shear_exponent: float = 1.0 / 7.0
    """Power-law wind profile ``w(h) = w_ref (h / h_ref)^a`` (a = 1/7: open terrain)."""
    min_height_m: float = 0.3
    """The profile is evaluated at no less than this height."""

    def __post_init__(self) -> None:
        _non_negative(self, "gust_std_mps", "shear_exponent")
        _positive(self, "gust_tau_s", "reference_height_m", "min_height_m")

    def shear_factor(self, height_m: float) -> float:
        return (max(height_m, self.min_height_m) / self.reference_height_m) ** self.shear_exponent


@dataclass(frozen=True, kw_only=True)
class ControllerParams:
    kp_vel_xy_per_s: float = 5.0
    ki_vel_xy_per_s2: float = 3.0
    kp_vel_z_per_s: float = 4.0
    ki_vel_z_per_s2: float = 1.5
    kp_pos_per_s: float = 1.0
    max_accel_xy_mps2: float = 5.0
    max_speed_xy_mps: float = 5.0
    max_speed_z_mps: float = 3.0
    yaw_gain_per_s: float = 2.0
    vel_noise_mps: float = 0.01
    """White noise on the autopilot's velocity estimate, per axis."""
    vel_bias_walk_mps_per_sqrt_s: float = 0.003
    """Random walk of the autopilot's velocity-estimate bias (flow drift)."""
    vel_bias_max_mps: float = 0.05

    def __post_init__(self) -> None:
        _positive(self, "kp_vel_xy_per_s", "kp_vel_z_per_s", "kp_pos_per_s", "max_accel_xy_mps2",
                  "max_speed_xy_mps", "max_speed_z_mps", "yaw_gain_per_s")
        _non_negative(self, "ki_vel_xy_per_s2", "ki_vel_z_per_s2", "vel_noise_mps",
                      "vel_bias_walk_mps_per_sqrt_s", "vel_bias_max_mps")


@dataclass(frozen=True, kw_only=True)
class MulticopterParams:
    """A 2 kg, 55 cm quadcopter like the paper's (section 5.1); time constants are typical."""

    tau_thrust_s: float = 0.10
    max_tilt_rad: float = math.radians(35.0)
    max_thrust_mps2: float = 2.0 * GRAVITY_MPS2
    drag_lin_per_s: float = 0.25
    drag_quad_per_m: float = 0.03
    yaw_rate_max_rps: float = math.radians(90.0)
    tau_yaw_s: float = 0.15
    gear_height_m: float = 0.15
    """Height of the body origin (IMU, radar, camera plane) above the ground when standing."""
    local_heading_offset_rad: float = 0.0
    """Yaw of the pad's x axis in the autopilot's local NED frame (``C_L_P = Rz(offset)``)."""
    controller: ControllerParams = field(default_factory=ControllerParams)
    wind: WindConfig = field(default_factory=WindConfig)

    def __post_init__(self) -> None:
        _positive(self, "tau_thrust_s", "max_tilt_rad", "max_thrust_mps2", "yaw_rate_max_rps", "tau_yaw_s")
        _non_negative(self, "drag_lin_per_s", "drag_quad_per_m")
        if self.max_thrust_mps2 <= GRAVITY_MPS2:
            raise VehicleConfigError(
                f"MulticopterParams.max_thrust_mps2 must exceed gravity ({GRAVITY_MPS2} m/s^2), got {self.max_thrust_mps2}")

    def replace(self, **changes: object) -> MulticopterParams:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class VehicleTruth:
    """The true vehicle state after a step (pad frame P unless named otherwise)."""

    t_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    """Yaw relative to the pad's x axis."""
    yaw_local_rad: float
    """Yaw in the autopilot's local frame L (= yaw + local heading offset)."""
    specific_force_b_mps2: np.ndarray
    """What an ideal accelerometer measures, body FRD."""
    angular_rate_b_rps: np.ndarray
    on_ground: bool
    wind_mps: np.ndarray

    @property
    def height_m(self) -> float:
        return -float(self.position_m[2])


class Wind:
    """Mean wind plus Gauss-Markov gusts; ``step(dt)`` advances and returns the wind vector (P)."""

    def __init__(self, config: WindConfig, rng: np.random.Generator) -> None:
        self._cfg = config
        self._rng = rng
        self._gust = np.zeros(3)
        self._std = np.array([config.gust_std_mps, config.gust_std_mps, config.gust_std_mps / 3.0])
        self._gust = self._std * rng.standard_normal(3)

    @property
    def mean_mps(self) -> np.ndarray:
        return np.array([self._cfg.mean_north_mps, self._cfg.mean_east_mps, 0.0])

    def step(self, dt_s: float) -> np.ndarray:
        tau = self._cfg.gust_tau_s
        a = math.exp(-dt_s / tau)
        self._gust = a * self._gust + self._std * math.sqrt(1.0 - a * a) * self._rng.standard_normal(3)
        return self.mean_mps + self._gust


class Multicopter:
    """Truth dynamics plus the autopilot's velocity controller, on the caller's clock.

    ``step(dt_s, velocity_sp_local_ned_mps, yaw_sp_rad=None, yaw_rate_sp_rps=None,
    position_sp_local_ned_m=None, accel_sp_local_ned_mps2=None)``: a position setpoint (local frame
    L, same origin as P) adds the outer P loop and the velocity setpoint becomes its feed-forward.
    An acceleration setpoint's axes that are numbers (NaN: not set) are flown on it, with no
    velocity loop on them (PX4's PositionControl). With neither yaw setpoint the yaw is held.
    """

    def __init__(
        self,
        params: MulticopterParams | None = None,
        seed: int = 0,
        *,
        position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
        t0_s: float = 0.0,
    ) -> None:
        self.params = params or MulticopterParams()
        self._rng = np.random.default_rng(seed)
        self._wind = Wind(self.params.wind, self._rng)
        self._t = t0_s
        self._p = np.array(position_m, dtype=float)
        self._v = np.zeros(3)
        self._a = np.zeros(3)
        self._f = -G_VEC.copy()  # hover thrust (up)
        self._yaw = wrap_pi(yaw_rad)
        self._yaw_rate = 0.0
        self._roll = 0.0
        self._pitch = 0.0
        self._rates_b = np.zeros(3)
        self._z_ground = -self.params.gear_height_m
        self._on_ground = self._p[2] >= self._z_ground - 1e-9
        if self._on_ground:
            self._p[2] = self._z_ground
        self._wind_now = self._wind.mean_mps
        self._vel_int = np.zeros(3)
        self._vel_bias = np.zeros(3)
        self._C_L_P = rot_z(self.params.local_heading_offset_rad)
        self.touchdown_position_m: np.ndarray | None = None
        self.touchdown_speed_mps: float | None = None
        self.touchdown_t_s: float | None = None
        self._was_airborne = not self._on_ground

    # -- state ------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t

    def truth(self) -> VehicleTruth:
        C = c_n_b(self._roll, self._pitch, self._yaw)
        sf_b = C.T @ (self._a - G_VEC)
        return VehicleTruth(
            t_s=self._t,
            position_m=self._p.copy(),
            velocity_mps=self._v.copy(),
            acceleration_mps2=self._a.copy(),
            roll_rad=self._roll,
            pitch_rad=self._pitch,
            yaw_rad=self._yaw,
            yaw_local_rad=wrap_pi(self._yaw + self.params.local_heading_offset_rad),
            specific_force_b_mps2=sf_b,
            angular_rate_b_rps=self._rates_b.copy(),
            on_ground=self._on_ground,
            wind_mps=self._wind_now.copy(),
        )

    # -- the autopilot's controller ---------------------------------------------------------
    def _velocity_estimate_local(self, dt_s: float) -> np.ndarray:
        c = self.params.controller
        self._vel_bias += c.vel_bias_walk_mps_per_sqrt_s * math.sqrt(dt_s) * self._rng.standard_normal(3)
        np.clip(self._vel_bias, -c.vel_bias_max_mps, c.vel_bias_max_mps, out=self._vel_bias)
        v = self._v + self._vel_bias + c.vel_noise_mps * self._rng.standard_normal(3)
        return self._C_L_P @ v

    def _control(self, dt_s: float, v_sp_L: np.ndarray, p_sp_L: np.ndarray | None,
                 a_sp_L: np.ndarray | None = None) -> np.ndarray:
        c = self.params.controller
        v_sp_L = np.array(v_sp_L, dtype=float)
        if p_sp_L is not None:
            p_L = self._C_L_P @ self._p
            v_sp_L = v_sp_L + c.kp_pos_per_s * (np.asarray(p_sp_L, dtype=float) - p_L)
        h = math.hypot(v_sp_L[0], v_sp_L[1])
        if h > c.max_speed_xy_mps:
            v_sp_L[:2] *= c.max_speed_xy_mps / h
        v_sp_L[2] = min(max(v_sp_L[2], -c.max_speed_z_mps), c.max_speed_z_mps)
        v_L = self._velocity_estimate_local(dt_s)
        err = v_sp_L - v_L
        kp = np.array([c.kp_vel_xy_per_s, c.kp_vel_xy_per_s, c.kp_vel_z_per_s])
        ki = np.array([c.ki_vel_xy_per_s2, c.ki_vel_xy_per_s2, c.ki_vel_z_per_s2])
        if self._on_ground and v_sp_L[2] >= 0.0:
            self._vel_int[:] = 0.0  # sitting on the ground: no wind-up
        else:
            self._vel_int += ki * err * dt_s
            np.clip(self._vel_int, -c.max_accel_xy_mps2, c.max_accel_xy_mps2, out=self._vel_int)
        a_cmd_L = kp * err + self._vel_int
        if a_sp_L is not None:
            on_accel = np.isfinite(np.asarray(a_sp_L, dtype=float))
            a_cmd_L[on_accel] = np.asarray(a_sp_L, dtype=float)[on_accel]
            self._vel_int[on_accel] = 0.0
        ah = math.hypot(a_cmd_L[0], a_cmd_L[1])
        if ah > c.max_accel_xy_mps2:
            a_cmd_L[:2] *= c.max_accel_xy_mps2 / ah
        a_cmd_P = self._C_L_P.T @ a_cmd_L
        return a_cmd_P - G_VEC  # specific thrust that produces a_cmd against gravity

    def _limit_thrust(self, f: np.ndarray) -> np.ndarray:
        p = self.params
        up = max(-f[2], 0.1 * GRAVITY_MPS2)
        horiz = math.hypot(f[0], f[1])
        max_h = up * math.tan(p.max_tilt_rad)
        out = np.array([f[0], f[1], -up])
        if horiz > max_h:
            out[:2] *= max_h / horiz
        n = float(np.linalg.norm(out))
        if n > p.max_thrust_mps2:
            out *= p.max_thrust_mps2 / n
        return out

    # -- one step ----------------------------------------------------------------------------
    def step(
        self,
        dt_s: float,
        velocity_sp_local_ned_mps: np.ndarray | tuple[float, float, float],
        yaw_sp_rad: float | None = None,
        yaw_rate_sp_rps: float | None = None,
        position_sp_local_ned_m: np.ndarray | None = None,
        *,
        accel_sp_local_ned_mps2: np.ndarray | None = None,
        motors_off: bool = False,
    ) -> VehicleTruth:
        p = self.params
        if not dt_s > 0.0:
            raise VehicleConfigError(f"dt_s must be > 0, got {dt_s!r}")
        roll0, pitch0, yaw0 = self._roll, self._pitch, self._yaw
        self._wind_now = self._wind.step(dt_s) * p.wind.shear_factor(-self._p[2])
        v_sp_arr = np.asarray(velocity_sp_local_ned_mps, dtype=float)
        if self._on_ground and v_sp_arr[2] > -0.05:
            motors_off = True  # ground idle: no climb commanded, stay on the skids
        if motors_off:
            f_cmd = np.zeros(3)
            self._vel_int[:] = 0.0
            self._f = np.zeros(3)
        else:
            f_cmd = self._limit_thrust(self._control(dt_s, v_sp_arr, position_sp_local_ned_m, accel_sp_local_ned_mps2))
            alpha = 1.0 - math.exp(-dt_s / p.tau_thrust_s)
            self._f = self._f + alpha * (f_cmd - self._f)
        # yaw: rate command from the local-frame setpoint, first-order rate response
        if yaw_rate_sp_rps is not None:
            r_cmd = yaw_rate_sp_rps
        elif yaw_sp_rad is not None:
            yaw_L = self._yaw + p.local_heading_offset_rad
            r_cmd = p.controller.yaw_gain_per_s * wrap_pi(yaw_sp_rad - yaw_L)
        else:
            r_cmd = 0.0
        r_cmd = min(max(r_cmd, -p.yaw_rate_max_rps), p.yaw_rate_max_rps)
        if self._on_ground and motors_off:
            r_cmd = 0.0
        self._yaw_rate += (1.0 - math.exp(-dt_s / p.tau_yaw_s)) * (r_cmd - self._yaw_rate)
        if self._on_ground and self._f[2] > -GRAVITY_MPS2:
            self._yaw_rate = 0.0  # not light enough to turn on the skids
        self._yaw = wrap_pi(self._yaw + self._yaw_rate * dt_s)

        rel = self._v - self._wind_now
        drag = -p.drag_lin_per_s * rel - p.drag_quad_per_m * float(np.linalg.norm(rel)) * rel
        a = self._f + G_VEC + drag
        if self._on_ground:
            if a[2] >= 0.0:  # pressed onto the ground: the ground reacts
                a = np.zeros(3)
                self._v = np.zeros(3)
            else:
                self._on_ground = False
        v_new = self._v + a * dt_s
        p_new = self._p + v_new * dt_s
        if p_new[2] >= self._z_ground and not self._on_ground:
            if self._was_airborne and self.touchdown_position_m is None:
                self.touchdown_position_m = p_new.copy()
                self.touchdown_position_m[2] = self._z_ground
                self.touchdown_speed_mps = float(v_new[2])
                self.touchdown_t_s = self._t + dt_s
            p_new[2] = self._z_ground
            a = (np.zeros(3) - self._v) / dt_s  # the contact stops the vehicle in this step
            v_new = np.zeros(3)
            self._on_ground = True
        if not self._on_ground and p_new[2] < self._z_ground - 0.05:
            self._was_airborne = True
        self._a, self._v, self._p = a, v_new, p_new

        # attitude from the thrust direction: C_n_b[:, 2] = -f/|f| (thrust along -z_body)
        fn = float(np.linalg.norm(self._f))
        if fn > 1e-6:
            u = rot_z(-self._yaw) @ (-self._f / fn)
            self._roll = math.asin(max(-1.0, min(1.0, -u[1])))
            self._pitch = math.atan2(u[0], u[2])
        self._rates_b = euler_rates_to_body(
            self._roll, self._pitch, (self._roll - roll0) / dt_s, (self._pitch - pitch0) / dt_s,
            wrap_pi(self._yaw - yaw0) / dt_s,
        )
        self._t += dt_s
        return self.truth()
