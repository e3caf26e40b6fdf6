"""PX4's LANDING_TARGET is moved by the velocity error tland measures in PX4's estimate, divided by
PX4's position gain: where PX4's velocity estimate is off by b it settles b / MPC_XY_P short of its
target (onboard.mission.loops.RealtimeLoops._target_lead)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.mission.loops import (PX4_MPC_XY_P, TARGET_LEAD_MAX_M, TARGET_LEAD_MIN_HEIGHT_M,
                                   TARGET_LEAD_RANGE_M, RealtimeLoops)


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
