"""A bounded integral of a horizontal error, for the loop that learns an autopilot's velocity
bias: the centring loop's integral term (:mod:`onboard.guidance.machine`)."""

from __future__ import annotations

import numpy as np


class BoundedIntegral:
    """``value`` = the integral of the errors passed to :meth:`advance`, each over the time since
    the previous call (at most ``max_dt_s``, none for the first), clipped to +-``limit`` per axis."""

    def __init__(self, limit: float, max_dt_s: float) -> None:
        self.limit = float(limit)
        self.max_dt_s = float(max_dt_s)
        self.value = np.zeros(2)
        self._t: float | None = None

    def advance(self, t_s: float, error: np.ndarray) -> np.ndarray:
        dt = 0.0 if self._t is None else min(max(t_s - self._t, 0.0), self.max_dt_s)
        self.value = np.clip(self.value + np.asarray(error, dtype=float) * dt, -self.limit, self.limit)
        self._t = t_s
        return self.value

    def fade(self, dt_s: float, tau_s: float) -> np.ndarray:
        """Let ``value`` decay towards zero for ``dt_s`` with time constant ``tau_s`` (what it
        learnt grows stale while nothing corrects it)."""
        if tau_s > 0 and dt_s > 0:
            self.value = self.value * float(np.exp(-min(dt_s, self.max_dt_s) / tau_s))
        return self.value

    def pause(self) -> None:
        """The next :meth:`advance` starts afresh in time (the time until then is not integrated)."""
        self._t = None

    def reset(self) -> None:
        self.value = np.zeros(2)
        self._t = None
