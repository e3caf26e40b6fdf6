"""Takeoff and landing guidance (paper section 4.5): see :mod:`onboard.guidance.machine`.

    Guidance(config: GuidanceConfig, t0_s).start_takeoff() / .start_landing() / .hold_at(h)
    Guidance.step(t_s, est: EkfOutput, height_m, pad_ready, session_ok, yaw_local_rad) -> GuidanceOutput
    Guidance.transitions: list[Transition]   (every phase change with its reason)
    camera_over_plate_yaw_rad(pad_info, camera) -> the landing yaw that keeps the plate in view
"""

from onboard.guidance.landing_yaw import camera_over_plate_yaw_rad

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

__all__ = ["camera_over_plate_yaw_rad", "FailsafeAction", "Guidance", "GuidanceConfig", "GuidanceConfigError", "GuidanceOutput",
           "GuidancePhase", "HoldCause", "Transition"]
