"""Rules that hold whatever the estimate says (applied to every setpoint tland sends).

- No climb above the ceiling: the upward velocity is tapered so that the radar height, not the
  EKF height, approaches ``ceiling_m`` and stops there; above it no climb is commanded at all.
- No climb without a fresh radar height: with no independent measurement of how high the vehicle
  is, an estimate (however confident) must not take it further into the sky.

Descents and horizontal motion pass unchanged: those are the guidance's business, with its own
gates (pad ready, session held, descent cone, estimate healthy).
"""

from __future__ import annotations

import numpy as np

CEILING_GAIN_PER_S = 1.0
"""Climb speed allowed per metre of room below the ceiling (1 m below it: at most 1 m/s up)."""


def limit_climb(velocity_ned_mps, *, radar_height_m: float | None, ceiling_m: float) -> tuple[np.ndarray, str]:
    """The setpoint with its climb limited, and why it was limited ("" when it was not)."""
    v = np.array(velocity_ned_mps, dtype=float)
    up = -v[2]  # NED: negative z is up
    if up <= 0.0:
        return v, ""
    if radar_height_m is None:
        v[2] = 0.0
        return v, "no fresh radar height: climb refused"
    room = ceiling_m - radar_height_m
    if room <= 0.0:
        v[2] = 0.0
        return v, f"at the ceiling ({radar_height_m:.1f} m >= {ceiling_m:.1f} m): climb refused"
    allowed = CEILING_GAIN_PER_S * room
    if up > allowed:
        v[2] = -allowed
        return v, f"climb slowed {room:.1f} m below the ceiling ({ceiling_m:.1f} m)"
    return v, ""
