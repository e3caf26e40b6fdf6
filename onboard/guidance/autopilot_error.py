"""What the autopilot's own velocity estimate is off by, measured against tland's.

An autopilot flies a velocity setpoint on its own estimate: where that estimate is off by ``b``,
the vehicle flies ``setpoint - b``. PX4 v1.15.4 SIH's was off by 0.2-0.7 m/s for seconds at a time
(its log against its ground truth), which at the centring gain of 2/s holds the vehicle 0.1-0.35 m
off centre, outside the camera's footprint at the refine height. tland's EKF has the vehicle's
pad-relative velocity from the camera and its own IMU, independent of the autopilot's estimate,
so the difference is measured directly and fed forward, long before the centring integral has
learnt it from the position error.
"""

from __future__ import annotations

import math

import numpy as np


class AutopilotVelocityError:
    """A first-order low-pass (time constant ``tau_s``) of the autopilot's horizontal velocity
    minus tland's, in the pad frame, each axis clipped to +-``limit_mps``; :meth:`value` is zero
    when no sample has come for ``hold_s``."""

    def __init__(self, tau_s: float, limit_mps: float, hold_s: float) -> None:
        self.tau_s = float(tau_s)
        self.limit_mps = float(limit_mps)
        self.hold_s = float(hold_s)
        self._value = np.zeros(2)
        self._t: float | None = None

    def update(self, t_s: float, autopilot_mps: np.ndarray, tland_mps: np.ndarray) -> None:
        err = np.clip(np.asarray(autopilot_mps, dtype=float)[:2] - np.asarray(tland_mps, dtype=float)[:2],
                      -self.limit_mps, self.limit_mps)
        if self._t is None or t_s - self._t > self.hold_s:
            self._value = err  # a fresh start (or after a long gap): the measurement itself
        else:
            a = 1.0 - math.exp(-max(t_s - self._t, 0.0) / self.tau_s) if self.tau_s > 0 else 1.0
            self._value = self._value + a * (err - self._value)
        self._t = t_s

    def value(self, t_s: float) -> np.ndarray:
        if self._t is None or t_s - self._t > self.hold_s:
            return np.zeros(2)
        return self._value.copy()

    def reset(self) -> None:
        self._value = np.zeros(2)
        self._t = None
