"""``tland onboard`` at run time: the mission, its real-time loops and what it reports.

    app = OnboardApp(OnboardConfig(mission=Mission.TAKEOFF_LAND, fleet_key=KEY, ...))
    exit_code = app.run()          # JSON events on ``out``, the status line on ``err``

    config      OnboardConfig and the enums (Mission, FlyMode, ExitAction, PadLostPolicy, Outcome)
    sequence    the mission: reserve, wait for the pad, arm, take off, land, the exit action
    loops       the camera thread and the control loop (EKF, guidance, setpoints, LANDING_TARGET)
    safety      rules on every setpoint whatever the estimate says (ceiling, no climb without radar)
    status      JSON events, the status line, latency figures
"""

from onboard.mission.app import OnboardApp
from onboard.mission.config import (
    DEFAULT_MAVLINK_URL,
    ExitAction,
    FlyMode,
    Mission,
    MissionAbort,
    OnboardConfig,
    Outcome,
    PadLostPolicy,
)
from onboard.mission.status import LatencyStats

__all__ = ["OnboardApp", "OnboardConfig", "Mission", "FlyMode", "ExitAction", "PadLostPolicy", "Outcome",
           "MissionAbort", "LatencyStats", "DEFAULT_MAVLINK_URL"]
