"""Estimators against closed-form cases: synthetic detections from exact projections."""

import math

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.detect import Detection, DetectionMode, DetectStatus, PointKind
from onboard.estimate.covariance import EstimatorNoise
from onboard.estimate.imu_aided import estimate_imu_aided, yaw_from_points
from onboard.estimate.pnp import estimate_pnp
from onboard.estimate.projection import project_pad_points, project_to_plane

WORLD = np.array([[0.08, 0.0, 0.0], [0.42, -0.40, 0.0], [0.46, 0.46, 0.0], [-0.46, -0.42, 0.0]])


def synthetic_detection(cam, pos, roll, pitch, yaw, world=WORLD, noise_px=0.0, seed=0, height_m=None):
    uv, front = project_pad_points(cam, world, np.asarray(pos, float), roll, pitch, yaw)
    assert front.all()
    uv = uv + np.random.default_rng(seed).normal(0.0, noise_px, uv.shape) if noise_px else uv
    h = -pos[2] if height_m is None else height_m
    p_s, ok = project_to_plane(cam, uv, h, roll, pitch)
    assert ok.all()
    return Detection(t_s=1.5, mode=DetectionMode.BLOBS, status=DetectStatus.OK, reason="synthetic", height_m=h,
                     roll_rad=roll, pitch_rad=pitch, image_points_px=uv, marker_ids=np.arange(len(world)),
                     point_kinds=[PointKind.BLOB] * len(world), world_points_m=world, points_s_m=p_s)


@pytest.mark.parametrize("yaw_deg", [0.0, 37.0, 179.5, -179.5, 180.0, -90.0])
def test_imu_aided_recovers_yaw_and_position_exactly_from_exact_points(yaw_deg):
    cam = boson640()
    pos = (0.3, -0.2, -6.0)
    det = synthetic_detection(cam, pos, 0.05, -0.03, math.radians(yaw_deg))
    m = estimate_imu_aided(det, cam)
    assert m is not None
    err_yaw = (m.yaw_rad - math.radians(yaw_deg) + math.pi) % (2 * math.pi) - math.pi
    assert abs(err_yaw) < 1e-9
    assert np.allclose(m.position_m, pos, atol=1e-6)
    assert -math.pi < m.yaw_rad <= math.pi
    assert m.t_exposure_s == 1.5 and m.n_points == 4


def test_yaw_is_continuous_across_plus_minus_pi():
    cam = boson640()
    yaws = []
    for yaw_deg in np.linspace(178.0, 182.0, 9):
        det = synthetic_detection(cam, (0.0, 0.0, -4.0), 0.0, 0.0, math.radians(yaw_deg))
        yaws.append(estimate_imu_aided(det, cam).yaw_rad)
    steps = np.diff(np.unwrap(yaws))
    assert np.allclose(steps, math.radians(0.5), atol=1e-9)


def test_yaw_from_points_is_a_circular_mean_not_an_arithmetic_one():
    # two vectors at +179 and -179 deg relative to their world counterparts: the mean is 180, not 0
    a = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    psi = math.radians(179.0)
    R = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
    w = a @ R.T
    assert yaw_from_points(a, w) == pytest.approx(psi)
    assert yaw_from_points(a, a @ np.array([[math.cos(-psi), -math.sin(-psi)], [math.sin(-psi), math.cos(-psi)]]).T) == pytest.approx(-psi)


def test_height_error_is_corrected_by_the_pattern_scale_close_to_the_pad():
    cam = boson640()
    pos = (0.05, 0.02, -1.5)
    det = synthetic_detection(cam, pos, 0.0, 0.0, 0.4, height_m=1.5 * 1.04)  # radar reads 4 % high
    fused = estimate_imu_aided(det, cam)
    radar_only = estimate_imu_aided(det, cam, fuse_pattern_scale=False)
    assert abs(radar_only.position_m[2] - pos[2]) == pytest.approx(0.06, abs=1e-6)
    assert abs(fused.position_m[2] - pos[2]) < 0.01
    assert abs(fused.position_m[0] - pos[0]) < abs(radar_only.position_m[0] - pos[0]) + 1e-9


def test_imu_covariance_grows_with_height_and_pixel_noise():
    cam = boson640()
    covs = {}
    for h in (3.0, 12.0):
        det = synthetic_detection(cam, (0.0, 0.0, -h), 0.0, 0.0, 0.2)
        covs[h] = estimate_imu_aided(det, cam).cov
    assert covs[12.0][0, 0] > 4 * covs[3.0][0, 0]
    assert covs[12.0][3, 3] > covs[3.0][3, 3]
    det = synthetic_detection(cam, (0.0, 0.0, -6.0), 0.0, 0.0, 0.2)
    low = estimate_imu_aided(det, cam, EstimatorNoise(sigma_px=0.1, sigma_att_rad=0.0)).cov
    high = estimate_imu_aided(det, cam, EstimatorNoise(sigma_px=1.0, sigma_att_rad=0.0)).cov
    assert high[3, 3] == pytest.approx(100 * low[3, 3], rel=0.05)  # yaw variance ~ sigma_px^2
    assert np.all(np.linalg.eigvalsh(high) > 0)


def test_imu_covariance_matches_monte_carlo_yaw_scatter():
    cam = boson640()
    sigma_px = 0.5
    yaws = []
    for seed in range(200):
        det = synthetic_detection(cam, (0.1, 0.0, -8.0), 0.0, 0.0, 1.0, noise_px=sigma_px, seed=seed)
        m = estimate_imu_aided(det, cam, EstimatorNoise(sigma_px=sigma_px, sigma_att_rad=0.0))
        yaws.append(m.yaw_rad)
    predicted = math.sqrt(m.cov[3, 3])
    assert np.std(yaws) == pytest.approx(predicted, rel=0.3)


def test_pnp_recovers_the_six_dof_pose():
    cam = boson640()
    pos = (0.2, -0.1, -2.0)
    world = np.vstack([WORLD, [[0.13, -0.05, 0.0], [0.13, 0.05, 0.0], [0.03, 0.05, 0.0], [0.03, -0.05, 0.0]]])
    det = synthetic_detection(cam, pos, 0.04, -0.06, 2.5, world=world)
    m = estimate_pnp(det, cam)
    assert m is not None
    assert np.allclose(m.position_m, pos, atol=1e-5)
    assert m.yaw_rad == pytest.approx(2.5, abs=1e-6)
    assert (m.roll_rad, m.pitch_rad) == pytest.approx((0.04, -0.06), abs=1e-6)
    assert m.cov.shape == (4, 4) and np.all(np.linalg.eigvalsh(m.cov) > 0)


def test_estimators_refuse_a_failed_detection():
    cam = boson640()
    det = Detection(t_s=0.0, mode=DetectionMode.BLOBS, status=DetectStatus.NOT_FOUND, reason="x", height_m=3.0,
                    roll_rad=0.0, pitch_rad=0.0)
    assert estimate_imu_aided(det, cam) is None
    assert estimate_pnp(det, cam) is None
