"""What ``tland onboard`` is asked to do: the mission, the flying mode, the safety limits.

Every field has a default that runs in simulation without hardware, and a default that moves
nothing: the mission is ``none`` (estimate and publish only) unless one is chosen explicitly.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from onboard.link.modes import Autopilot

if TYPE_CHECKING:
    from onboard.camera import CameraModel
    from protocol.messages import PadInfo

DEFAULT_MAVLINK_URL = "udpin:0.0.0.0:14540"
"""PX4's offboard (companion) link: the autopilot sends to UDP 14540 on the companion computer."""
CEILING_MARGIN_M = 5.0
"""The default ceiling is this far above the mission's own top height (takeoff or take-over)."""
HORIZONTAL_CONTROLS = ("auto", "velocity", "acceleration")


class Mission(enum.Enum):
    TAKEOFF_LAND = "takeoff-land"
    LAND = "land"
    NONE = "none"


class PadLostPolicy(enum.Enum):
    HOLD = "hold"
    DIVERT = "divert"


class FlyMode(enum.Enum):
    OWN = "own"
    AUTOPILOT = "autopilot"


class ExitAction(enum.Enum):
    """What tland commands when it ends before a landing (Ctrl-C, SIGTERM, an error, a failsafe)
    while the vehicle is armed: ``hold`` puts the autopilot in its position hold (PX4 AUTO.LOITER,
    ArduPilot BRAKE), ``land`` in its LAND mode, ``none`` commands nothing (the autopilot's own
    failsafe for a lost companion then acts: PX4 COM_OBL_RC_ACT, ArduPilot GUID_TIMEOUT)."""

    HOLD = "hold"
    LAND = "land"
    NONE = "none"


class Outcome(enum.Enum):
    LANDED = "landed"
    FAILSAFE = "failsafe"
    LINK_LOST = "link_lost"
    HANDOVER = "handover"
    DIVERT = "divert"
    REFUSED = "refused"
    ERROR = "error"
    STOPPED = "stopped"


