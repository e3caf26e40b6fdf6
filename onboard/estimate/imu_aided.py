"""IMU/radar-aided position and yaw (paper eq. 5-10).

Input: the detector's associated points, projected into the stabilized frame S with the radar
height and the autopilot's roll and pitch (eq. 1-4): ``a_i = p_s,i`` (ground point relative to
the body origin, level axes) and their pad-frame positions ``w_i``.

Yaw (eq. 5-8). The paper averages, over the outer blobs, the difference between the angle of
the vector centre -> blob in P and in S. Taken as a plain mean of angles it breaks at +-180 deg;
as a circular mean weighted by the length of the vectors it becomes the 2-D Kabsch solution,
which is what is computed here over all points, centred at their centroids:

    psi = atan2( sum_i (a'_i x w'_i),  sum_i (a'_i . w'_i) ),   a' = a - mean(a), w' = w - mean(w)

(x = 2-D cross product). It is exact with any number of points >= 2 (the 4 ArUco corners alone
give a yaw) and continuous across +-pi.

Position (eq. 9-10): each point gives the body origin as ``w_i - C_p_s(psi) a_i``; the mean
over all points is the fix.

Height (an addition to the paper): the pattern's size in S is proportional to the height used
for the projection, so the least-squares scale ``k`` of the pad pattern (``w' ~ k R a'``) is a
second height measurement from pixels, ``h_v = r_z + k (h - r_z)``, with variance from pixel noise
and the pattern's spread. It is fused with the radar reading by inverse variance (close to the pad
the pattern is far better than the radar's 2 cm + 1 %, far away the radar wins), and the points
are re-projected with the fused height. z = ``-h``. ``fuse_pattern_scale=False`` gives the
paper's radar-only z. ``extra`` carries the radar-free part (``height_vision_m``,
``sigma_height_vision_m``) so that a filter taking the radar as well does not count it twice
(onboard.estimate.ekf).

Covariance, first order: each point's ground error from pixel noise is ``J_i J_i^T sigma_px^2``
(J_i = d p_s / d pixel from the projection); yaw variance ``sum t_i^T S_i t_i / (sum |a'_i|^2)^2``
with t_i the perpendicular of a'_i; the position adds the mean point error, the yaw error times
the lever of the mean point, a common shift ``h * sigma_att`` from attitude error and the radar
scale error along the mean point.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.camera.model import CameraModel
from onboard.estimate.covariance import EstimatorNoise, symmetrize
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.estimate.projection import C_s_b, ground_jacobian_px, wrap_pi
from onboard.perception_types import Detection


# The pattern-scale height assumes only pixel noise; model errors (centroid bias of the plate, blur)
# are covered by inflating its sigma.
VISION_HEIGHT_INFLATION = 2.0


def yaw_from_points(a_s: np.ndarray, w_p: np.ndarray) -> float:
    """Yaw of S relative to P from matched 2-D points (circular mean of eq. 8, Kabsch form)."""
    a = a_s - a_s.mean(axis=0)
    w = w_p - w_p.mean(axis=0)
    m = a.T @ w                  # [[sum ax wx, sum ax wy], [sum ay wx, sum ay wy]]
    return math.atan2(float(m[0, 1] - m[1, 0]), float(m[0, 0] + m[1, 1]))


def estimate_imu_aided(detection: Detection, camera: CameraModel, noise: EstimatorNoise | None = None,
                       frame_index: int = -1, t_exposure_s: float | None = None,
                       fuse_pattern_scale: bool = True) -> PoseMeasurement | None:
    """Position and yaw of the body in P from an OK detection, or None (fewer than 2 points)."""
    if not detection.ok or detection.n_points < 2:
        return None
    noise = noise or EstimatorNoise()
    a = detection.points_s_m[:, :2]
    w = detection.world_points_m[:, :2]
    uv = detection.image_points_px
    kinds = [getattr(k, "value", k) for k in detection.point_kinds]
    corner = np.array([k == "aruco_corner" for k in kinds], dtype=bool)
    n_corner = int(corner.sum())
    if len(corner) == len(a) and n_corner == 4 and len(a) - n_corner >= 2:
        # With blobs in view, the ArUco plate enters as its centre (mean of the corners): corner
        # refinement pulls corners slightly inwards, which cancels in the mean but would bias the
        # pattern scale; the corners' short baselines add nothing to yaw next to the blobs.
        # One matrix product: row 0 the corners' mean, then the other points.
        others = np.flatnonzero(~corner)
        M = np.zeros((1 + len(others), len(a)))
        M[0, corner] = 0.25
        M[np.arange(1, 1 + len(others)), others] = 1.0
        a, w, uv = M @ a, M @ w, M @ uv
    if not (np.isfinite(a).all() and np.isfinite(w).all()):
        return None
    # centred point sets and their 2x2 cross moment: yaw (Kabsch), pattern scale and spread all follow
    abar, wbar = a.mean(axis=0), w.mean(axis=0)
    ac, wc = a - abar, w - wbar
    spread = float((ac * ac).sum())
    if spread < 1e-8:
        return None
    m = ac.T @ wc
    dot, cross = float(m[0, 0] + m[1, 1]), float(m[0, 1] - m[1, 0])
    psi = math.atan2(cross, dot)                                        # = yaw_from_points(a, w)
    c, s = math.cos(psi), math.sin(psi)
    h_radar = detection.height_m
    h = h_radar
    n = len(a)
    sh_radar = noise.sigma_height_at(h_radar)
    sh = sh_radar
    h_vision = math.nan
    sv = math.nan
    if fuse_pattern_scale and n >= 2:
        # The pattern's size in S scales with the height used for the projection: a second, independent
        # height from pixels (least-squares scale k of the pad pattern, w' ~ k R a'), fused with the radar.
        k = (c * dot + s * cross) / spread                              # sum w'.(R a') / sum |a'|^2
        r_s = C_s_b(detection.roll_rad, detection.pitch_rad) @ camera.r_b_c_m   # camera in S
        r_z = float(r_s[2])
        if 0.5 < k < 2.0 and h_radar - r_z > 0.05:
            h_vision = r_z + k * (h_radar - r_z)
            sigma_ground_m = noise.sigma_px * (h_radar - r_z) / camera.focal_px
            sv = VISION_HEIGHT_INFLATION * (h_radar - r_z) * sigma_ground_m / math.sqrt(spread) + 1e-6
            wr, wv = 1.0 / sh_radar ** 2, 1.0 / sv ** 2
            h = (wr * h_radar + wv * h_vision) / (wr + wv)
            sh = math.sqrt(1.0 / (wr + wv))
            # p_s,xy - r_s,xy is proportional to (h - r_z): re-project with the fused height
            scale = (h - r_z) / (h_radar - r_z)
            abar = r_s[:2] + (abar - r_s[:2]) * scale
            ac = ac * scale
            spread *= scale * scale
    R = np.array([[c, -s], [s, c]])
    xy = wbar - R @ abar                                                # eq. 9-10: mean of w_i - R a_i

    # covariance: per-point ground covariance S_i = J_i J_i^T sigma_px^2
    J = ground_jacobian_px(camera, uv, h, detection.roll_rad, detection.pitch_rad)
    sp2 = noise.sigma_px ** 2
    t = np.column_stack([-ac[:, 1], ac[:, 0]])                          # perpendicular of a'_i
    Jt = np.einsum("nji,nj->ni", J, t)                                  # J_i^T t_i
    var_psi = sp2 * float((Jt * Jt).sum()) / spread ** 2                # sum t^T S t / spread^2
    S_sum = sp2 * np.einsum("nij,nkj->ik", J, J)                        # sum_i S_i
    lever = np.array([-s * abar[0] - c * abar[1], c * abar[0] - s * abar[1]])   # dR/dpsi abar; d p / d psi = -lever
    P_xy = R @ (S_sum / n ** 2) @ R.T + np.outer(lever, lever) * var_psi
    P_xy += np.eye(2) * (h * noise.sigma_att_rad) ** 2
    g = R @ abar / max(h, 1e-3)
    P_xy += np.outer(g, g) * sh ** 2
    cov = np.zeros((4, 4))
    cov[:2, :2] = P_xy
    cov[2, 2] = sh ** 2
    cov[3, 3] = var_psi
    cov[:2, 3] = cov[3, :2] = -lever * var_psi
    return PoseMeasurement(
        t_exposure_s=detection.t_s if t_exposure_s is None else t_exposure_s,
        position_m=np.array([xy[0], xy[1], -h]),
        yaw_rad=float(wrap_pi(psi)),
        cov=symmetrize(cov),
        method=EstimateMethod.IMU,
        n_points=n,
        frame_index=frame_index,
        roll_rad=None,
        pitch_rad=None,
        extra={"sigma_yaw_rad": math.sqrt(var_psi), "height_radar_m": h_radar, "height_vision_m": h_vision,
               "sigma_height_vision_m": sv},
    )
