"""The accelerometer noise measured on the pad (onboard.estimate.imu_noise)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from onboard.estimate.imu_noise import MIN_SAMPLES, ImuNoiseMeter


def feed(meter: ImuNoiseMeter, std_xyz, rate_hz: float, n: int, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    for k in range(n):
        a = np.array([0.0, 0.0, -9.81]) + rng.normal(0.0, std_xyz)
        meter.add(SimpleNamespace(t_s=k / rate_hz, accel_b_mps2=a))


def test_the_noisiest_axis_over_the_root_of_the_rate() -> None:
    # PX4 SIH's HIGHRES_IMU: 1.3 m/s^2 on y at about 100 Hz -> 0.13 m/s^2/sqrt(Hz)
    m = ImuNoiseMeter()
    m.start()
    feed(m, (0.35, 1.3, 1.0), 100.0, 2000)
    r = m.stop()
    assert r["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert r["std_mps2"][1] == pytest.approx(1.3, rel=0.05)
    assert r["density_mps2_per_sqrt_hz"] == pytest.approx(1.3 / math.sqrt(100.0), rel=0.05)


def test_nothing_is_collected_unless_started_and_too_few_samples_say_nothing() -> None:
    m = ImuNoiseMeter()
    feed(m, (1.0, 1.0, 1.0), 100.0, 500)  # not started: ignored
    m.start()
    feed(m, (1.0, 1.0, 1.0), 100.0, MIN_SAMPLES - 1)
    assert m.stop() is None
    feed(m, (1.0, 1.0, 1.0), 100.0, 500)  # stopped again: ignored
    m.start()
    assert m.stop() is None
