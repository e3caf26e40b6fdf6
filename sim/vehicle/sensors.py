"""Sensor models: IMU, radar altimeter, and the autopilot's attitude output.

Each model has a frozen config with the noise figures, a generator seeded by the caller, and
``sample(t_s, truth) -> sample | None``: ``None`` when the sensor is not due at ``t_s`` (its own
rate, phase-locked to the first call) or when it dropped the sample. Noise model (defaults):

- IMU at 100 Hz: accelerometer white noise 0.03 m/s^2 per sample, constant bias drawn per run
  with std 0.05 m/s^2 per axis; gyroscope white noise 0.002 rad/s, bias std 0.002 rad/s.
- Radar altimeter (TI IWR1443 class, paper section 5.1) at 20 Hz: range along the body z axis
  to the ground plane, noise 2 cm + 1 % of range, dropout probability 2 % per sample, no
  returns below 5 cm or above 40 m.
- Attitude from the autopilot (at IMU rate): true roll/pitch plus a constant offset from its
  accelerometer calibration (magnitude up to ``tilt_bias_max_rad`` = 0.3 deg, random
  direction, per run; the paper's section 5.2 names this as the source of the height-growing
  position error) plus white noise 0.1 deg; yaw in the autopilot's local frame plus 0.2 deg noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.vehicle.errors import VehicleConfigError
from sim.vehicle.multicopter import VehicleTruth


class _Rate:
    """Phase-locked sample clock (tolerant to float time steps)."""

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz > 0.0:
            raise VehicleConfigError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.period_s = 1.0 / rate_hz
        self._next: float | None = None

    def due(self, t_s: float) -> bool:
        if self._next is None:
            self._next = t_s
        if t_s + 1e-9 >= self._next:
            self._next += self.period_s
            if self._next <= t_s:  # caller skipped ahead: re-lock
                self._next = t_s + self.period_s
            return True
        return False


@dataclass(frozen=True, kw_only=True)
class ImuConfig:
    rate_hz: float = 100.0
    accel_noise_mps2: float = 0.03
    accel_bias_std_mps2: float = 0.05
    gyro_noise_rps: float = 0.002
    gyro_bias_std_rps: float = 0.002

    def __post_init__(self) -> None:
        for name in ("accel_noise_mps2", "accel_bias_std_mps2", "gyro_noise_rps", "gyro_bias_std_rps"):
            if getattr(self, name) < 0.0:
                raise VehicleConfigError(f"ImuConfig.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, kw_only=True)
class ImuSample:
    t_s: float
    accel_b_mps2: np.ndarray
    gyro_b_rps: np.ndarray


class Imu:
    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._rate = _Rate(config.rate_hz)
        self.accel_bias_mps2 = config.accel_bias_std_mps2 * rng.standard_normal(3)
        self.gyro_bias_rps = config.gyro_bias_std_rps * rng.standard_normal(3)

    def sample(self, t_s: float, truth: VehicleTruth) -> ImuSample | None:
        if not self._rate.due(t_s):
            return None
        c = self.config
        return ImuSample(
            t_s=t_s,
            accel_b_mps2=truth.specific_force_b_mps2 + self.accel_bias_mps2 + c.accel_noise_mps2 * self._rng.standard_normal(3),
            gyro_b_rps=truth.angular_rate_b_rps + self.gyro_bias_rps + c.gyro_noise_rps * self._rng.standard_normal(3),
        )


@dataclass(frozen=True, kw_only=True)
class RadarConfig:
    rate_hz: float = 20.0
    noise_m: float = 0.02
    noise_fraction: float = 0.01
    dropout_probability: float = 0.02
    min_range_m: float = 0.05
    max_range_m: float = 40.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.dropout_probability <= 1.0:
            raise VehicleConfigError(f"RadarConfig.dropout_probability must be in [0, 1], got {self.dropout_probability}")
        if self.noise_m < 0.0 or self.noise_fraction < 0.0:
            raise VehicleConfigError("RadarConfig.noise_m and noise_fraction must be >= 0")


@dataclass(frozen=True, kw_only=True)
class RadarSample:
    t_s: float
    range_m: float
    """Slant range along the body z axis to the ground plane."""
    height_m: float
    """Range times cos(roll) cos(pitch) with the autopilot's attitude: the vertical height."""


class RadarAltimeter:
    def __init__(self, config: RadarConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._rate = _Rate(config.rate_hz)
        self.forced_dropout = False
        """Set by fault scenarios: no returns while True."""

    def sample(self, t_s: float, truth: VehicleTruth, roll_rad: float | None = None,
               pitch_rad: float | None = None) -> RadarSample | None:
        if not self._rate.due(t_s):
            return None
        c = self.config
        drop = self._rng.random() < c.dropout_probability
        noise = self._rng.standard_normal()
        if drop or self.forced_dropout:
            return None
        tilt = math.cos(truth.roll_rad) * math.cos(truth.pitch_rad)  # the pad and the ground are one plane
        true_range = truth.height_m / max(tilt, 0.2)
        if not c.min_range_m <= true_range <= c.max_range_m:
            return None
        rng_m = true_range + (c.noise_m + c.noise_fraction * true_range) * noise
        r = truth.roll_rad if roll_rad is None else roll_rad
        p = truth.pitch_rad if pitch_rad is None else pitch_rad
        return RadarSample(t_s=t_s, range_m=rng_m, height_m=rng_m * math.cos(r) * math.cos(p))


@dataclass(frozen=True, kw_only=True)
class AttitudeConfig:
    tilt_bias_max_rad: float = math.radians(0.3)
    tilt_noise_rad: float = math.radians(0.1)
    yaw_noise_rad: float = math.radians(0.2)

    def __post_init__(self) -> None:
        for name in ("tilt_bias_max_rad", "tilt_noise_rad", "yaw_noise_rad"):
            if getattr(self, name) < 0.0:
                raise VehicleConfigError(f"AttitudeConfig.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, kw_only=True)
class AttitudeSample:
    t_s: float
    roll_rad: float
    pitch_rad: float
    yaw_local_rad: float


class AutopilotAttitude:
    """Roll/pitch as the autopilot reports them (biased by its accelerometer offsets)."""

    def __init__(self, config: AttitudeConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        mag = config.tilt_bias_max_rad * math.sqrt(rng.random())  # uniform over the disc
        ang = 2.0 * math.pi * rng.random()
        self.roll_bias_rad = mag * math.cos(ang)
        self.pitch_bias_rad = mag * math.sin(ang)

    def sample(self, t_s: float, truth: VehicleTruth) -> AttitudeSample:
        c = self.config
        n = self._rng.standard_normal(3)
        return AttitudeSample(
            t_s=t_s,
            roll_rad=truth.roll_rad + self.roll_bias_rad + c.tilt_noise_rad * n[0],
            pitch_rad=truth.pitch_rad + self.pitch_bias_rad + c.tilt_noise_rad * n[1],
            yaw_local_rad=truth.yaw_local_rad + c.yaw_noise_rad * n[2],
        )
