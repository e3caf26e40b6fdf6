"""Which setpoint the control loop sends (onboard.mission.loops.RealtimeLoops._send_setpoint): on PX4
near the pad the horizontal axes as tland's acceleration, a coast for a short blind end of the
touchdown, PX4's velocity loop everywhere else."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.guidance import GuidanceOutput, GuidancePhase
from onboard.guidance.acceleration import AccelerationConfig
from onboard.mission.loops import RealtimeLoops
from tests.onboard.guidance.test_guidance import est


class _Link:
    def __init__(self) -> None:
        self.sent: list[tuple] = []

    def send_velocity_ned(self, v, *, yaw_rad=None, yaw_rate_rps=None) -> None:
        self.sent.append(("velocity", np.asarray(v, dtype=float), yaw_rad))

    def send_acceleration_ne(self, a, vz, *, yaw_rad=None) -> None:
        self.sent.append(("acceleration", np.asarray(a, dtype=float), vz, yaw_rad))


class _Guidance:
    def __init__(self) -> None:
        self.steering = True

    def steers(self, e) -> bool:
        return self.steering


class _Host(RealtimeLoops):
    """What _send_setpoint reads (set up by OnboardApp in the product)."""

    def __init__(self, accel_xy: bool) -> None:
        self.link, self.guidance, self.events = _Link(), _Guidance(), []
        self._accel_xy = accel_xy

    def emit(self, event: str, **fields) -> None:
        self.events.append((event, fields))


def _out(phase=GuidancePhase.REFINE, sp=(0.2, -0.1, 0.3), ff=(0.05, 0.05)) -> GuidanceOutput:
    sp = np.array(sp, dtype=float)
    return GuidanceOutput(t_s=0.0, velocity_sp_local_ned_mps=sp.copy(), yaw_sp_rad=0.4, yaw_rate_sp_rps=None,
                          phase=phase, reason="", velocity_sp_pad_mps=sp.copy(), velocity_ff_pad_mps=np.array(ff))


def test_near_the_pad_px4_gets_tlands_acceleration_rotated_into_its_frame_with_the_vertical_velocity():
    host = _Host(accel_xy=True)
    e = est([0.0, 0.0, -1.0], vel=[0.1, 0.0, 0.0], yaw=0.0)
    host._send_setpoint(0.0, np.array([9.0, 9.0, 0.3]), _out(), e, yaw_local=math.radians(90.0))
    kind, a, vz, yaw = host.link.sent[-1]
    g = AccelerationConfig().gain_per_s
    a_pad = g * (np.array([0.2 - 0.05 - 0.1, -0.1 - 0.05 - 0.0]))
    assert kind == "acceleration" and vz == pytest.approx(0.3) and yaw == pytest.approx(0.4)
    assert a == pytest.approx([-a_pad[1], a_pad[0]])  # pad north is local east
    assert host.events == [("horizontal_control", {"setpoint": "acceleration", "phase": "refine", "blind_s": 0.05})]
    host._send_setpoint(0.0, np.array([0.0, 0.0, 0.3]), _out(), e, yaw_local=math.radians(90.0))
    assert len(host.events) == 1  # an event only when the kind changes


def test_high_up_blind_or_on_ardupilot_the_autopilots_velocity_loop_flies():
    host = _Host(accel_xy=True)
    v = np.array([0.2, -0.1, 0.3])
    host._send_setpoint(0.0, v, _out(phase=GuidancePhase.APPROACH), est([0.0, 0.0, -3.0]), yaw_local=0.0)
    assert host.link.sent[-1][0] == "velocity" and host.link.sent[-1][1] == pytest.approx(v)
    host.guidance.steering = False  # blind and uncertain: not in the touchdown, no coast
    host._send_setpoint(0.0, v, _out(), est([0.0, 0.0, -0.8], blind_s=0.5), yaw_local=0.0)
    assert host.link.sent[-1][0] == "velocity"
    host._send_setpoint(0.0, v, _out(phase=GuidancePhase.LANDED), est([0.0, 0.0, -0.15]), yaw_local=0.0)
    assert host.link.sent[-1][0] == "velocity"
    ardupilot = _Host(accel_xy=False)
    ardupilot._send_setpoint(0.0, v, _out(), est([0.0, 0.0, -1.0]), yaw_local=0.0)
    assert ardupilot.link.sent[-1][0] == "velocity" and ardupilot.events == []


def test_a_short_blind_end_of_the_touchdown_holds_the_mean_acceleration_and_a_long_one_goes_back_to_px4s_loop():
    host = _Host(accel_xy=True)
    touchdown = _out(phase=GuidancePhase.TOUCHDOWN, sp=(0.04, 0.0, 0.4), ff=(0.0, 0.0))
    for k in range(100):  # 5 s of fresh fixes at 20 Hz: steered, the vehicle held against a steady error
        host._send_setpoint(0.05 * k, np.zeros(3), touchdown, est([0.0, 0.0, -0.3], blind_s=0.12), yaw_local=0.0)
    steered = host.link.sent[-1][1]
    assert host.link.sent[-1][0] == "acceleration" and steered == pytest.approx([0.1, 0.0])
    c = AccelerationConfig()
    # blind beyond coast_after_s: the mean acceleration, even while the estimate would still be flown on
    host._send_setpoint(5.0, np.array([-0.5, 0.5, 0.4]), _out(phase=GuidancePhase.TOUCHDOWN, sp=(-0.5, 0.5, 0.4)),
                        est([0.0, 0.0, -0.25], blind_s=c.coast_after_s + 0.1), yaw_local=0.0)
    kind, a, vz, _ = host.link.sent[-1]
    assert kind == "acceleration" and a == pytest.approx(steered, abs=0.01) and vz == pytest.approx(0.4)
    assert host.events[-1][1]["setpoint"] == "coast"
    host.guidance.steering = False
    host._send_setpoint(5.05, np.array([0.2, 0.0, 0.4]), touchdown, est([0.0, 0.0, -0.25], blind_s=c.coast_s + 0.1),
                        yaw_local=0.0)
    assert host.link.sent[-1][0] == "velocity" and host.events[-1][1]["setpoint"] == "velocity"
