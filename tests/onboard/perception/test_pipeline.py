"""Perception: detector + estimator, repeated (frozen) frames."""

import math

import numpy as np

from onboard.estimate.measurement import EstimateMethod
from onboard.perception import Perception

from .conftest import BACKGROUND_C, pose


def test_imu_and_pnp_measurements_are_close_to_the_truth(camera, pad, renderer, temps):
    for method, tol_m, tol_deg in ((EstimateMethod.IMU, 0.01, 0.2), (EstimateMethod.PNP, 0.05, 1.0)):
        per = Perception(camera, pad, method)
        for k, h in enumerate((0.7, 2.0, 5.0)):
            p = pose(h, x_m=0.0, y_m=0.0) if h < 1 else pose(h)
            res = per.process(renderer.render(p, temps, BACKGROUND_C), 10.0 + k, h, p.roll_rad, p.pitch_rad)
            m = res.measurement
            assert m is not None, res.reason
            assert m.method is method and m.t_exposure_s == 10.0 + k
            assert np.linalg.norm(m.position_m - p.position_m) < tol_m, (method, h, m.position_m)
            assert abs(math.degrees((m.yaw_rad - p.yaw_rad + math.pi) % (2 * math.pi) - math.pi)) < tol_deg
            assert m.cov.shape == (4, 4) and np.all(np.linalg.eigvalsh(m.cov) > 0)
            assert {"detect", "estimate", "total"} <= set(res.timings_s)


def test_a_repeated_frame_gives_no_measurement_and_says_why(camera, pad, renderer, temps):
    per = Perception(camera, pad)
    p = pose(5.0)
    frame = renderer.render(p, temps, BACKGROUND_C)
    first = per.process(frame, 0.0, 5.0, p.roll_rad, p.pitch_rad)
    again = per.process(frame.copy(), 0.1, 5.0, p.roll_rad, p.pitch_rad)
    fresh = per.process(renderer.render(p, temps, BACKGROUND_C), 0.2, 5.0, p.roll_rad, p.pitch_rad)
    assert first.measurement is not None and not first.repeated
    assert again.measurement is None and again.repeated and "repeated frame" in again.reason
    assert fresh.measurement is not None and not fresh.repeated
    assert per.repeated_count == 1


def test_bad_input_reaches_the_caller_as_a_reason(camera, pad):
    per = Perception(camera, pad)
    res = per.process(np.zeros((camera.height_px, camera.width_px), np.uint16), 0.0, 3.0, 0.0, 0.0)
    assert res.measurement is None and "flat" in res.reason
    res = per.process(None, 0.0, 3.0, 0.0, 0.0)  # type: ignore[arg-type]
    assert res.measurement is None and res.reason


def test_attitude_bias_is_learned_near_the_pad_and_removes_the_position_error_higher_up(camera, pad, renderer, temps):
    bias_rad = np.radians([0.3, -0.2])  # the autopilot reads roll 0.3 deg high, pitch 0.2 deg low
    results = {}
    for enabled in (False, True):
        from onboard.perception import AttitudeBiasConfig

        per = Perception(camera, pad, attitude_bias=AttitudeBiasConfig(enabled=enabled))
        for k in range(40):  # climb through 1.5-4 m
            h = 1.5 + 2.5 * k / 39
            p = pose(h, yaw_deg=10.0 + 3 * k, roll_deg=2.0 * math.sin(k), pitch_deg=1.5 * math.cos(k))
            per.process(renderer.render(p, temps, BACKGROUND_C), 0.1 * k, h, p.roll_rad + bias_rad[0],
                        p.pitch_rad + bias_rad[1])
        p = pose(10.0, yaw_deg=40.0)
        m = per.process(renderer.render(p, temps, BACKGROUND_C), 5.0, 10.0, p.roll_rad + bias_rad[0],
                        p.pitch_rad + bias_rad[1]).measurement
        results[enabled] = (np.hypot(*(m.position_m[:2] - p.position_m[:2])), per.bias_rad.copy())
    assert results[False][0] > 0.045             # 0.36 deg at 10 m
    assert results[True][0] < 0.3 * results[False][0]
    assert np.allclose(results[True][1], bias_rad, atol=np.radians(0.05))
