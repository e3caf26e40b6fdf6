"""What the perception estimators hand to the EKF.

A :class:`PoseMeasurement` is one vision fix of the vehicle (body origin) in the pad frame P
(x pad-north, y right, z down: on the pad z = 0, in flight z < 0) and its yaw, stamped at the
frame's exposure time, with a covariance derived from pixel noise and geometry.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class EstimateMethod(enum.Enum):
    IMU = "imu"  # IMU/radar-aided: roll/pitch from the autopilot, height from the radar (eq. 5-10)
    PNP = "pnp"  # cv2.solvePnP, 6-DoF


@dataclass(frozen=True, kw_only=True)
class PoseMeasurement:
    t_exposure_s: float
    """Monotonic time (the process clock) at which the frame was exposed."""
    position_m: np.ndarray
    """(3,) body origin in P: x forward/pad-north, y right, z down."""
    yaw_rad: float
    """Body yaw relative to the pad's x axis, wrapped to (-pi, pi]."""
    cov: np.ndarray
    """(4, 4) covariance of [x, y, z, yaw] in m^2 and rad^2."""
    method: EstimateMethod
    n_points: int
    """Image points that went into the fix (ArUco corners count 4, each blob 1)."""
    frame_index: int = -1
    roll_rad: float | None = None
    pitch_rad: float | None = None
    """Only the PnP method estimates roll and pitch itself."""
    extra: dict[str, float] = field(default_factory=dict)
