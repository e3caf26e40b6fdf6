"""onboard/mission/status.py: the ``ekf`` events (estimate and 1-sigma) and the latency samples."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from onboard.estimate.ekf import N_STATES, EkfOutput
from onboard.link.clock import ScaledClock
from onboard.mission.status import LatencyStats, estimate_fields, log_estimates

SPEED = 200.0  # simulated seconds per wall second: 0.2 s periods take 1 ms


def output(initialised: bool, t_s: float = 0.0) -> EkfOutput:
    cov = np.diag(np.arange(1, N_STATES + 1, dtype=float) ** 2 * 1e-4)  # sigma of state i: (i + 1) cm
    return EkfOutput(t_s=t_s, position_m=np.array([0.1, -0.2, -3.0]), velocity_mps=np.array([0.3, -0.4, 0.05]),
                     yaw_rad=0.5, cov=cov, healthy=initialised, initialised=initialised,
                     blind_s=0.1 if initialised else math.inf, innovations={}, counters={},
                     accel_bias_mps2=np.array([0.01, -0.02, 0.0]))


def test_estimate_fields_carry_the_one_sigma_of_each_axis():
    f = estimate_fields(output(True), t_ap_s=12.3456)
    assert f["position_m"] == [0.1, -0.2, -3.0]
    assert f["sigma_m"] == pytest.approx([0.01, 0.02, 0.03])
    assert f["sigma_yaw_rad"] == pytest.approx(0.07)  # the yaw is state 6
    assert f["velocity_mps"] == [0.3, -0.4, 0.05]
    assert f["sigma_velocity_mps"] == pytest.approx([0.04, 0.05, 0.06])  # states 3-5
    assert f["accel_bias_mps2"] == [0.01, -0.02, 0.0]
    assert f["t_ap_s"] == 12.346 and f["healthy"] is True


class FakeEkf:
    """Uninitialised for its first ``before_fix`` outputs, then initialised."""

    def __init__(self, before_fix: int) -> None:
        self.calls = 0
        self.before_fix = before_fix

    def output(self, t_s: float) -> EkfOutput:
        self.calls += 1
        return output(self.calls > self.before_fix, t_s)


def test_no_ekf_event_before_the_first_fix():
    clock, stop, events = ScaledClock(SPEED), threading.Event(), []

    def emit(event: str, **fields: object) -> None:
        events.append((event, fields))
        if len(events) >= 5:
            stop.set()

    ekf = FakeEkf(before_fix=4)
    th = threading.Thread(target=log_estimates, args=(ekf, clock, emit, stop), kwargs={"to_autopilot_s": lambda t: t + 2})
    th.start()
    th.join(10.0)
    assert not th.is_alive()
    assert ekf.calls == 4 + 5, "one event per output once initialised, none before"
    assert all(name == "ekf" for name, _ in events)
    times = [f["t_ap_s"] for _, f in events]
    assert all(b > a for a, b in zip(times, times[1:]))


def test_latency_samples_are_wall_milliseconds():
    lat = LatencyStats(frame_to_setpoint_s=[0.02, 0.04], frame_to_landing_target_s=[0.1])
    s = lat.samples_ms(speed=2.0)  # 0.02 simulated s at 2x = 10 wall ms
    assert s == {"frame_to_setpoint_ms": [10.0, 20.0], "frame_to_landing_target_ms": [50.0]}
