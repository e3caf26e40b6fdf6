"""Rotations and the projection of image points onto the pad plane (paper eq. 1-4).

Euler angles are ZYX (yaw psi, pitch theta, roll phi), DESIGN.md names (the paper swaps the
letters for roll and pitch; we do not)::

    C_n_b(phi, theta, psi) = Rz(psi) Ry(theta) Rx(phi)        body -> pad/navigation frame
    C_s_b(phi, theta)      = Ry(theta) Rx(phi)                body -> stabilized frame S

Projection of pixel (u, v) (eq. 1-4), for a camera at lever arm r_b_c in the body frame::

    p~c*  = K^-1 [u, v, 1]^T, then lens distortion removed -> d_c = [x, y, 1]   (eq. 2)
    d_s   = C_s_b C_b_c d_c                                                     (eq. 4, direction)
    r_s   = C_s_b r_b_c                                                         (camera in S)
    p_s   = r_s + t d_s   with  t = (h - r_s,z) / d_s,z                          (eq. 3, per ray)

``h`` is the height of the body origin above the pad plane (the radar altimeter reading; S has
z down, so the plane is z_s = +h). Instead of one depth ``h_z`` for all points (eq. 3), each ray
is intersected with the plane, which stays exact when the vehicle is tilted. ``p_s`` is the
ground point relative to the body origin, in S (x forward-level, y right-level, z down).
"""

from __future__ import annotations

import math

import numpy as np

from onboard.camera.model import CameraModel
from onboard.estimate.ekf_math import c_n_b, c_s_b, wrap_pi as _wrap_pi_scalar


# The rotations are those of onboard.estimate.ekf_math (closed form), under the names used here.
C_s_b = c_s_b
"""Body -> stabilized frame: roll and pitch only, ``Ry(pitch) @ Rx(roll)``."""
C_n_b = c_n_b
"""Body -> pad frame P (ZYX Euler), ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""


def euler_from_C_n_b(C: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a body -> navigation rotation (ZYX)."""
    pitch = -math.asin(max(-1.0, min(1.0, float(C[2, 0]))))
    roll = math.atan2(float(C[2, 1]), float(C[2, 2]))
    yaw = math.atan2(float(C[1, 0]), float(C[0, 0]))
    return roll, pitch, yaw


def wrap_pi(a_rad: float | np.ndarray) -> float | np.ndarray:
    """Wrap to (-pi, pi]."""
    if isinstance(a_rad, (float, int)):
        return _wrap_pi_scalar(float(a_rad))
    w = np.mod(np.asarray(a_rad) + math.pi, 2.0 * math.pi) - math.pi
    w = np.where(w <= -math.pi, w + 2.0 * math.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def rays_s(camera: CameraModel, uv_px: np.ndarray, roll_rad: float, pitch_rad: float) -> np.ndarray:
    """Unit-free ray directions d_s (N, 3) of pixels in the stabilized frame (eq. 2 and 4)."""
    n = camera.undistort_px(uv_px)
    R = C_s_b(roll_rad, pitch_rad) @ camera.C_b_c
    return n @ R[:, :2].T + R[:, 2]   # R [x, y, 1]


def project_to_plane(camera: CameraModel, uv_px: np.ndarray, height_m: float, roll_rad: float,
                     pitch_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Ground points p_s (N, 3) relative to the body origin in S, and a validity mask (N,).

    A ray that does not point below the horizon (d_s,z <= 1e-6) or meets the plane behind the
    camera is invalid (its row is NaN).
    """
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    Csb = C_s_b(roll_rad, pitch_rad)
    R = Csb @ camera.C_b_c
    d = camera.undistort_px(uv) @ R[:, :2].T + R[:, 2]   # eq. 2 and 4: d_s = C_s_b C_b_c [x, y, 1]
    r = Csb @ camera.r_b_c_m
    dz = d[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height_m - r[2]) / dz
    ok = (dz > 1e-6) & (t > 0)
    p = r + t[:, None] * d
    if not ok.all():
        p[~ok] = np.nan
    return p, ok


def ground_jacobian_px(camera: CameraModel, uv_px: np.ndarray, height_m: float, roll_rad: float,
                       pitch_rad: float, step_px: float = 0.5) -> np.ndarray:
    """d(p_s,xy)/d(u,v) for each point, (N, 2, 2) metres per pixel, by central differences."""
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    n = len(uv)
    offs = np.array([[step_px, 0.0], [-step_px, 0.0], [0.0, step_px], [0.0, -step_px]])
    pts = (uv[:, None, :] + offs[None, :, :]).reshape(-1, 2)
    p, _ = project_to_plane(camera, pts, height_m, roll_rad, pitch_rad)
    p = p[:, :2].reshape(n, 4, 2)
    J = np.empty((n, 2, 2))
    J[:, :, 0] = (p[:, 0] - p[:, 1]) / (2 * step_px)
    J[:, :, 1] = (p[:, 2] - p[:, 3]) / (2 * step_px)
    return J


def project_pad_points(camera: CameraModel, points_p: np.ndarray, position_m: np.ndarray, roll_rad: float,
                       pitch_rad: float, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Pad-frame points (N, 3) -> pixels (N, 2) for a body pose in P; mask of points in front."""
    C_pb = C_n_b(roll_rad, pitch_rad, yaw_rad)
    C_pc = C_pb @ camera.C_b_c
    cam = np.asarray(position_m, dtype=np.float64) + C_pb @ camera.r_b_c_m
    p_c = (np.asarray(points_p, dtype=np.float64).reshape(-1, 3) - cam) @ C_pc  # = C_c_p (p - cam)
    front = p_c[:, 2] > 1e-6
    uv = np.full((len(p_c), 2), np.nan)
    if np.any(front):
        uv[front] = camera.project_c(p_c[front])
    return uv, front
