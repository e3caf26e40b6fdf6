"""Horizontal acceleration setpoints: tland's own velocity loop on its own estimate.

An autopilot flies a velocity setpoint on its own velocity estimate. Where that estimate is worse
than tland's, the vehicle swings however good tland's position is. Measured on PX4 v1.15 SIH
(calm, the 0.8 m hover, PX4's log against its ground truth): EKF2's east velocity was 0.15 m/s
RMS off while tland's was 0.06, the vehicle swung +-0.19 m about the pad, and of the calm landings
in ``--mode own`` one in two ended over 5 cm off or in four aborted touchdowns.

PX4 takes an acceleration per axis in SET_POSITION_TARGET_LOCAL_NED (mavlink_receiver.cpp: an
axis whose bit is clear is set, the others are NaN). Its position controller then skips its
velocity loop on an axis with no velocity setpoint and uses the acceleration as it is
(PositionControl: the velocity loop's output is added only where it is a number). So tland sends
the horizontal axes as an acceleration from its own velocity error, and keeps the vertical axis a
velocity setpoint on PX4's loop (the radar's height and the climb limits stay as they were). Only
near the pad (``max_height_m``), where tland's velocity is the better one, and only while its
estimate is good enough to fly on, or for a short blind end of the touchdown (``coast_s``, holding
the recent mean acceleration); otherwise PX4's own velocity loop flies the command.
ArduCopter's GUIDED takes position, velocity and acceleration only as whole groups: it would read
such a message as a velocity of 0 with an acceleration feed-forward, so it is never sent there.

The guidance's velocity command carries a compensation for the autopilot's velocity error
(:class:`onboard.guidance.autopilot_error.AutopilotVelocityError`). That part is for the
autopilot's own velocity loop; it is taken out here, where that loop does not run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class AccelerationConfigError(ValueError):
    pass


@dataclass(frozen=True, kw_only=True)
class AccelerationConfig:
    gain_per_s: float = 2.5
    """Acceleration per m/s of velocity error. With the guidance's position gain (2 /s) the centring
    loop has a natural frequency of 2.2 rad/s and damping 0.56. PX4's own loop is 1.8
    (MPC_XY_VEL_P_ACC, its default); PX4 SIH, calm, 0.8 m hover: landings 3.2, 0.7, 0.0 and 1.9 cm
    off at 2.5 (measured against the truth)."""
    max_mps2: float = 3.0
    """The most horizontal acceleration asked for (17 degrees of tilt in a hover)."""
    max_height_m: float = 2.0
    """Acceleration setpoints only below this height; above it the autopilot's velocity loop flies.
    From higher up the plate is a few pixels and tland's velocity is no better than the autopilot's:
    PX4 SIH, RMS velocity error against the truth, tland / EKF2: 0.07 / 0.13-0.18 m/s at 0.3-1 m,
    0.07-0.11 / 0.11-0.19 at 1-2 m, 0.06-0.18 / 0.11-0.23 at 2-4 m, 0.13-0.38 / 0.12-0.47 at 4-7 m.
    Flown on tland's velocity from 14 m with GNSS denied, the vehicle swung 2.0 m off the pad at
    5-7 m (measured)."""
    coast_after_s: float = 0.3
    coast_s: float = 1.5
    """In the touchdown, blind (no fix fused) for more than ``coast_after_s`` (a fix is normally
    0.1-0.15 s old when it is fused) and up to ``coast_s`` (below ~0.3 m the plate overfills the
    view): the horizontal acceleration is held at its recent mean (``hold_tau_s``), the part that
    kept the vehicle in place against the autopilot's attitude error, with nothing steered on the
    estimate. PX4 SIH, measured: handed to PX4's velocity loop there, the vehicle flew EKF2's
    velocity error of 0.2 m/s, 6 cm of drift in the last 0.17 m; steered on tland's velocity
    dead-reckoned on SIH's IMU (0.12 m/s off within 0.3 s), 3 cm; with no acceleration at all,
    4.5 cm in 0.6 s (0.1 m/s^2 from PX4's attitude error). Blind for longer, or blind in another
    phase, PX4's velocity loop flies."""
    hold_tau_s: float = 1.0
    """Time constant of the mean acceleration held in a coast."""

    def __post_init__(self) -> None:
        for name in ("gain_per_s", "max_mps2", "max_height_m", "coast_after_s", "coast_s", "hold_tau_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise AccelerationConfigError(f"AccelerationConfig.{name} must be a finite number > 0, got {v!r}")


def horizontal_acceleration(velocity_sp_mps, velocity_ff_mps, velocity_est_mps,
                            cfg: AccelerationConfig = AccelerationConfig()) -> np.ndarray:
    """The horizontal acceleration (m/s^2, the frame of the inputs) that flies ``velocity_sp_mps``
    on tland's estimate ``velocity_est_mps``: the gain times the velocity error, limited to
    ``cfg.max_mps2`` in magnitude (its direction kept). ``velocity_ff_mps`` is the part of the
    setpoint that compensates the autopilot's velocity error; it is left out."""
    v_sp = np.asarray(velocity_sp_mps, dtype=float)[:2] - np.asarray(velocity_ff_mps, dtype=float)[:2]
    a = cfg.gain_per_s * (v_sp - np.asarray(velocity_est_mps, dtype=float)[:2])
    if not np.all(np.isfinite(a)):
        raise ValueError(f"horizontal acceleration from non-finite inputs: {velocity_sp_mps}, {velocity_ff_mps}, "
                         f"{velocity_est_mps}")
    n = float(np.hypot(a[0], a[1]))
    return a * (cfg.max_mps2 / n) if n > cfg.max_mps2 else a
