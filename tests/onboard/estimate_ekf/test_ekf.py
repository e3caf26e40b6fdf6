"""EKF: consistency, gating, latency compensation, outages, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.estimate.ekf import Ekf, EkfConfig, EkfConfigError, InnovationStatus
from onboard.estimate.ekf_math import GRAVITY_MPS2
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from sim.vehicle import (
    AttitudeConfig,
    AutopilotAttitude,
    Imu,
    ImuConfig,
    Multicopter,
    MulticopterParams,
    RadarAltimeter,
    RadarConfig,
    WindConfig,
)
from sim.vehicle.vision import GeometricVision, GeometricVisionConfig

DT_S = 0.01
HOVER_ACCEL_B = np.array([0.0, 0.0, -GRAVITY_MPS2])
POS_STD_M = 0.01


def fix(t_s: float, pos: np.ndarray, yaw: float = 0.0, std_m: float = POS_STD_M, frame: int = -1) -> PoseMeasurement:
    return PoseMeasurement(t_exposure_s=t_s, position_m=np.asarray(pos, dtype=float), yaw_rad=yaw,
                           cov=np.diag([std_m ** 2] * 3 + [math.radians(0.5) ** 2]), method=EstimateMethod.IMU,
                           n_points=4, frame_index=frame)


def fly_simulated(seed: int, duration_s: float = 25.0, delay_s: float = 0.08, tilt_bias: bool = False):
    """Vehicle + sensors + EKF; returns per-step errors and covariances (after 3 s)."""
    rng = np.random.default_rng(seed)
    vehicle = Multicopter(MulticopterParams(wind=WindConfig(mean_north_mps=1.0, gust_std_mps=0.5)), seed=seed,
                          position_m=(0.2, -0.1, -4.0))
    imu = Imu(ImuConfig(), rng)
    att = AutopilotAttitude(AttitudeConfig(tilt_bias_max_rad=math.radians(0.3) if tilt_bias else 0.0), rng)
    radar = RadarAltimeter(RadarConfig(), rng)
    vision = GeometricVision(GeometricVisionConfig(), rng)
    ekf = Ekf(EkfConfig(), 0.0)
    pending: list[tuple[float, PoseMeasurement]] = []
    errors, covs = [], []
    for k in range(1, int(duration_s / DT_S) + 1):
        t = k * DT_S
        truth = vehicle.step(DT_S, (0.3 * math.sin(0.4 * t), 0.3 * math.cos(0.3 * t), 0.0), yaw_rate_sp_rps=0.1,
                             position_sp_local_ned_m=np.array([0.2, -0.1, -4.0]))
        a = att.sample(t, truth)
        s = imu.sample(t, truth)
        if s is not None:
            ekf.predict_imu(t, s.accel_b_mps2, s.gyro_b_rps, a.roll_rad, a.pitch_rad)
        r = radar.sample(t, truth, a.roll_rad, a.pitch_rad)
        if r is not None:
            ekf.update_radar(t, r.height_m)
        if k % 10 == 0:
            m = vision.measure(t, truth, a)
            if m is not None:
                pending.append((t + delay_s, m))
        while pending and pending[0][0] <= t + 1e-9:
            ekf.update_vision(pending.pop(0)[1])
        out = ekf.output(t)
        if t > 3.0:
            errors.append(np.concatenate([out.position_m - truth.position_m, out.velocity_mps - truth.velocity_mps]))
            covs.append(out.cov[:6, :6])
    return np.array(errors), np.array(covs), ekf


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_nees_of_position_and_velocity_is_consistent_on_simulated_flight(seed: int) -> None:
    errors, covs, ekf = fly_simulated(seed)
    nees = np.array([e @ np.linalg.solve(P, e) for e, P in zip(errors, covs)])
    # 6 states: a consistent filter averages 6; allow a conservative filter down to 1/3 and
    # an optimistic one up to 1.7x (samples are strongly correlated in time)
    assert 2.0 < nees.mean() < 10.0, nees.mean()
    assert ekf.counters["vision_rejected_gate"] <= 3
    assert np.sqrt(np.mean(errors[:, :2] ** 2)) < 0.03


def test_gating_rejects_injected_outliers_and_keeps_the_estimate() -> None:
    rng = np.random.default_rng(7)
    ekf = Ekf(EkfConfig(), 0.0)
    truth = np.array([0.1, 0.2, -3.0])
    outliers = accepted_outliers = 0
    for k in range(1, 3001):
        t = k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B + 0.02 * rng.standard_normal(3), 0.001 * rng.standard_normal(3), 0.0, 0.0)
        if k % 10 == 0:
            pos = truth + POS_STD_M * rng.standard_normal(3)
            is_outlier = k > 300 and rng.random() < 0.2
            if is_outlier:
                pos = pos + np.array([rng.uniform(0.3, 2.0), rng.uniform(-1, 1), 0.0])
            inn = ekf.update_vision(fix(t, pos))
            if is_outlier:
                outliers += 1
                accepted_outliers += inn.accepted
                assert inn.status is InnovationStatus.REJECTED_GATE
                assert inn.nis > inn.gate
    out = ekf.output(30.0)
    assert outliers > 30
    assert accepted_outliers == 0
    assert out.counters["vision_rejected_gate"] >= outliers
    assert np.linalg.norm(out.position_m - truth) < 0.02
    assert out.innovations["vision"].residual.shape == (4,)


def test_a_single_outlier_cannot_initialise_the_filter() -> None:
    ekf = Ekf(EkfConfig(), 0.0)
    truth = np.array([0.0, 0.0, -5.0])
    for k in range(1, 201):
        t = k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        if k % 10 == 0:
            pos = truth + np.array([2.0, 1.0, 0.0]) if k == 10 else truth
            ekf.update_vision(fix(t, pos))
    out = ekf.output(2.0)
    assert out.initialised
    assert np.linalg.norm(out.position_m - truth) < 0.02


def run_delayed(latency_compensation: bool, delay_s: float = 0.1, speed_mps: float = 1.0) -> float:
    """Constant-velocity flight with accelerating phases; fixes exact at exposure, arriving late."""
    ekf = Ekf(EkfConfig(latency_compensation=latency_compensation), 0.0)
    pending: list[tuple[float, PoseMeasurement]] = []
    errs = []
    for k in range(1, 2001):
        t = k * DT_S
        # x(t) = speed * sin(0.5 t) / 0.5: acceleration known to the IMU
        acc = -speed_mps * 0.5 * math.sin(0.5 * t)
        pos = np.array([speed_mps * math.sin(0.5 * t) / 0.5, 0.0, -5.0])
        ekf.predict_imu(t, np.array([acc, 0.0, -GRAVITY_MPS2]), np.zeros(3), 0.0, 0.0)
        if k % 10 == 0:
            pending.append((t + delay_s, fix(t, pos, std_m=0.005, frame=k)))
        while pending and pending[0][0] <= t + 1e-9:
            ekf.update_vision(pending.pop(0)[1])
        if t > 3.0:
            errs.append(np.linalg.norm(ekf.output(t).position_m - pos))
    return float(np.sqrt(np.mean(np.square(errs))))


def test_latency_compensation_beats_no_compensation_on_delayed_fixes() -> None:
    with_comp = run_delayed(True)
    without = run_delayed(False)
    assert with_comp < 0.5 * without, (with_comp, without)
    assert with_comp < 0.01


def test_outage_is_bridged_and_reported_as_blind_time() -> None:
    ekf = Ekf(EkfConfig(blind_max_s=1.0), 0.0)
    at_2_5 = None
    for k in range(1, 401):
        t = k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        if k % 10 == 0 and k <= 200:
            ekf.update_vision(fix(t, [0.0, 0.0, -2.0]))
        if k == 250:
            at_2_5 = ekf.output(t)
    assert at_2_5 is not None and at_2_5.healthy and abs(at_2_5.blind_s - 0.5) < 1e-6
    out = ekf.output(4.0)
    assert not out.healthy
    assert abs(out.blind_s - 2.0) < 1e-6
    assert np.linalg.norm(out.position_m - [0.0, 0.0, -2.0]) < 0.05  # IMU carried it
    assert out.cov[0, 0] > at_2_5.cov[0, 0]


def test_repeated_frame_is_rejected_as_stale() -> None:
    ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    m = fix(0.01, [0.0, 0.0, -1.0], frame=5)
    assert ekf.update_vision(m).accepted
    ekf.predict_imu(0.02, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    assert ekf.update_vision(m).status is InnovationStatus.REJECTED_STALE
    assert ekf.counters["vision_rejected_stale"] == 1


def test_radar_update_pulls_the_height() -> None:
    ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    ekf.update_vision(fix(0.01, [0.0, 0.0, -2.0], std_m=0.3))
    for k in range(2, 102):
        t = k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        if k % 5 == 0:
            assert ekf.update_radar(t, 2.3).accepted
    assert abs(ekf.output().height_m - 2.3) < 0.05


def _hover_with_radar(ekf: Ekf, h_m: float, t0: float, n: int, radar: bool = True) -> float:
    for k in range(1, n + 1):
        t = t0 + k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        if radar and k % 5 == 0:
            assert ekf.update_radar(t, h_m).accepted
    return t0 + n * DT_S


def _fused_fix(t_s: float, h_fused: float, h_vision: float, sigma_vision: float, method=EstimateMethod.IMU) -> PoseMeasurement:
    """A fix whose height fused the radar (h_fused, tight) with the pattern's scale (h_vision)."""
    return PoseMeasurement(t_exposure_s=t_s, position_m=np.array([0.0, 0.0, -h_fused]), yaw_rad=0.0,
                           cov=np.diag([0.01 ** 2, 0.01 ** 2, 0.005 ** 2, math.radians(0.5) ** 2]), method=method,
                           n_points=4, extra={"height_vision_m": h_vision, "sigma_height_vision_m": sigma_vision})


