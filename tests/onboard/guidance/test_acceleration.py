"""Horizontal acceleration setpoints: the law, and the guidance flown through it on a vehicle whose
autopilot's velocity estimate is off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.guidance import Guidance, GuidanceConfig, GuidancePhase
from onboard.guidance.acceleration import AccelerationConfig, AccelerationConfigError, horizontal_acceleration
from tests.onboard.guidance.test_guidance import DT_S, est


def test_the_law_is_the_gain_times_the_velocity_error_without_the_autopilots_compensation() -> None:
    cfg = AccelerationConfig(gain_per_s=2.0, max_mps2=5.0)
    a = horizontal_acceleration([0.3, -0.1, 0.5], [0.1, 0.1], [0.05, 0.0, 0.2], cfg)
    assert a == pytest.approx([2.0 * (0.3 - 0.1 - 0.05), 2.0 * (-0.1 - 0.1 - 0.0)])


def test_the_law_limits_the_magnitude_and_keeps_the_direction() -> None:
    a = horizontal_acceleration([3.0, 4.0], [0.0, 0.0], [0.0, 0.0], AccelerationConfig(gain_per_s=2.0, max_mps2=3.0))
    assert float(np.hypot(*a)) == pytest.approx(3.0)
    assert a[1] / a[0] == pytest.approx(4.0 / 3.0)


def test_the_law_refuses_non_finite_inputs_and_bad_settings() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        horizontal_acceleration([math.nan, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(AccelerationConfigError, match="gain_per_s"):
        AccelerationConfig(gain_per_s=0.0)
    with pytest.raises(AccelerationConfigError, match="max_height_m"):
        AccelerationConfig(max_height_m=math.inf)


def test_the_guidance_says_which_part_of_its_command_is_the_autopilots_compensation() -> None:
    g = Guidance()
    g.hold_at(0.8)
    ap_error = np.array([0.3, -0.2])  # the autopilot's velocity estimate minus tland's
    for k in range(100):
        out = g.step(k * DT_S, est([0.0, 0.0, -0.8]), 0.8, True, True, yaw_local_rad=0.0,
                     autopilot_velocity_local_mps=np.array([*ap_error, 0.0]))
    assert out.velocity_ff_pad_mps == pytest.approx(GuidanceConfig().autopilot_velocity_ff * ap_error, abs=0.01)
    # standing: no compensation is commanded, and none is reported
    g2 = Guidance()
    out = g2.step(0.0, est([0.0, 0.0, -0.15]), 0.15, True, True, yaw_local_rad=0.0,
                  autopilot_velocity_local_mps=np.array([0.5, 0.0, 0.0]))
    assert np.allclose(out.velocity_ff_pad_mps, 0.0) and np.allclose(out.velocity_sp_pad_mps[:2], 0.0)


@pytest.mark.parametrize("leave_out_ff", [True, False])
def test_flown_on_acceleration_the_autopilots_velocity_error_moves_nothing(leave_out_ff: bool) -> None:
    # PX4 in OFFBOARD with acceleration on the horizontal axes: its velocity estimate (off by 0.3 m/s
    # here, PX4 SIH's was 0.1-0.3 for seconds) still reaches tland as LOCAL_POSITION_NED and feeds
    # the guidance's compensation, but PX4 no longer flies on it. With that compensation left out
    # the vehicle holds the centre; left in, it flies 0.3 m/s off until the integral catches up
    g = Guidance(GuidanceConfig(refine_timeout_s=200.0, landing_timeout_s=300.0))
    g.hold_at(0.8)
    p, v = np.array([0.05, -0.04, -0.8]), np.zeros(3)
    bias = np.array([0.3, -0.15, 0.0])
    worst = 0.0
    for k in range(int(20.0 / DT_S)):
        t = k * DT_S
        out = g.step(t, est(p, v, t_s=t), -p[2], True, True, yaw_local_rad=0.0, autopilot_velocity_local_mps=v + bias)
        ff = out.velocity_ff_pad_mps if leave_out_ff else np.zeros(2)
        a = horizontal_acceleration(out.velocity_sp_pad_mps, ff, v)
        v = v + np.array([a[0], a[1], 0.0]) * DT_S
        p = p + v * DT_S
        if t > 3.0:
            worst = max(worst, float(np.hypot(*p[:2])))
    assert g.phase is GuidancePhase.HOLD
    if leave_out_ff:
        assert worst < 0.01
    else:
        assert worst > 0.05