@dataclass(frozen=True, kw_only=True)
class OnboardConfig:
    mavlink_url: str = DEFAULT_MAVLINK_URL
    camera: str = "sim:uav-01"
    radar: str = "mavlink"
    """A serial device / pty of the TI radar's data port, or ``mavlink`` (the autopilot's DISTANCE_SENSOR)."""
    radar_cli: str | None = None
    radar_cfg: str | None = None
    """The radar's CLI port and a TI .cfg profile typed into it at start (None: already configured);
    the .cfg alone gives the altimeter its range scale (onboard.radar.altimeter_config_from_cfg)."""
    pad_id: str = "pad-01"
    vehicle_id: str = "uav-01"
    fly_mode: FlyMode = FlyMode.OWN
    mission: Mission = Mission.NONE
    autopilot: object | None = None
    """The expected autopilot flavour (:class:`onboard.link.Autopilot`), None: from its HEARTBEAT."""
    zenoh_connect: tuple[str, ...] = ()
    zenoh_listen: tuple[str, ...] = ("tcp/127.0.0.1:0",)
    """Listening (even on an ephemeral loopback port) lets Zenoh gossip connect peers that share the pad."""
    zenoh_config_file: str | None = None
    """A zenoh JSON5 file to start from (a fleet router's mTLS client config,
    protocol/zenoh_examples/vehicle-01.json5): its mode stays, the endpoints above (when given)
    replace its own; None: a peer with the endpoints above only."""
    fleet_key: bytes = b""
    speed: float = 1.0
    takeoff_height_m: float = 15.0
    hover_s: float = 5.0
    liftoff_height_m: float = 1.0
    """The autopilot's own vertical takeoff ends here; tland's guidance takes over (the plate fills the
    view from the ground)."""
    search_height_m: float = 0.0
    """Takeoff from off the pad: with no fix after lift-off the guidance climbs vertically up to this
    height (never above the ceiling) to find the pad; 0: it waits at the lift-off height."""
    max_height_m: float | None = None
    """Ceiling: no climb is ever commanded above it, nor while the radar is not fresh (None:
    ``takeoff_height_m`` + :data:`CEILING_MARGIN_M`)."""
    on_exit: ExitAction = ExitAction.HOLD
    ready_timeout_s: float = 600.0
    """Wall seconds to wait for the pad to become READY before giving up."""
    heartbeat_timeout_s: float = 20.0
    """Simulated seconds to wait for the autopilot's first HEARTBEAT."""
    stream_timeout_s: float = 45.0
    """Simulated seconds for every requested telemetry message to arrive once (PX4 sends ATTITUDE
    only once its estimator runs, ~31 s after boot)."""
    armable_timeout_s: float = 90.0
    """Simulated seconds to wait for the autopilot's pre-arm checks before arming."""
    liftoff_timeout_s: float = 30.0
    radar_wait_s: float = 5.0
    """A take-over waits this long (simulated) for a radar height before it refuses."""
    max_blind_s: float = 30.0
    """A flight phase whose estimate is unhealthy or blind this long (simulated) ends the mission in
    the exit action (a commanded hold or land), never in a climb."""
    landing_timeout_s: float = 240.0
    """The autopilot's own landing (``--mode autopilot``) must end disarmed on the ground within this."""
    disarm_timeout_s: float = 15.0
    """After touchdown, disarm is retried until the autopilot's land detector agrees, this long."""
    control_hz: float = 50.0
    setpoint_hz: float = 20.0
    status_max_age_s: float = 2.0
    link_lost_giveup_s: float = 10.0
    camera_file: str | None = None
    vision_position: bool = False
    log_fixes: bool = False
    """Emit a ``fix`` event for every vision fix (diagnosis against a truth)."""
    status_line: bool = True
    max_mission_s: float = 900.0
    on_pad_lost: PadLostPolicy = PadLostPolicy.HOLD
    divert_after_s: float = 20.0
    """Simulated seconds the pad may stay unavailable during a landing before ``divert`` acts."""
    divert_radius_m: float = 5000.0
    horizontal_control: str = "auto"
    """How tland's guidance flies the horizontal axes: "velocity" setpoints on the autopilot's own
    velocity loop; "acceleration" setpoints from tland's velocity loop on its own estimate (PX4 only,
    :mod:`onboard.guidance.acceleration`); "auto" is acceleration on PX4, velocity on ArduPilot."""
    landing_yaw: str = "auto"
    """Yaw to land with: "auto" puts the camera above the plate (onboard.guidance.landing_yaw),
    "keep" keeps the yaw the landing began with, a number is degrees from the pad's x axis."""

    @property
    def ceiling_m(self) -> float:
        return self.max_height_m if self.max_height_m is not None else self.takeoff_height_m + CEILING_MARGIN_M

    def landing_yaw_pad_rad(self, pad_info: PadInfo, camera: CameraModel) -> float | None:
        if self.landing_yaw == "auto":
            from onboard.guidance import camera_over_plate_yaw_rad

            return camera_over_plate_yaw_rad(pad_info, camera)
        if self.landing_yaw == "keep":
            return None
        return math.radians(float(self.landing_yaw))

    def accelerates_xy(self, autopilot: Autopilot) -> bool:
        """Whether the horizontal axes are flown as acceleration setpoints on this autopilot."""
        if self.horizontal_control == "acceleration" and autopilot is not Autopilot.PX4:
            raise ValueError(f"onboard: horizontal_control acceleration is for PX4 only, the autopilot is "
                             f"{autopilot.value} (ArduCopter's GUIDED would read it as a zero horizontal velocity)")
        return self.horizontal_control == "acceleration" or (self.horizontal_control == "auto"
                                                             and autopilot is Autopilot.PX4)

    def __post_init__(self) -> None:
        problems = []
        if self.horizontal_control not in HORIZONTAL_CONTROLS:
            problems.append(f"horizontal_control must be one of {', '.join(HORIZONTAL_CONTROLS)}, "
                            f"got {self.horizontal_control!r}")
        if self.landing_yaw not in ("auto", "keep"):
            try:
                if not math.isfinite(float(self.landing_yaw)):
                    raise ValueError
            except ValueError:
                problems.append(f"landing_yaw must be auto, keep or degrees, got {self.landing_yaw!r}")
        if not self.divert_after_s >= 0:
            problems.append(f"divert_after_s must be >= 0, got {self.divert_after_s}")
        if not self.divert_radius_m > 0:
            problems.append(f"divert_radius_m must be > 0, got {self.divert_radius_m}")
        if not self.speed > 0:
            problems.append(f"speed must be > 0, got {self.speed}")
        if not self.setpoint_hz >= 10.0:
            problems.append(f"setpoint_hz must be >= 10 (OFFBOARD/GUIDED need a stream), got {self.setpoint_hz}")
        if not 0.5 <= self.takeoff_height_m <= 100:
            problems.append(f"takeoff_height_m must be in [0.5, 100], got {self.takeoff_height_m}")
        if self.max_height_m is not None and not (math.isfinite(self.max_height_m) and self.max_height_m > 0):
            problems.append(f"max_height_m must be > 0, got {self.max_height_m}")
        elif self.mission is Mission.TAKEOFF_LAND and self.takeoff_height_m > self.ceiling_m:
            problems.append(f"takeoff_height_m ({self.takeoff_height_m:g}) is above the ceiling max_height_m "
                            f"({self.ceiling_m:g})")
        if not (math.isfinite(self.search_height_m) and 0.0 <= self.search_height_m <= self.ceiling_m):
            problems.append(f"search_height_m must be in [0, the ceiling {self.ceiling_m:g}], got {self.search_height_m}")
        for name in ("heartbeat_timeout_s", "stream_timeout_s", "armable_timeout_s", "liftoff_timeout_s",
                     "max_blind_s", "landing_timeout_s", "disarm_timeout_s", "ready_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                problems.append(f"{name} must be > 0, got {v}")
        if self.mission is not Mission.NONE and not self.fleet_key:
            problems.append("a mission needs the vehicle's fleet key and trust store (--key FILE --trust FILE; "
                            "tland keys new --role vehicle --id ID makes the key)")
        if problems:
            raise ValueError("onboard: " + "; ".join(problems))


class MissionAbort(Exception):
    """Ends the mission with an outcome and a reason (raised from anywhere in the sequence)."""

    def __init__(self, outcome: Outcome, reason: str) -> None:
        self.outcome = outcome
        self.reason = reason
        super().__init__(reason)
