"""A frame is paired with the radar height at its exposure, not the newest one."""

from __future__ import annotations

import math
from collections import deque

import pytest

from onboard.mission.loops import RADAR_MAX_AGE_S, RealtimeLoops


class _Radar:
    """Stands for a radar altimeter: only whether there is one matters to _height_sample."""


class _Host(RealtimeLoops):
    """Just the state RealtimeLoops' height pairing reads (set up by OnboardApp in the product)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.radar = _Radar()
        self._radar_h: float | None = None
        self._radar_t = -math.inf
        self._height_hist: deque = deque(maxlen=100)

    def clock(self) -> float:
        return self.now

    def sample(self, t: float, h: float) -> None:
        """What the control loop does with each radar reading."""
        self._radar_h, self._radar_t = h, t
        self._height_hist.append((t, h))


def test_a_late_frame_gets_the_height_at_its_exposure_during_a_climb():
    host = _Host()
    for k in range(11):  # climbing at 1 m/s from 0.15 m, a sample every 50 ms
        host.sample(0.05 * k, 0.15 + 0.05 * k)
    host.now = 0.52
    # exposed at 0.125 s, read 0.4 s later: 0.275 m, not the newest 0.65 m
    assert host._height_at(0.125) == pytest.approx(0.275)
    assert host._height() == pytest.approx(0.65)
    assert host._height_at(0.6) == pytest.approx(0.65)  # after the newest sample: the newest
    assert host._height_at(-1.0) == pytest.approx(0.15)  # before the history: the oldest kept


def test_no_height_when_the_radar_is_stale():
    host = _Host()
    host.sample(0.0, 3.0)
    host.now = RADAR_MAX_AGE_S + 0.01
    assert host._height_at(0.0) is None
    assert host._height() is None
