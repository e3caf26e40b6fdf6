"""Perspective-n-Point pose (paper section 4.4, the PnP alternative), 6-DoF.

The pad is planar (all world points at z = 0), so the solver is IPPE (infinitesimal plane-based
pose, ``cv2.SOLVEPNP_IPPE``), which returns both solutions of the planar ambiguity; the one with
the smaller reprojection error is kept and polished with Levenberg-Marquardt
(``cv2.solvePnPRefineLM``). With exactly 3 points SQPnP is used. Camera pose in P from
``X_c = R X_p + t``: ``C_p_c = R^T``, camera at ``-R^T t``; the body follows from the mounting
(``C_p_b = C_p_c C_b_c^T``, body origin = camera - C_p_b r_b_c).

Covariance: ``Sigma_theta = sigma_px^2 (J^T J)^-1`` over (rvec, tvec) with J the projection
Jacobian, mapped to [x, y, z, yaw] of the body by a numerical Jacobian; when the second planar
solution fits the pixels almost as well, the difference between the two is added (the fix may be
the flipped one, which is what makes PnP unreliable far from the pad).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from onboard.camera.model import CameraModel
from onboard.estimate.covariance import EstimatorNoise, symmetrize
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.estimate.projection import euler_from_C_n_b, wrap_pi
from onboard.perception_types import Detection


AMBIGUITY_PX = 0.5


def _body_pose(camera: CameraModel, rvec: np.ndarray, tvec: np.ndarray) -> tuple[np.ndarray, float, float, float]:
    R, _ = cv2.Rodrigues(rvec)
    C_pc = R.T
    cam = -R.T @ tvec.reshape(3)
    C_pb = C_pc @ camera.C_b_c.T
    body = cam - C_pb @ camera.r_b_c_m
    roll, pitch, yaw = euler_from_C_n_b(C_pb)
    return body, roll, pitch, yaw


def solve_pnp(camera: CameraModel, world_m: np.ndarray, image_px: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(rvec, tvec) of the pad in the camera frame, or None."""
    sols = solve_pnp_all(camera, world_m, image_px)
    return None if not sols else sols[0][:2]


def solve_pnp_all(camera: CameraModel, world_m: np.ndarray,
                  image_px: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Every planar solution (rvec, tvec, rms reprojection px), best first, each LM-refined."""
    obj = np.ascontiguousarray(world_m, dtype=np.float64).reshape(-1, 1, 3)
    img = np.ascontiguousarray(image_px, dtype=np.float64).reshape(-1, 1, 2)
    n = len(obj)
    if n < 3:
        return []
    out = []
    try:
        if n == 3:
            ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.dist, flags=cv2.SOLVEPNP_SQPNP)
            cands = [(rvec, tvec)] if ok else []
        else:
            count, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, camera.K, camera.dist, flags=cv2.SOLVEPNP_IPPE)
            cands = list(zip(rvecs, tvecs))[:count]
        for rvec, tvec in cands:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.K, camera.dist, rvec.copy(), tvec.copy())
            if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))) or float(tvec.reshape(3)[2]) <= 0:
                continue
            proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)
            rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
            out.append((rvec.reshape(3), tvec.reshape(3), rms))
    except cv2.error:
        return []
    out.sort(key=lambda t: t[2])
    # both IPPE starts often refine into the same minimum: that is one solution, not an ambiguity
    distinct: list[tuple[np.ndarray, np.ndarray, float]] = []
    for sol in out:
        if not any(np.linalg.norm(sol[0] - o[0]) < 1e-4 and np.linalg.norm(sol[1] - o[1]) < 1e-4 * (1 + np.linalg.norm(o[1]))
                   for o in distinct):
            distinct.append(sol)
    return distinct


def estimate_pnp(detection: Detection, camera: CameraModel, noise: EstimatorNoise | None = None,
                 frame_index: int = -1, t_exposure_s: float | None = None) -> PoseMeasurement | None:
    """6-DoF body pose in P by PnP from an OK detection (>= 3 points), or None."""
    if not detection.ok or detection.n_points < 3:
        return None
    noise = noise or EstimatorNoise()
    world = detection.world_points_m
    img = detection.image_points_px
    sols = solve_pnp_all(camera, world, img)
    if not sols:
        return None
    rvec, tvec, rms = sols[0]
    body, roll, pitch, yaw = _body_pose(camera, rvec, tvec)

    # covariance: projection Jacobian -> (rvec, tvec) -> (x, y, z, yaw)
    _, Jp = cv2.projectPoints(world.reshape(-1, 1, 3), rvec, tvec, camera.K, camera.dist)
    Jt = Jp[:, :6]
    try:
        S_theta = noise.sigma_px ** 2 * np.linalg.inv(Jt.T @ Jt + 1e-12 * np.eye(6))
    except np.linalg.LinAlgError:
        return None
    theta0 = np.concatenate([rvec, tvec])

    def g6(theta: np.ndarray) -> np.ndarray:
        b, r, p, y = _body_pose(camera, theta[:3], theta[3:])
        return np.array([b[0], b[1], b[2], y, r, p])

    def g(theta: np.ndarray) -> np.ndarray:
        return g6(theta)[:4]

    g0 = g(theta0)
    G = np.zeros((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = 1e-6
        diff = g6(theta0 + d) - g6(theta0 - d)
        diff[3:] = wrap_pi(diff[3:])
        G[:, k] = diff / 2e-6
    cov6 = G @ S_theta @ G.T
    cov = cov6[:4, :4]
    sigma_roll, sigma_pitch = float(np.sqrt(max(cov6[4, 4], 0.0))), float(np.sqrt(max(cov6[5, 5], 0.0)))
    # The planar ambiguity: when the other IPPE solution explains the pixels nearly as well
    # (within AMBIGUITY_PX of the best, or 3x its rms), the fix may be the wrong one of the two:
    # widen the covariance to cover the other solution.
    ambiguous = False
    for rv2, tv2, rms2 in sols[1:]:
        if rms2 < 3.0 * rms + AMBIGUITY_PX:
            ambiguous = True
            d = g(np.concatenate([rv2, tv2])) - g0
            d[3] = wrap_pi(d[3])
            cov = cov + np.outer(d, d)
    if not np.all(np.isfinite(cov)):
        return None
    return PoseMeasurement(
        t_exposure_s=detection.t_s if t_exposure_s is None else t_exposure_s,
        position_m=g0[:3].copy(),
        yaw_rad=float(wrap_pi(yaw)),
        cov=symmetrize(cov),
        method=EstimateMethod.PNP,
        n_points=detection.n_points,
        frame_index=frame_index,
        roll_rad=roll,
        pitch_rad=pitch,
        extra={"reproj_px": rms, "solutions": float(len(sols)), "ambiguous": float(ambiguous),
               "second_reproj_px": sols[1][2] if len(sols) > 1 else float("inf"),
               "sigma_roll_rad": sigma_roll, "sigma_pitch_rad": sigma_pitch},
    )