def test_with_the_radar_in_the_filter_a_vision_fix_brings_only_its_pattern_height() -> None:
    # the radar says 2.00 m; the fix's height fused that same reading (2.00) with a pattern height of 2.10
    ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    ekf.update_vision(_fused_fix(0.01, 2.0, 2.0, 0.5))
    t = _hover_with_radar(ekf, 2.0, 0.01, 100)
    pz_var_before = ekf.output().cov[2, 2]
    for _ in range(5):
        t = _hover_with_radar(ekf, 2.0, t, 10)
        assert ekf.update_vision(_fused_fix(t, 2.0, 2.10, 0.02)).accepted
    h = ekf.output().height_m
    assert 2.02 < h < 2.10  # pulled towards the pattern height, not pinned to the radar's copy in the fix
    # a fix with no radar-free height adds no height information
    ekf2 = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf2.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    ekf2.update_vision(_fused_fix(0.01, 2.0, 2.0, 0.5))
    t = _hover_with_radar(ekf2, 2.0, 0.01, 100)
    assert abs(ekf2.output().cov[2, 2] - pz_var_before) < 1e-12
    var0 = ekf2.output().cov[2, 2]
    assert ekf2.update_vision(_fused_fix(t + DT_S * 0, 2.0, math.nan, math.nan)).accepted
    assert ekf2.output().cov[2, 2] > 0.9 * var0


