"""Small rotation helpers shared by the EKF, the guidance and the vehicle simulation.

Conventions (DESIGN.md): ZYX Euler angles roll φ, pitch θ, yaw ψ; ``C_a_b`` maps b-frame vectors
into a. The navigation-like frames here (pad frame P, the autopilot's local NED frame L) are all
z-down, so ``C_n_b = Rz(ψ) @ Ry(θ) @ Rx(φ)`` maps body FRD into them.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY_MPS2 = 9.80665
"""Standard gravity (CGPM 1901)."""


def wrap_pi(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def rot_z(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_2d(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def c_n_b(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Body FRD -> a z-down navigation frame (ZYX)."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def c_s_b(roll_rad: float, pitch_rad: float) -> np.ndarray:
    """Body -> stabilized frame S (body rotated by roll and pitch only)."""
    return c_n_b(roll_rad, pitch_rad, 0.0)


def euler_rates_to_body(roll_rad: float, pitch_rad: float, droll: float, dpitch: float, dyaw: float) -> np.ndarray:
    """Euler angle rates -> body angular rate [p, q, r] (rad/s)."""
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
    return np.array([droll - dyaw * sp, dpitch * cr + dyaw * cp * sr, -dpitch * sr + dyaw * cp * cr])


def yaw_rate_from_body(roll_rad: float, pitch_rad: float, gyro_b_rps: np.ndarray) -> float:
    """ψ̇ = (q sin φ + r cos φ) / cos θ (ZYX kinematics)."""
    return float((gyro_b_rps[1] * math.sin(roll_rad) + gyro_b_rps[2] * math.cos(roll_rad)) / math.cos(pitch_rad))
