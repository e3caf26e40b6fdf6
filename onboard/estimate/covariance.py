"""Measurement noise and the covariance of a vision fix.

The numbers an estimator needs to turn pixel noise and geometry into a covariance for the EKF.
Defaults follow the simulation's sensor model (issue 5): pixel noise of the sub-pixel centroids
and ArUco corners about 0.3 px, radar 2 cm + 1 % of the height, attitude 0.1 deg noise plus up to
0.3 deg accelerometer bias (taken together as 0.3 deg, one sigma, per axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class EstimatorNoise:
    sigma_px: float = 0.3
    """Image point noise, one sigma per axis, pixels."""
    sigma_height_m: float = 0.02
    sigma_height_rel: float = 0.01
    """Radar altimeter: sigma = sigma_height_m + sigma_height_rel * height."""
    sigma_att_rad: float = math.radians(0.3)
    """Roll/pitch error (noise and bias) per axis."""

    def __post_init__(self) -> None:
        for name in ("sigma_px", "sigma_height_m", "sigma_height_rel", "sigma_att_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"EstimatorNoise.{name} must be finite and >= 0, got {v!r}")

    def sigma_height_at(self, height_m: float) -> float:
        return self.sigma_height_m + self.sigma_height_rel * abs(height_m)


def symmetrize(P: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Symmetric, with a tiny diagonal floor so the EKF can invert it."""
    P = 0.5 * (P + P.T)
    return P + np.eye(len(P)) * floor