def test_without_the_radar_or_for_pnp_the_fix_height_is_taken_as_it_is() -> None:
    for method, radar in ((EstimateMethod.IMU, False), (EstimateMethod.PNP, True)):
        ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
        ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        ekf.update_vision(_fused_fix(0.01, 2.0, 2.0, 0.5, method))
        t = _hover_with_radar(ekf, 2.0, 0.01, 100, radar=radar)
        for _ in range(5):
            t = _hover_with_radar(ekf, 2.0, t, 10, radar=radar)
            assert ekf.update_vision(_fused_fix(t, 2.03, 2.10, 0.02, method)).accepted
        assert 2.02 < ekf.output().height_m < 2.04, method  # the fix's own (tight) height, not the pattern's


def test_a_late_vision_fix_keeps_the_radar_readings_fused_after_its_exposure() -> None:
    ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    ekf.update_vision(_fused_fix(0.01, 2.0, math.nan, math.nan))      # initialised at 2 m, no radar yet
    t = _hover_with_radar(ekf, 2.0, 0.01, 100)
    exposure = t - 0.05
    # the radar jumps to 2.08 m after the exposure of a fix that is still on its way
    for k in range(1, 5):
        ekf.predict_imu(exposure + 0.05 + k * DT_S, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    for k in range(1, 5):
        assert ekf.update_radar(exposure + 0.05 + k * DT_S, 2.08).accepted
    before = ekf.output()
    assert before.height_m > 2.02
    # the late fix brings no height of its own: the height must stay where the radar put it
    assert ekf.update_vision(_fused_fix(exposure, 2.0, math.nan, math.nan)).accepted
    after = ekf.output()
    assert abs(after.height_m - before.height_m) < 0.01
    assert after.cov[2, 2] <= before.cov[2, 2] * 1.01


def test_yaw_innovation_wraps_across_pi() -> None:
    ekf = Ekf(EkfConfig(confirm_fixes=1), 0.0)
    ekf.predict_imu(0.01, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
    ekf.update_vision(fix(0.01, [0.0, 0.0, -1.0], yaw=math.pi - 0.01))
    for k in range(2, 40):
        ekf.predict_imu(k * DT_S, HOVER_ACCEL_B, np.zeros(3), 0.0, 0.0)
        if k % 10 == 0:
            inn = ekf.update_vision(fix(k * DT_S, [0.0, 0.0, -1.0], yaw=-math.pi + 0.01))
            assert inn.accepted
            assert abs(inn.residual[3]) < 0.05
    assert abs(abs(ekf.output().yaw_rad) - math.pi) < 0.02


def test_config_errors_name_the_field() -> None:
    with pytest.raises(EkfConfigError, match="accel_noise_mps2_per_sqrt_hz"):
        EkfConfig(accel_noise_mps2_per_sqrt_hz=-1.0)
    with pytest.raises(EkfConfigError, match="history_s"):
        EkfConfig(history_s=0.05, camera_delay_s=0.08)


def test_after_a_long_outage_with_a_biased_imu_the_camera_takes_over_at_once() -> None:
    # A hover with the accelerometer reading 0.3 m/s^2 too much to the north (a tilt error of
    # ~1.8 deg, as on an autopilot whose attitude is off) after 10 s of fixes have made the filter
    # sure of its bias: 12 s without vision run the prediction some 20 m away at ~3.6 m/s, beyond
    # what its covariance allows, so fixes are gated. The first
    # three fixes that agree with each other must replace the state, velocity included (~0 here,
    # from their slope), at once, not after ten rejections, and the state must not run off again.
    ekf = Ekf(EkfConfig(), 0.0)
    truth = np.array([0.3, -0.2, -8.0])
    biased = HOVER_ACCEL_B + np.array([0.3, 0.0, 0.0])
    statuses = []
    t = 0.0
    for k in range(1, 2601):
        t = k * DT_S
        ekf.predict_imu(t, HOVER_ACCEL_B if t <= 10.0 else biased, np.zeros(3), 0.0, 0.0)
        if k % 10 == 0 and (t <= 10.0 or t > 22.0):
            inn = ekf.update_vision(fix(t, truth, std_m=0.05))
            if t > 22.0:
                statuses.append(inn.status)
        if k == 2200:
            drifted = ekf.output(t)
            assert np.linalg.norm(drifted.position_m[:2] - truth[:2]) > 10.0  # the outage did run away
    assert statuses[:3] == [InnovationStatus.REJECTED_GATE, InnovationStatus.REJECTED_GATE, InnovationStatus.RESET]
    assert ekf.counters["resets"] == 1
    assert all(s is InnovationStatus.ACCEPTED for s in statuses[3:])  # and it holds from then on
    out = ekf.output(t)
    assert np.linalg.norm(out.position_m[:2] - truth[:2]) < 0.1 and out.healthy
