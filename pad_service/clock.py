"""Clocks. Every component takes one, so tests and simulations control time.

``monotonic_s()`` orders events inside the process (leases, staleness, hold times);
``wall_s()`` is Unix time for stamps on the wire (``stamp_s``), since the pad and the vehicle
do not share a monotonic clock.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    def monotonic_s(self) -> float: ...

    def wall_s(self) -> float: ...


class SystemClock:
    """The real clocks of the machine."""

    def monotonic_s(self) -> float:
        return time.monotonic()

    def wall_s(self) -> float:
        return time.time()


class ManualClock:
    """A clock that moves only when told to (tests, lockstep simulation). Thread-safe."""

    def __init__(self, start_s: float = 1000.0, wall_offset_s: float = 1_700_000_000.0):
        self._t = float(start_s)
        self._offset = float(wall_offset_s)
        self._lock = threading.Lock()

    def monotonic_s(self) -> float:
        with self._lock:
            return self._t

    def wall_s(self) -> float:
        with self._lock:
            return self._t + self._offset

    def advance(self, dt_s: float) -> None:
        if dt_s < 0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        with self._lock:
            self._t += dt_s


class ScaledClock:
    """Monotonic time running ``scale`` times faster than ``base`` (the simulated plant's time
    when padfw-sim runs with ``--time-scale scale``). Wall time stays the base's."""

    def __init__(self, base: Clock, scale: float):
        if not scale > 0:
            raise ValueError(f"scale must be > 0, got {scale}")
        self._base = base
        self._scale = float(scale)
        self._t0 = base.monotonic_s()

    @property
    def scale(self) -> float:
        return self._scale

    def monotonic_s(self) -> float:
        return self._t0 + (self._base.monotonic_s() - self._t0) * self._scale

    def wall_s(self) -> float:
        return self._base.wall_s()
