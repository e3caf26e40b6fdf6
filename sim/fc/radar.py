"""The simulated TI mmWave radar (``tland sim-fc --radar-pty``): the demo's ground detections.

One SDK 3.x out-of-box demo frame (``onboard.radar.encode_frame``) per call, from the true height
and attitude. Radar axes as in :mod:`onboard.radar`: y along the boresight (mounted looking down),
x to the vehicle's right, z to its front. Model::

    u      = nadir in radar axes = (sin(roll) cos(pitch), cos(roll) cos(pitch), -sin(pitch))   (1)
    r_i    = d_bin * round(h / d_bin + e_i),   e_i ~ N(0, range_noise_bins^2)                 (2)
    p_i    = r_i * rot(u, a_i, b_i),           a_i, b_i ~ N(0, angle_noise_rad^2)             (3)
    n      ~ U{points_min .. points_max} detections, SNR ~ U[snr_min_db, snr_max_db]

(1) the nearest ground point of a level ground plane lies along the vertical whatever the tilt,
at the perpendicular distance h; (2) the demo reports a detection's range at its range bin
(rangeIdx * rangeStep), so ranges are bin-quantised, the bin taken as the altimeter's default when
no ``.cfg`` is given (0.044 m); (3) its angle comes from the angle-FFT peak, near the direction
of the ground's strongest (nearest) return with a small error in azimuth and elevation.

The earlier model spread the points uniformly over a 10 deg cone with a range error of
0.02 m + 1 % of the height: at 15 m that puts detections up to 2.6 m apart sideways, beyond the
altimeter's 3-D cluster link (0.5 m + 0.05 * range = 1.25 m at 15 m), and with its default 20 dB
SNR a lone point is not enough (25 dB): 15 % of the frames at 15 m (21 % at 20 m) had no
consistent group and read NO_RETURN. A real extended ground return is not resolved into a ring
of points by a 15 deg azimuth resolution; its angle estimate sits near the nadir.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onboard.radar import DEFAULT_RANGE_BIN_M, EncodePoint, FrameSpec, SdkFormat, encode_frame


@dataclass(frozen=True, kw_only=True)
class GroundReturnModel:
    range_bin_m: float = DEFAULT_RANGE_BIN_M
    """Bin spacing the ranges are quantised to (m)."""
    range_noise_bins: float = 0.3
    """Range error before quantisation, in bins (1 sigma)."""
    angle_noise_rad: float = math.radians(1.5)
    """Azimuth and elevation error of each detection (1 sigma)."""
    points_min: int = 3
    points_max: int = 5
    snr_min_db: float = 15.0
    snr_max_db: float = 30.0
    min_range_m: float = 0.1
    max_range_m: float = 40.0
    """Outside [min_range_m, max_range_m] the frame has no detections."""

    def __post_init__(self) -> None:
        if self.range_bin_m <= 0.0 or self.range_noise_bins < 0.0 or self.angle_noise_rad < 0.0:
            raise ValueError("GroundReturnModel: range_bin_m must be > 0, range_noise_bins and angle_noise_rad >= 0")
        if not 1 <= self.points_min <= self.points_max:
            raise ValueError(f"GroundReturnModel: need 1 <= points_min <= points_max, got {self.points_min}, "
                             f"{self.points_max}")


def nadir_radar(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """The vertical (down) in radar axes, eq. (1)."""
    return np.array([math.sin(roll_rad) * math.cos(pitch_rad),  # right
                     math.cos(roll_rad) * math.cos(pitch_rad),  # boresight
                     -math.sin(pitch_rad)])  # front


def ground_points(height_m: float, roll_rad: float, pitch_rad: float, down_mps: float, rng: np.random.Generator,
                  model: GroundReturnModel) -> list[EncodePoint]:
    """The detections of one frame, eqs. (1)-(3) (none outside the model's range)."""
    if not model.min_range_m <= height_m <= model.max_range_m:
        return []
    u = nadir_radar(roll_rad, pitch_rad)
    az0 = math.atan2(u[0], u[1])
    el0 = math.asin(max(-1.0, min(1.0, u[2])))
    pts = []
    for _ in range(int(rng.integers(model.points_min, model.points_max + 1))):
        r_m = model.range_bin_m * round(height_m / model.range_bin_m + model.range_noise_bins * rng.standard_normal())
        r_m = max(r_m, model.range_bin_m)
        az = az0 + model.angle_noise_rad * rng.standard_normal()
        el = el0 + model.angle_noise_rad * rng.standard_normal()
        pts.append(EncodePoint(x_m=r_m * math.cos(el) * math.sin(az), y_m=r_m * math.cos(el) * math.cos(az),
                               z_m=r_m * math.sin(el), velocity_mps=-down_mps,  # closing on the ground: negative
                               snr_db=float(rng.uniform(model.snr_min_db, model.snr_max_db))))
    return pts


def ground_frame(frame_number: int, height_m: float, roll_rad: float, pitch_rad: float, down_mps: float,
                 rng: np.random.Generator, model: GroundReturnModel | None = None) -> bytes:
    """One SDK 3.x demo frame of the ground return, as the data UART sends it."""
    pts = ground_points(height_m, roll_rad, pitch_rad, down_mps, rng, model or GroundReturnModel())
    return encode_frame(FrameSpec(frame_number=frame_number, fmt=SdkFormat.V3, points=pts))
