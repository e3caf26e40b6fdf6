"""The autopilot's roll/pitch error is learned from every unambiguous PnP fix (issue 16)."""

from __future__ import annotations

import math

import numpy as np

from onboard.camera import boson640
from onboard.estimate.attitude_bias import AttitudeBiasConfig, AttitudeBiasLearner, robust_bias
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.perception import Perception
from protocol.messages import default_pad_info
from sim.render import RenderConfig, ThermalRenderer, VehiclePose

SEED = 16
BACKGROUND_C = 15.0
FACE_C = 23.0
RATE_HZ = 10.0
BIAS_RAD = np.radians([0.4, -0.3])  # the autopilot reads roll 0.4 deg high, pitch 0.3 deg low


def test_robust_bias_weights_by_sigma_and_leaves_outliers_out():
    rng = np.random.default_rng(SEED)
    sigma = np.concatenate([np.full(60, 0.002), np.full(60, 0.02)])      # near and far fixes
    d = 0.005 + sigma * rng.standard_normal(120)
    d[::15] += 0.2                                                        # flipped solutions
    m, se, scale, n_in = robust_bias(d, sigma, np.repeat([0, 1], 60))
    assert abs(m - 0.005) < 3 * se and se < 0.0005
    assert n_in <= 112 and np.allclose(scale, 1.0, atol=0.35)


def _fix(roll_rad: float, pitch_rad: float, second_px: float = 5.0) -> PoseMeasurement:
    return PoseMeasurement(t_exposure_s=0.0, position_m=np.zeros(3), yaw_rad=0.0, cov=np.eye(4), method=EstimateMethod.PNP,
                           n_points=7, roll_rad=roll_rad, pitch_rad=pitch_rad,
                           extra={"reproj_px": 0.1, "second_reproj_px": second_px, "sigma_roll_rad": 0.003,
                                  "sigma_pitch_rad": 0.003})


def test_an_ambiguous_fix_is_no_sample_and_nothing_is_applied_before_min_samples():
    learner = AttitudeBiasLearner(AttitudeBiasConfig(min_samples=5))
    assert learner.offer(_fix(0.0, 0.0, second_px=0.4), 0.01, 0.0, 10.0) == "ambiguous"
    for _ in range(4):
        assert learner.offer(_fix(0.0, 0.0), 0.005, -0.002, 6.0) == ""
    assert np.all(learner.bias_rad == 0.0) and learner.samples == 4
    learner.offer(_fix(0.0, 0.0), 0.005, -0.002, 6.0)
    assert np.allclose(learner.bias_rad, [0.005, -0.002], atol=2e-4)  # the prior shrinks it a little
    assert learner.rejected == {"ambiguous": 1}


def _pass(learn: bool, heights_m: np.ndarray) -> tuple[Perception, float]:
    """A take-over pass between 8 and 4.6 m (above the 1.2-4.5 m band that used to be the
    only one), then one frame at 8 m: the learned bias and that frame's horizontal error."""
    camera, pad = boson640(), default_pad_info()
    renderer = ThermalRenderer(camera, pad, RenderConfig(), seed=SEED)
    temps = {m.marker_id: FACE_C for m in pad.markers}
    rng = np.random.default_rng(SEED)
    per = Perception(camera, pad, attitude_bias=AttitudeBiasConfig(enabled=learn))
    for k, h in enumerate(heights_m):
        t = k / RATE_HZ
        p = VehiclePose(x_m=0.1 * math.sin(0.4 * t), y_m=-0.05, z_m=-h, yaw_rad=0.3 + 0.05 * t,
                        roll_rad=math.radians(1.5) * math.sin(2.0 * t), pitch_rad=math.radians(1.0) * math.cos(1.5 * t))
        noise = np.radians(0.1) * rng.standard_normal(2)
        per.process(renderer.render(p, temps, BACKGROUND_C), t, h, p.roll_rad + BIAS_RAD[0] + noise[0],
                    p.pitch_rad + BIAS_RAD[1] + noise[1], k)
    per.reset()  # a lost lock: the bias stays
    p = VehiclePose(x_m=0.2, y_m=0.1, z_m=-8.0, yaw_rad=1.0)
    m = per.process(renderer.render(p, temps, BACKGROUND_C), 10.0, 8.0, BIAS_RAD[0], BIAS_RAD[1]).measurement
    assert m is not None
    return per, float(np.hypot(*(m.position_m[:2] - p.position_m[:2])))


def test_the_bias_is_learned_in_a_short_pass_far_from_the_pad():
    heights = np.arange(8.0, 4.6, -0.5 / RATE_HZ)   # 68 frames at 0.5 m/s, 8 -> 4.6 m
    per, err_on = _pass(True, heights)
    _, err_off = _pass(False, heights)
    assert per.bias_updates >= 12                 # PnP runs for it on every 3rd frame
    assert np.allclose(per.bias_rad, BIAS_RAD, atol=np.radians(0.08)), np.degrees(per.bias_rad)
    assert np.all(per.bias_sigma_rad < np.radians(0.1))
    assert err_off > 0.06                         # 0.5 deg at 8 m
    assert err_on < 0.35 * err_off
    rep = per.attitude_bias.report()
    assert rep["samples"] == per.bias_updates and abs(rep["roll_deg"] - 0.4) < 0.08
