"""PX4's LANDING_TARGET is moved by the velocity error tland measures in PX4's estimate, divided by
PX4's position gain: where PX4's velocity estimate is off by b it settles b / MPC_XY_P short of its
target (onboard.mission.loops.RealtimeLoops._target_lead). Near the pad it is placed TARGET_GAIN
times the pad's offset from the vehicle (onboard.mission.loops.target_gain)."""

from __future__ import annotations

import math
from collections import deque
from types import SimpleNamespace

import numpy as np
import pytest

from onboard.link.mavlink import LinkState
from onboard.link.modes import Autopilot
from onboard.mission.loops import (PX4_MPC_XY_P, TARGET_GAIN, TARGET_GAIN_FULL_BELOW_M, TARGET_GAIN_NONE_ABOVE_M,
                                   TARGET_LEAD_MAX_M, TARGET_LEAD_MIN_HEIGHT_M, TARGET_LEAD_RANGE_M, RealtimeLoops,
                                   target_gain)


class _Guidance:
    def __init__(self, error_pad_mps) -> None:
        self.error = np.asarray(error_pad_mps, dtype=float)

    def autopilot_velocity_error(self, t_s: float) -> np.ndarray:
        return self.error.copy()


class _Host(RealtimeLoops):
    """Just what _target_lead reads (set up by OnboardApp in the product)."""

    def __init__(self, error_pad_mps) -> None:
        self.guidance = _Guidance(error_pad_mps)

    def clock(self) -> float:
        return 12.0


def _rot(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s], [s, c]])


def test_the_target_moves_by_the_velocity_error_over_the_position_gain_in_the_local_frame():
    host = _Host([0.2, 0.0])  # PX4's estimate 0.2 m/s too fast along pad north
    lead = host._target_lead(np.array([0.1, 0.0]), 3.0, _rot(90.0))  # pad north is local east
    # the target is sent as (pad - lead): it moves b / P along b, here east, so PX4 stops over the pad
    assert lead == pytest.approx([0.0, -0.2 / PX4_MPC_XY_P], abs=1e-9)


def test_a_large_error_moves_the_target_at_most_the_cap_in_its_direction():
    host = _Host([3.0, 4.0])
    lead = host._target_lead(np.zeros(2), 3.0, np.eye(2))
    assert float(np.hypot(*lead)) == pytest.approx(TARGET_LEAD_MAX_M)
    assert lead[1] / lead[0] == pytest.approx(4.0 / 3.0)


def test_near_the_ground_the_lead_is_held_not_dropped_and_far_from_the_pad_there_is_none():
    host = _Host([0.3, 0.1])
    assert not host._target_lead(np.zeros(2), TARGET_LEAD_MIN_HEIGHT_M - 0.01, np.eye(2)).any()  # none yet
    lead = host._target_lead(np.zeros(2), TARGET_LEAD_MIN_HEIGHT_M + 0.01, np.eye(2))
    assert lead == pytest.approx([-0.3 / PX4_MPC_XY_P, -0.1 / PX4_MPC_XY_P])
    # the last decimetres: the lead that centred the vehicle stays. Dropped there, the target jumped
    # back by b / MPC_XY_P as the vehicle landed, and it flew towards it (sim-fc-px4 with PX4 SIH's
    # velocity error: centred within 1.5 cm at 0.29 m, touched down 8.3 cm off)
    host.guidance.error = np.array([-0.5, 0.4])  # a standing or landing vehicle's error says nothing
    assert host._target_lead(np.zeros(2), 0.1, np.eye(2)) == pytest.approx(lead)
    assert not host._target_lead(np.array([TARGET_LEAD_RANGE_M, 0.1]), 3.0, np.eye(2)).any()
    assert not host._target_lead(np.zeros(2), 0.1, np.eye(2)).any()  # and none held after that


def test_near_the_pad_and_low_the_target_is_placed_the_gain_times_the_offset_and_none_far_or_high():
    near = np.array([0.3, -0.2])
    assert target_gain(near, TARGET_GAIN_FULL_BELOW_M - 0.5) == pytest.approx(TARGET_GAIN)
    assert target_gain(near, 0.1) == pytest.approx(TARGET_GAIN)
    assert target_gain(near, TARGET_GAIN_NONE_ABOVE_M + 0.5) == 1.0
    mid = 0.5 * (TARGET_GAIN_FULL_BELOW_M + TARGET_GAIN_NONE_ABOVE_M)
    assert target_gain(near, mid) == pytest.approx(1.0 + 0.5 * (TARGET_GAIN - 1.0))  # ramped, no step
    assert target_gain(np.array([TARGET_LEAD_RANGE_M, 0.0]), 1.0) == 1.0  # the approach from afar is PX4's


class _Link:
    """Records what _send_landing_target hands the MAVLink link (the real link is flown against PX4 SITL)."""

    state = LinkState.OK
    autopilot = Autopilot.PX4

    def __init__(self) -> None:
        self.sent: list[dict] = []

    def send_landing_target(self, **kw) -> None:
        self.sent.append(kw)


class _SendHost(_Host):
    def __init__(self, error_pad_mps=(0.0, 0.0)) -> None:
        super().__init__(error_pad_mps)
        self.link = _Link()
        self._lp_hist = deque([(11.9, np.array([10.0, 20.0, -2.5])), (12.1, np.array([10.2, 20.0, -2.5]))])
        self.latency = SimpleNamespace(frame_to_landing_target_s=[])
        self.vision_reasons: dict[str, int] = {}


def _fix(x: float, y: float, height: float):
    return SimpleNamespace(position_m=np.array([x, y, -height]), yaw_rad=0.3)


@pytest.mark.parametrize("height, gain", [(2.0, TARGET_GAIN), (6.0, 1.0)])
def test_the_target_is_the_vehicle_at_the_exposure_plus_the_gain_times_the_rotated_offset(height, gain):
    host = _SendHost()
    # PX4's yaw 90 deg past tland's pad-frame yaw: pad north is PX4's east
    host._send_landing_target(12.0, _fix(0.1, -0.05, height), (0.0, 0.0, 0.3 + math.pi / 2))
    (sent,) = host.link.sent
    vehicle = np.array([10.1, 20.0, -2.5])  # PX4's position interpolated at the exposure, not the newest
    rel = _rot(90.0) @ np.array([-0.1, 0.05])  # the pad from the vehicle, in PX4's frame
    assert sent["vehicle_local_ned_m"] == pytest.approx(vehicle)
    assert sent["target_local_ned_m"][:2] == pytest.approx(vehicle[:2] + gain * rel)
    assert sent["target_local_ned_m"][2] == pytest.approx(vehicle[2] + height)  # on the ground below
    assert sent["t_exposure_s"] == 12.0


def test_the_lead_is_added_to_the_gained_target_not_multiplied_by_the_gain():
    host = _SendHost(error_pad_mps=(0.19, 0.0))  # PX4's estimate 0.19 m/s fast along pad north
    host._send_landing_target(12.0, _fix(0.1, 0.0, 2.0), (0.0, 0.0, 0.3))  # PX4's frame = the pad's
    (sent,) = host.link.sent
    # where PX4 settles (target - position = b / MPC_XY_P) is then over the pad, whatever the gain
    assert sent["target_local_ned_m"][:2] == pytest.approx([10.1 - TARGET_GAIN * 0.1 + 0.19 / PX4_MPC_XY_P, 20.0])
