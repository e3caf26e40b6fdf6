"""A geometric stand-in for the camera + perception path: PoseMeasurements from truth + noise.

Used by fast unit tests and as a cross-check of the rendered path; it sits behind the same
interface the closed loop gives the real pipeline (a PoseMeasurement or None per frame).

Noise model (defaults chosen near the rendered IMU-aided estimator's figures):

- position: white, std ``pos_noise_m + pos_noise_per_m * h`` per horizontal axis, twice that
  vertically; plus the systematic error the IMU-aided estimator gets from the autopilot's
  roll/pitch offset (paper section 5.2): ``h * tan(offset)`` along the tilted axis;
- yaw: white, std ``yaw_noise_rad``;
- visibility: at least one marker centre must lie inside a cone of ``half_fov_rad`` around the
  body's down axis from the camera (``camera_lever_arm_m`` ahead of the body origin) and within
  ``max_range_m``; otherwise no fix;
- the reported covariance is the white part (the estimator cannot know the offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onboard.estimate.ekf_math import c_n_b, wrap_pi
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from sim.vehicle.errors import VehicleConfigError
from sim.vehicle.multicopter import VehicleTruth
from sim.vehicle.sensors import AttitudeSample


@dataclass(frozen=True, kw_only=True)
class GeometricVisionConfig:
    pos_noise_m: float = 0.004
    pos_noise_per_m: float = 0.003
    yaw_noise_rad: float = math.radians(0.3)
    half_fov_rad: float = math.radians(19.0)
    max_range_m: float = 16.0
    camera_lever_arm_m: tuple[float, float, float] = (0.08, 0.0, 0.0)
    marker_xy_m: tuple[tuple[float, float], ...] = ((0.08, 0.0), (0.42, -0.40), (0.46, 0.46), (-0.46, -0.42))
    """Marker centres in P (the default pad's, see protocol.messages.default_pad_info)."""

    def __post_init__(self) -> None:
        for name in ("pos_noise_m", "pos_noise_per_m", "yaw_noise_rad", "half_fov_rad", "max_range_m"):
            if not getattr(self, name) >= 0.0:
                raise VehicleConfigError(f"GeometricVisionConfig.{name} must be >= 0, got {getattr(self, name)}")


class GeometricVision:
    def __init__(self, config: GeometricVisionConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._frame = 0
        self._markers = np.array([[x, y, 0.0] for x, y in config.marker_xy_m])
        self._cos_half_fov = math.cos(config.half_fov_rad)

    def visible(self, truth: VehicleTruth) -> bool:
        C = c_n_b(truth.roll_rad, truth.pitch_rad, truth.yaw_rad)
        cam = truth.position_m + C @ np.array(self.config.camera_lever_arm_m)
        rays = self._markers - cam
        dist = np.linalg.norm(rays, axis=1)
        if float(dist.min()) > self.config.max_range_m:
            return False
        down = C[:, 2]
        cosang = (rays @ down) / np.maximum(dist, 1e-6)
        return bool(np.any((cosang >= self._cos_half_fov) & (dist <= self.config.max_range_m)))

    def measure(self, t_exposure_s: float, truth: VehicleTruth, attitude: AttitudeSample) -> PoseMeasurement | None:
        c = self.config
        self._frame += 1
        h = max(truth.height_m, 0.0)
        noise = self._rng.standard_normal(4)
        if not self.visible(truth):
            return None
        d_roll = attitude.roll_rad - truth.roll_rad
        d_pitch = attitude.pitch_rad - truth.pitch_rad
        # a believed extra pitch (nose up) moves the projected pad forward in S, so the vehicle
        # is believed to be behind its true place; likewise for roll to the right
        sys_s = h * np.array([-math.tan(d_pitch), math.tan(d_roll), 0.0])
        c_psi, s_psi = math.cos(truth.yaw_rad), math.sin(truth.yaw_rad)
        sys_p = np.array([c_psi * sys_s[0] - s_psi * sys_s[1], s_psi * sys_s[0] + c_psi * sys_s[1], 0.0])
        s_xy = c.pos_noise_m + c.pos_noise_per_m * h
        std = np.array([s_xy, s_xy, 2.0 * s_xy])
        pos = truth.position_m + sys_p + std * noise[:3]
        yaw = wrap_pi(truth.yaw_rad + c.yaw_noise_rad * noise[3])
        cov = np.diag(np.concatenate([std ** 2, [c.yaw_noise_rad ** 2]]))
        # the height here is the pattern's alone (no radar in it), as onboard.estimate.imu_aided reports it
        return PoseMeasurement(t_exposure_s=t_exposure_s, position_m=pos, yaw_rad=yaw, cov=cov,
                               method=EstimateMethod.IMU, n_points=4, frame_index=self._frame,
                               extra={"height_vision_m": float(-pos[2]), "sigma_height_vision_m": float(std[2])})
