"""Clocks: every component takes one, so the simulation can run faster than real time.

A clock is any ``() -> float`` of monotonic seconds. :class:`ScaledClock` runs ``speed`` times
faster than the wall clock and sleeps accordingly; the flight-controller simulator and the onboard
client both honour the same ``--speed`` so that rates and timeouts agree in simulated seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable

Clock = Callable[[], float]


class ScaledClock:
    """Monotonic seconds since creation, times ``speed``."""

    def __init__(self, speed: float = 1.0, *, start_s: float = 0.0) -> None:
        if not speed > 0.0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)
        self._t0 = time.monotonic()
        self._start = float(start_s)

    def __call__(self) -> float:
        return self._start + (time.monotonic() - self._t0) * self.speed

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0.0:
            time.sleep(dt_s / self.speed)

    def sleep_until(self, t_s: float) -> None:
        self.sleep(t_s - self())

    def wall_s(self, dt_s: float) -> float:
        """Wall seconds that ``dt_s`` of this clock take."""
        return dt_s / self.speed
