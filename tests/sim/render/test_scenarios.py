"""Scenarios: trajectories as the paper flew them, the stated sensor noise, seeded."""

import math

import numpy as np
import pytest

from sim.scenarios import SCENARIO_NAMES, SensorNoiseModel, make_scenario, samples


def test_every_scenario_builds_and_the_seed_fixes_the_samples():
    for name in SCENARIO_NAMES:
        scn = make_scenario(name, seed=3)
        a = list(samples(scn, seed=3))[:20]
        b = list(samples(make_scenario(name, seed=3), seed=3))[:20]
        assert [s.roll_meas_rad for s in a] == [s.roll_meas_rad for s in b], name
        c = list(samples(make_scenario(name, seed=4), seed=4))[:20]
        assert [s.height_meas_m for s in a] != [s.height_meas_m for s in c], name


def test_attitude_bias_is_constant_with_the_stated_size_and_noise():
    scn = make_scenario("hover", seed=1)
    ss = list(samples(scn, seed=1))
    dr = np.array([s.roll_meas_rad - s.pose.roll_rad for s in ss])
    dp = np.array([s.pitch_meas_rad - s.pose.pitch_rad for s in ss])
    assert math.hypot(dr.mean(), dp.mean()) == pytest.approx(math.radians(0.3), abs=math.radians(0.02))
    assert dr.std() == pytest.approx(math.radians(0.1), rel=0.15)


def test_radar_noise_grows_with_height():
    noise = SensorNoiseModel()
    scn = make_scenario("range", seed=2)
    ss = list(samples(scn, seed=2, noise=noise))
    low = np.array([s.height_meas_m - s.pose.height_m for s in ss if s.pose.height_m < 3])
    high = np.array([s.height_meas_m - s.pose.height_m for s in ss if s.pose.height_m > 20])
    assert low.std() == pytest.approx(0.02 + 0.01 * 2, rel=0.4)
    assert high.std() > 2 * low.std()


def test_step_profile_and_circle_match_the_paper():
    step = make_scenario("step")
    hs = [step.trajectory(t).height_m for t in np.arange(0, step.duration_s, 0.1)]
    assert max(hs) == pytest.approx(9.0) and hs[0] < 0.5 and hs[-1] < 0.5
    circle = make_scenario("circle")
    t_circle = np.arange(circle.eval_from_s, circle.duration_s, 0.1)
    yaws = np.unwrap([circle.trajectory(t).yaw_rad for t in t_circle])
    assert abs(yaws[-1] - yaws[0]) > math.radians(350)
    assert all(circle.trajectory(t).height_m == 8.0 for t in t_circle)
    assert circle.trajectory(0.0).height_m < 0.5  # it takes off from the pad first


def test_ffc_scenario_freezes_twice_for_half_a_second():
    ss = list(samples(make_scenario("ffc"), seed=0))
    frozen = [s.t_s for s in ss if s.frozen]
    assert len(frozen) == 10 and min(frozen) >= 5.0 and max(frozen) < 12.5
