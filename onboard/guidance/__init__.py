"""Takeoff and landing guidance (paper section 4.5): see :mod:`onboard.guidance.machine`.

    Guidance(config: GuidanceConfig, t0_s).start_takeoff() / .start_landing() / .hold_at(h)
    Guidance.step(t_s, est: EkfOutput, height_m, pad_ready, session_ok, yaw_local_rad) -> GuidanceOutput
    Guidance.transitions: list[Transition]   (every phase change with its reason)
"""

from onboard.guidance.machine import (
    FailsafeAction,
    Guidance,
    GuidanceConfig,
    GuidanceConfigError,
    GuidanceOutput,
    GuidancePhase,
    HoldCause,
    Transition,
)

__all__ = ["FailsafeAction", "Guidance", "GuidanceConfig", "GuidanceConfigError", "GuidanceOutput",
           "GuidancePhase", "HoldCause", "Transition"]
